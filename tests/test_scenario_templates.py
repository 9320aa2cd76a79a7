"""``dipolarnav scenario antipodal`` and ``random-fleet`` (issue 30): fleet files that load
and run, kept the same as the examples they come from."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

import dipolarnav as dn
from dipolarnav import Scenario
from dipolarnav.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = {"antipodal": "fleet_antipodal.toml", "random-fleet": "fleet_random.toml"}


@pytest.mark.parametrize("name", sorted(EXAMPLE))
def test_the_fleet_template_loads_and_runs_a_few_steps(name, tmp_path, capsys):
    assert main(["scenario", name]) == 0
    text = capsys.readouterr().out
    example = (ROOT / "examples" / EXAMPLE[name]).read_text(encoding="utf-8")
    assert tomllib.loads(text) == tomllib.loads(example)  # the example's fleet, as it is
    assert f"dipolarnav scenario {name} > fleet.toml" in text  # says how to use it
    path = tmp_path / "fleet.toml"
    path.write_text(text, encoding="utf-8")
    fleet = dn.load_scenario(path)
    assert isinstance(fleet, Scenario) and fleet.n in (8, 12)
    out = tmp_path / "out"
    code = main(["run", str(path), "--duration", "0.05", "--no-figures", "--out", str(out)])
    captured = capsys.readouterr()
    assert code in (0, 1), captured.err
    assert json.loads((out / "summary.json").read_text())["steps"] == 5
    assert "error" not in captured.err


def test_the_scenario_command_lists_the_templates(capsys):
    with pytest.raises(SystemExit):
        main(["scenario", "--help"])
    assert "{paper,antipodal,random-fleet}" in capsys.readouterr().out
