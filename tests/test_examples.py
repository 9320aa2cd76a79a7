"""Every file in ``examples/`` runs to the outcome its header comment promises (issue 30).

Each command a header comment shows is run as written, through the CLI in a subprocess, from
the repository's root: only ``--out`` goes to a temporary folder, ``run`` gets
``--no-figures`` and ``field`` a coarser ``--resolution`` (neither changes the outcome).
What each comment promises is asserted: the exit code and the lines that say it.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: ``{file: [(command as its comment shows it, exit code, lines the output must hold)]}``;
#: a file whose comment shows no command has the plain ``run`` (or ``sweep``) of it.
PROMISES: dict[str, list[tuple[str, int, list[str]]]] = {
    "paper.toml": [
        ("dipolarnav run examples/paper.toml --out results/paper-from-file", 0,
         ["paper (dipolar field): reached - reached the goal at t = 175.28 s"]),
    ],
    "figure2.toml": [
        ("dipolarnav field examples/figure2.toml --plane z=0 --out figure2.png", 0,
         ["wrote "]),
        ("dipolarnav run examples/figure2.toml --out results/figure2", 0,
         ["figure2 (dipolar field): reached - reached the goal"]),
    ],
    "spurious_minimum.toml": [
        ("dipolarnav check examples/spurious_minimum.toml", 1,
         ["k = 1.5: goal is a minimum; 1 spurious minimum,"]),
        ("dipolarnav run examples/spurious_minimum.toml", 1,
         ["spurious_minimum (dipolar field): stalled - stalled at"]),
        ("dipolarnav check examples/spurious_minimum.toml --find-k", 0,
         ["smallest k of the grid for which the goal is the only minimum found: k = 2 "]),
    ],
    "fleet_antipodal.toml": [
        ("dipolarnav run examples/fleet_antipodal.toml", 0,
         ["all 8 vehicles reached their goals"]),
        ("dipolarnav run examples/fleet_antipodal.toml --set fleet.n=16", 0,
         ["all 16 vehicles reached their goals"]),
    ],
    "fleet_random.toml": [
        ("dipolarnav run examples/fleet_random.toml", 0,
         ["all 12 vehicles reached their goals"]),
    ],
    "sweep.toml": [
        ("dipolarnav sweep examples/sweep.toml --out sweep-out", 0,
         ["sweep k-small: 24 runs (2 points x 12 replicates)", "ran 24 runs in"]),
    ],
}

CASES = [(name, *promise) for name, promises in PROMISES.items() for promise in promises]


def _shown_commands(path: Path) -> list[str]:
    """The ``dipolarnav ...`` commands of a file's header comment (its leading comment lines),
    comments after them removed."""
    commands = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        found = re.search(r"(dipolarnav \S.*)", line)
        if found:
            commands.append(found.group(1).split("  #")[0].strip())
    return commands


def test_every_example_and_every_command_it_shows_has_its_promise_here():
    assert sorted(p.name for p in EXAMPLES.iterdir()) == sorted(PROMISES)
    for name, promises in PROMISES.items():
        tested = [command for command, _, _ in promises]
        assert set(_shown_commands(EXAMPLES / name)) <= set(tested), name


def _cli_args(command: str, tmp_path: Path) -> list[str]:
    """The command's arguments, its --out in ``tmp_path``, with --no-figures for run."""
    args = shlex.split(command)[1:]
    if "--out" in args:
        i = args.index("--out") + 1
        args[i] = str(tmp_path / args[i])
    elif args[0] == "run":
        args += ["--out", str(tmp_path / "out")]
    if args[0] == "run":
        args.append("--no-figures")
    if args[0] == "field":
        args += ["--resolution", "60"]
    return args


@pytest.mark.parametrize(("name", "command", "code", "lines"), CASES,
                         ids=[f"{c[0]}: {c[1].removeprefix('dipolarnav ')}" for c in CASES])
def test_the_example_keeps_its_promise(name, command, code, lines, tmp_path):
    args = _cli_args(command, tmp_path)
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    said = proc.stdout + proc.stderr
    assert "Traceback" not in said, said
    assert proc.returncode == code, f"{command}: exit {proc.returncode}\n{said}"
    for line in lines:
        assert line in proc.stdout, f"{command}: no {line!r} in\n{said}"
    if args[0] == "field":
        out = Path(args[args.index("--out") + 1])
        assert proc.stdout.strip() == f"wrote {out}"
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_sweep_of_the_papers_base_has_a_design_hash():
    """The paper's base holds max_speed = inf and approach_rate = inf: the hashes of a sweep
    over it are computed (they raised "Out of range float values are not JSON compliant")."""
    from dipolarnav.experiments._sweep import SweepDesign
    from dipolarnav.experiments._sweep_folder import resolved_design_hash

    design = SweepDesign.from_file(EXAMPLES / "sweep.toml")
    assert re.fullmatch(r"[0-9a-f]{64}", design.design_hash)
    assert re.fullmatch(r"[0-9a-f]{64}", resolved_design_hash(design))
