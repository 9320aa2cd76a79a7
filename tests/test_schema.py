"""The JSON Schema of the scenario format: generated from FORMAT, committed as
docs/scenario.schema.json, and checked with the jsonschema package against the examples and
against documents that the reader rejects."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import pytest

import dipolarnav as dn
from dipolarnav import ScenarioError
from dipolarnav.cli import main
from dipolarnav.scenarios._file import json_schema_text, parse_scenario

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "docs" / "scenario.schema.json"
# Scenario files (sweep files, such as examples/sweep.toml, have their own format).
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.toml") if "[world]" in p.read_text())
PAPER = tomllib.loads((ROOT / "examples" / "paper.toml").read_text())


def validator():
    return jsonschema.Draft202012Validator(dn.json_schema())


def test_committed_schema_is_the_generated_one():
    assert COMMITTED.read_text(encoding="utf-8") == json_schema_text(), (
        "docs/scenario.schema.json is out of date: regenerate it with "
        "`dipolarnav schema --out docs/scenario.schema.json`")


def test_schema_is_a_valid_draft_2020_12_schema():
    schema = dn.json_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    assert "beyond JSON Schema" in schema["description"]
    assert json.loads(json_schema_text()) == schema


def test_schema_command_prints_and_writes_it(tmp_path, capsys):
    assert main(["schema"]) == 0
    assert capsys.readouterr().out == json_schema_text()
    out = tmp_path / "s.json"
    assert main(["schema", "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == json_schema_text()
    assert main(["schema", "--out", str(tmp_path / "no" / "such" / "dir.json")]) == 2
    assert "--out" in capsys.readouterr().err


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_files_validate(path):
    assert len(EXAMPLES) >= 3
    with path.open("rb") as f:
        validator().validate(tomllib.load(f))


def _edit(path: str, value=None, *, delete: bool = False) -> dict:
    data = copy.deepcopy(PAPER)
    *tables, key = path.split(".")
    target = data
    for t in tables:
        target = target[int(t)] if t.isdigit() else target.setdefault(t, {})
    if delete:
        del target[key]
    else:
        target[key] = value
    return data


@pytest.mark.parametrize(("data", "why"), [
    (_edit("colour", "red"), "unknown top-level key"),
    (_edit("field.kk", 3), "unknown key in a table"),
    (_edit("world.obstacles.0.mass", 1.0), "unknown key in an obstacle"),
    (_edit("field.k", "four"), "a string for a number"),
    (_edit("field.k", True), "a boolean for a number"),
    (_edit("name", 3), "a number for a string"),
    (_edit("start.position", [1.0, 2.0]), "2 numbers for 3"),
    (_edit("goal.position", [1.0, 2.0, 3.0, 4.0]), "4 numbers for 3"),
    (_edit("world.obstacles", {"center": [0, 0, 0], "radius": 1}), "a table for an array"),
    (_edit("world.radius", delete=True), "missing required world.radius"),
    (_edit("start", delete=True), "missing required start table"),
    (_edit("world.obstacles.1.center", delete=True), "missing required obstacle center"),
    (_edit("field.kind", "koditschek"), "field.kind not one of the kinds"),
    (_edit("start.attitude", [0.0, 0.0, 0.0]), "attitude and attitude_deg both"),
    (_edit("controller.k_phi", 0), "k_phi not positive"),
    (_edit("controller.k_phi", [8.0, -1.0, 8.0]), "a k_phi component not positive"),
    (_edit("world.obstacles.2.radius", 0.0), "obstacle radius not positive"),
    (_edit("vehicle.radius", -1.0), "vehicle radius negative"),
    (_edit("name", ""), "empty name"),
])
def test_schema_and_reader_reject_bad_documents(data, why):
    assert not validator().is_valid(data), why
    with pytest.raises(ScenarioError):  # the reader rejects them too
        parse_scenario(data)


def test_what_the_schema_leaves_to_the_reader():
    """Cross-field rules and non-finite numbers pass the schema; only the reader sees them."""
    overlap = _edit("world.obstacles.1.center", [-33.0, 91.0, 5.0])
    start_in_obstacle = _edit("start.position", [-33.0, 91.0, 23.0])
    nan_position = _edit("goal.position", [0.0, math.nan, 0.0])
    for data in (overlap, start_in_obstacle, nan_position):
        assert validator().is_valid(data)
        with pytest.raises(ScenarioError):
            parse_scenario(data)
    # Integers are numbers for both.
    ints = _edit("world.radius", 150)
    assert validator().is_valid(ints) and parse_scenario(ints).world.radius == 150.0
