"""The CLI's messages a newcomer reads (issue 30): what a fleet's memory check counts, a run
that replaces a different run of the same scenario name."""

from __future__ import annotations

from pathlib import Path

import pytest

from dipolarnav import ScenarioError
from dipolarnav.cli import main
from dipolarnav.fleet import antipodal, simulate_fleet

ROOT = Path(__file__).resolve().parents[1]
ANTIPODAL = ROOT / "examples" / "fleet_antipodal.toml"


def run(*args, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_a_fleets_memory_message_counts_vehicles_not_runs():
    fleet = antipodal(1000, 60.0, duration=1e6, name="big")
    with pytest.raises(ScenarioError, match=r"steps of 1000 vehicles takes .* GB") as info:
        simulate_fleet(fleet, record_every=1)
    assert "runs" not in str(info.value).split(";")[0]


def test_a_different_run_of_the_same_name_is_replaced_with_a_note(tmp_path, capsys):
    out = tmp_path / "o"
    short = ("--duration", "0.02", "--no-figures", "--engine", "reference", "--out", out)
    code, _, err = run("run", ANTIPODAL, *short, capsys=capsys)
    assert code in (0, 1) and "replacing" not in err
    code, _, err = run("run", ANTIPODAL, *short, capsys=capsys)  # the same run again: silent
    assert "replacing" not in err
    code, _, err = run("run", ANTIPODAL, "--set", "fleet.n=16", *short, capsys=capsys)
    notes = [line for line in err.splitlines() if "replacing" in line]
    assert notes == [f"dipolarnav: note: --out {out}: replacing the results of a different "
                     f"run (its scenario.toml differs from this one's)"]
    assert "n = 16" in (out / "scenario.toml").read_text() or \
        (out / "scenario.toml").read_text().count("[[vehicles]]") == 16
    code, _, err = run("run", ANTIPODAL, *short, "--quiet", capsys=capsys)  # quiet: no note
    assert "replacing" not in err


def _synopsis() -> str:
    page = (ROOT / "docs" / "getting-started.md").read_text(encoding="utf-8")
    return page.split("## The command line", 1)[1].split("```text", 1)[1].split("```", 1)[0]


def test_the_synopsis_names_every_option_of_every_command():
    import argparse

    from dipolarnav.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    block = _synopsis()
    missing = [f"{name} {option}" for name, parser in sub.choices.items()
               for action in parser._actions for option in action.option_strings
               if option.startswith("--") and option != "--help" and option not in block]
    assert missing == []
    assert "[--engine auto|kernel|fleet|reference]" in block  # dn.simulate's names


def test_the_exit_code_table_has_sweeps_exit_1():
    from dipolarnav.experiments._sweep import SweepStopped

    page = (ROOT / "docs" / "getting-started.md").read_text(encoding="utf-8")
    row = next(line for line in page.splitlines() if line.startswith("| `sweep` |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert "computed runs were lost" in cells[2]  # the 1 column
    assert SweepStopped("disk full", None, "cmd", runs_lost=3).exit_code == 1  # what 1 is
    assert SweepStopped("read-only", None, "cmd", runs_lost=0).exit_code == 2


def test_a_fleet_of_one_written_before_the_types_were_one_is_the_same_run(tmp_path, capsys):
    """A fleet of one vehicle's folder written with its vehicle listed (as before one vehicle
    was written the short way) holds the same scenario: no note that it is a different run."""
    from dipolarnav import scenario_to_toml
    from dipolarnav.fleet import fleet_to_toml

    one = antipodal(1, 30.0, duration=0.02)
    spec = tmp_path / "one.toml"
    spec.write_text(scenario_to_toml(one))
    out = tmp_path / "o"
    short = ("--no-figures", "--out", out)
    run("run", spec, *short, capsys=capsys)
    (out / "scenario.toml").write_text(fleet_to_toml(one))  # the old text of the same fleet
    code, _, err = run("run", spec, *short, capsys=capsys)
    assert "replacing" not in err, err
    code, _, err = run("run", spec, "--set", "simulation.duration=0.03", *short, capsys=capsys)
    assert "replacing the results of a different run" in err
