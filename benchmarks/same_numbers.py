"""Whether a change of where code lives changed any number: hashes of the reference runs.

Each entry hashes every recorded array of a run (its times, states, commands, potential and,
for one vehicle, clearance, nearest obstacle and yaw rate; for a fleet the vehicles in the
world and the separations), its status and its metrics (all but ``wall_time``), bit for bit:

- the paper's scenario flown by each law (``dn.simulate``);
- 200 starts about the paper's, in the block engine and run by run (``dn.simulate_batch``),
  and 80 with the settling-bank law recorded every 25 steps;
- the antipodal swaps of docs/fleet.md (``benchmarks/fleet_swaps_defaults.py``: N = 2 to 256,
  250 s each);
- 40 fleets of the 1000-fleet study (``benchmarks/sweeps/fleets_random_1000.toml``: 4 of each
  of its 10 design points, both coordinations), each flown as the sweep builds it.

Usage:
    python benchmarks/same_numbers.py --save FILE     record the hashes
    python benchmarks/same_numbers.py --check FILE    compare with a record; exit 1 on any
                                                      difference, naming the runs that differ

Results in docs/architecture.md ("The same numbers").
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import dipolarnav as dn

HERE = Path(__file__).resolve().parent
SWAPS = ((2, 20), (8, 20), (16, 20), (32, 20), (32, 8), (64, 10), (64, 20), (128, 20), (256, 20))


def _arrays(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _metrics(metrics: dict) -> str:
    kept = {k: v for k, v in dict(metrics).items() if k != "wall_time"}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def one(traj) -> str:
    """One vehicle's run."""
    return "/".join([_arrays(traj.t, traj.states, traj.commands, traj.potential, traj.clearance,
                             traj.nearest, traj.yaw_rate), _metrics(traj.metrics),
                     traj.status.value])


def many(traj) -> str:
    """A fleet's run."""
    return "/".join([_arrays(traj.t, traj.states, traj.commands, traj.potential, traj.active,
                             traj.separation, traj.separation_pair), _metrics(traj.metrics),
                     _metrics({str(i): v for i, v in enumerate(traj.vehicles)}),
                     ",".join(s.value for s in traj.status)])


def runs() -> dict[str, str]:
    out: dict[str, str] = {}
    paper = dn.scenarios.paper()
    for law in sorted(dn.laws.LAWS):
        out[f"paper/{law}"] = one(dn.simulate(paper.replace(law=law), progress=False))
    rng = np.random.default_rng(7)
    starts = np.tile(paper.start.state, (200, 1))
    starts[:, :3] += rng.uniform(-4, 4, (200, 3))
    starts[:, 3:] += rng.uniform(-0.5, 0.5, (200, 3))
    for engine in ("block", "runs"):
        batch = dn.simulate_batch(paper, starts=starts, engine=engine, progress=False)
        out[f"batch/{engine}"] = _arrays(np.array([one(r) for r in batch.runs]).astype("S"))
    batch = dn.simulate_batch(paper.replace(law="settling_bank"), starts=starts[:80],
                              engine="block", record_every=25, progress=False)
    out["batch/block/settling_bank/every25"] = _arrays(
        np.array([one(r) for r in batch.runs]).astype("S"))
    for n, d_s in SWAPS:
        f = dn.fleet.antipodal(n, 60.0, sensing_radius=float(d_s), duration=250.0)
        out[f"swap/{n}:{d_s}"] = many(dn.fleet.simulate_fleet(
            f, record_every=100, progress=False, until_all_arrived=False))
    design = dn.SweepDesign.from_file(HERE / "sweeps" / "fleets_random_1000.toml")
    for run in range(design.n_runs):
        if design.run_info(run).replicate < 4:  # 4 of each design point
            traj = dn.fleet.simulate_fleet(design.scenario_for(run), progress=False)
            out[f"fleets_random_1000/run{run}"] = many(traj)
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument("--save", type=Path, metavar="FILE", help="record the hashes in FILE")
    action.add_argument("--check", type=Path, metavar="FILE", help="compare with FILE")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")  # flat-field notes of far starts
    wall = time.perf_counter()
    now = runs()
    wall = time.perf_counter() - wall
    if args.save is not None:
        args.save.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"{len(now)} runs hashed in {wall:.0f} s: {args.save}")
        return 0
    before = json.loads(args.check.read_text())
    differ = sorted(k for k in before.keys() | now.keys() if before.get(k) != now.get(k))
    print(f"{len(now)} runs hashed in {wall:.0f} s; {len(now) - len(differ)} the same as in "
          f"{args.check}, {len(differ)} differ{': ' + ', '.join(differ) if differ else ''}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
