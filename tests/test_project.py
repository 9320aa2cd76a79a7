"""The project's promises about itself: README commands, CI script, doctests, lint."""

from __future__ import annotations

import doctest
import importlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dipolarnav.scenarios._format import FORMAT

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _first_screen_commands() -> list[str]:
    first_screen = README.split("\n---\n", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", first_screen, flags=re.S)


def test_readme_first_screen_has_exactly_two_commands():
    commands = _first_screen_commands()
    assert len(commands) == 2
    assert all("\n" not in c for c in commands)
    assert "dipolarnav run paper" in commands[0]
    assert "pytest" in commands[1] and ".[test,docs]" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    assert _first_screen_commands()[1] in ci


def test_the_manual_documents_every_scenario_key():
    page = (ROOT / "docs" / "scenario-files.md").read_text()
    for table, keys in FORMAT.items():
        for key in keys:
            assert f"`{table + '.' if table else ''}{key}`" in page, key


def test_paper_summary_in_docs_matches_a_fresh_run():
    import json

    import dipolarnav as dn

    stored = json.loads((ROOT / "docs" / "paper" / "summary.json").read_text())
    fresh = dn.simulate(dn.scenarios.paper()).metrics
    for key in ("status", "time_to_goal", "steps", "u_sign_changes", "min_clearance_to"):
        assert stored[key] == fresh[key], key
    for key in ("final_position_error", "min_clearance", "path_length", "final_bank_error",
                "final_elevation_error", "final_azimuth_error", "rms_yaw_rate"):
        assert stored[key] == pytest.approx(fresh[key], rel=1e-9, abs=1e-12), key


MODULES = ["dipolarnav", "dipolarnav.model._world", "dipolarnav.model._field", "dipolarnav.laws._controller",
           "dipolarnav.kinematics", "dipolarnav.engines._simulate", "dipolarnav.results._trajectory",
           "dipolarnav.scenarios", "dipolarnav.plotting", "dipolarnav.engines._batch",
           "dipolarnav.figures._field_figure", "dipolarnav.figures._animation",
           "dipolarnav.results._run_folder",
           "dipolarnav.viewer", "dipolarnav.model._critical", "dipolarnav.model._certify"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


@pytest.mark.skipif(shutil.which("ruff") is None and importlib.util.find_spec("ruff") is None,
                    reason="ruff is not installed (it is in the test extras)")
def test_ruff_clean():
    dirs = [d for d in ("src", "tests", "benchmarks", "examples") if (ROOT / d).is_dir()]
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", *dirs], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
