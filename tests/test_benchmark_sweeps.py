"""Small versions of the benchmark sweeps (benchmarks/sweeps/*.toml, results in
docs/random-worlds.md): the same files, fewer replicates, run through the sweep machinery."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav import SweepDesign, load_results

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "benchmarks" / "sweeps"


def small(name: str, replicates: int, tmp_path: Path, **grid: str) -> SweepDesign:
    text = (SWEEPS / name).read_text()
    text = re.sub(r"(?m)^replicates = \d+", f"replicates = {replicates}", text)
    for key, values in grid.items():
        text = re.sub(rf'(?m)^"{re.escape(key)}" = .*$', f'"{key}" = {values}', text)
    return SweepDesign.from_text(text, source=name, base_dir=SWEEPS)


@pytest.mark.parametrize("name", sorted(p.name for p in SWEEPS.glob("*.toml")))
def test_benchmark_sweep_files_are_valid(name):
    design = SweepDesign.from_file(SWEEPS / name)
    assert design.n_runs >= 1000 if name.startswith("paper") else design.n_runs > 0


def test_paper_settings_in_random_worlds_small(tmp_path):
    """k = 2 and 4 on 30 random worlds at the paper's settings: no contact at all (the
    theory), every run at k = 4 reaches the goal, and the only stalls are at k = 2, at
    spurious minima (the full sweep: 1000 worlds, k = 1 ... 8)."""
    design = small("paper_random_worlds.toml", 30, tmp_path, **{"field.k": "[2.0, 4.0]"})
    result = dn.run_sweep(design, tmp_path / "out", progress=False, stream=None)
    assert result.completed and result.n_runs == 60
    rows = load_results(tmp_path / "out").to_pylist()
    assert sorted(r["run"] for r in rows) == list(range(60))
    assert not [r for r in rows if r["status"] in ("collided", "left_workspace", "diverged")]
    k4 = [r for r in rows if r["field.k"] == 4.0]
    assert all(r["status"] == "reached" for r in k4)
    assert sum(r["success"] for r in k4) >= 29
    stalled = [r for r in rows if r["status"] == "stalled"]
    assert stalled and all(r["field.k"] == 2.0 for r in stalled)
    # A stall sits at a spurious minimum of V: the critical-point search finds one there.
    run = stalled[0]
    traj = dn.simulate(design.scenario_for(run["run"]))
    found = dn.critical_points(traj.scenario.field(), starts=200, progress=False)
    end = traj.positions[-1]
    to_goal = float(np.linalg.norm(end - traj.scenario.goal.position))
    near = min(float(np.linalg.norm(c.position - end)) for c in found.points if c.kind == "minimum")
    assert near < 0.05 * to_goal, (near, to_goal)  # still closing in on it when it stalled


def test_crowded_worlds_small(tmp_path):
    """30 obstacles need a larger k: with k = 32 every run of 8 reaches the goal, with k = 4
    most stall; never a contact (guarded steps take the steep final approach in pieces)."""
    design = small("crowded_worlds.toml", 8, tmp_path,
                   **{"random_world.n_obstacles": "[30]", "field.k": "[4.0, 32.0]"})
    dn.run_sweep(design, tmp_path / "out", progress=False, stream=None)
    rows = load_results(tmp_path / "out").to_pylist()
    assert len(rows) == 16
    assert not [r for r in rows if r["status"] in ("collided", "left_workspace", "diverged")]
    k32 = [r for r in rows if r["field.k"] == 32.0]
    assert all(r["status"] == "reached" for r in k32)
    k4 = [r for r in rows if r["field.k"] == 4.0]
    assert sum(r["status"] == "stalled" for r in k4) >= 5
