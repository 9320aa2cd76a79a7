"""One trajectory: the compiled loop per step against C with the kernel's own formulas.

    python benchmarks/single_loop.py            # about a minute
    python benchmarks/single_loop.py --quick    # fewer repeats
    python benchmarks/single_loop.py --smoke    # one repeat: checks that it all runs
    python benchmarks/single_loop.py --json results.json

The run is ``dn.simulate(dn.scenarios.paper())`` with the default integrator (switch
location and sliding, guarded steps, every check and metric, every step recorded): its
kernel time (``metrics["wall_time"]``) over the steps it took to the goal. The baseline is
``benchmarks/c/batch.c`` built here as its scalar variant (``gcc -O3 -march=native
-fopenmp -DMFIX=3``): the same closed loop for the paper's world, gains and start, plain
fixed-step RK4 with the law at every stage and nothing else (no checks, no recording, no
switch location), as many steps as the compiled run took. The C program integrates
``VEHICLES`` copies of the start one after the other on one thread, so that one timing
covers enough work to be measured; its per-step figure is per vehicle-step.

The two are timed in alternation and the ratio is taken pair by pair (the host is shared:
its speed drifts, and a drift between two separate series would bias the ratio); the
medians are reported. Nothing is asserted: the test suite checks results, this reports speed.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import dipolarnav as dn
from dipolarnav._simulate import _pack

ROOT = Path(__file__).resolve().parents[1]
BATCH_C = ROOT / "benchmarks" / "c" / "batch.c"
VEHICLES = 16


def build_scalar(folder: Path) -> Path | str:
    """batch.c's scalar build in ``folder``, or why it could not be built."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return "needs a C compiler (gcc or cc on PATH)"
    exe = folder / "batch_scalar"
    build = subprocess.run([cc, "-O3", "-march=native", "-fopenmp", "-DMFIX=3", str(BATCH_C),
                            "-lm", "-o", str(exe)], capture_output=True, text=True)
    if build.returncode != 0:
        return f"{Path(cc).name} could not build {BATCH_C.name}: {build.stderr.strip()[:200]}"
    return exe


def write_input(path: Path, scenario: dn.Scenario, steps: int, vehicles: int) -> None:
    """batch.c's input: ``N, m, steps, dt``, the packed parameters, obstacles, starts."""
    params, obstacles = _pack(scenario)
    head = [vehicles, len(obstacles), steps, scenario.time_step]
    starts = np.tile(scenario.start.state, (vehicles, 1))
    np.concatenate([np.array(head, float), params[:18], obstacles.ravel(),
                    starts.ravel()]).astype("<f8").tofile(path)


def c_seconds(exe: Path, folder: Path) -> tuple[float, np.ndarray]:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([str(exe), str(folder / "in.bin"), str(folder / "out.bin")], env=env,
                         check=True, capture_output=True, text=True).stdout
    fields = out.split()
    return float(fields[fields.index("seconds") + 1]), np.fromfile(folder / "out.bin", "<f8")


def measure(repeats: int) -> dict:
    paper = dn.scenarios.paper()
    traj = dn.simulate(paper)  # compiles (or loads) the kernel, warms the caches
    steps = traj.metrics["steps"]
    res: dict = {"scenario": "paper", "status": traj.status.value, "steps": steps,
                 "time_to_goal": traj.metrics["time_to_goal"],
                 "switching_events": traj.metrics["switching_events"],
                 "refined_steps": traj.metrics["refined_steps"]}
    folder = Path(tempfile.mkdtemp(prefix="dipolarnav-single-"))
    exe = build_scalar(folder)
    if isinstance(exe, str):
        res["c_scalar"] = f"not measured: {exe}"
    else:
        write_input(folder / "in.bin", paper, steps, VEHICLES)
        c_seconds(exe, folder)
    loop, c, ratios = [], [], []
    for _ in range(repeats):
        t = dn.simulate(paper).metrics["wall_time"] / steps
        loop.append(t)
        if not isinstance(exe, str):
            seconds, final = c_seconds(exe, folder)
            c.append(seconds / (steps * VEHICLES))
            ratios.append(t / c[-1])
    res["loop_ns_per_step"] = 1e9 * statistics.median(loop)
    res["loop_ns_per_step_best"] = 1e9 * min(loop)
    if c:
        res["c_scalar_ns_per_step"] = 1e9 * statistics.median(c)
        res["c_scalar_ns_per_step_best"] = 1e9 * min(c)
        res["ratio_loop_to_c"] = statistics.median(ratios)
        # The C run is plain RK4 (no switch location, no guarded steps): its end state is
        # the compiled plain RK4's, not the default integrator's.
        plain = dn.simulate(paper.replace(duration=steps * paper.time_step,
                                          position_tolerance=1e-12, stall_window=0.0),
                            locate_switches=False, refine_steps=False, record_every=steps + 1)
        res["c_vs_plain_rk4_end_difference"] = float(
            np.max(np.abs(final[:6] - plain.states[-1])))
    return res


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--smoke", action="store_true", help="one repeat")
    parser.add_argument("--json", type=Path, help="also write the numbers to this file")
    args = parser.parse_args(argv)
    repeats = 1 if args.smoke else 7 if args.quick else 21
    res = measure(repeats)
    print(f"paper run: {res['status']} at t = {res['time_to_goal']:.2f} s, {res['steps']} steps, "
          f"{res['switching_events']} switches located, {res['refined_steps']} guarded steps")
    print(f"compiled loop (default integrator, recorded): {res['loop_ns_per_step']:.0f} ns/step "
          f"(best {res['loop_ns_per_step_best']:.0f})")
    if "ratio_loop_to_c" in res:
        print(f"batch.c scalar (plain RK4, same formulas): {res['c_scalar_ns_per_step']:.0f} "
              f"ns/step (best {res['c_scalar_ns_per_step_best']:.0f})")
        print(f"ratio compiled / C, pair by pair: {res['ratio_loop_to_c']:.2f}x")
        print(f"C end state vs compiled plain RK4: {res['c_vs_plain_rk4_end_difference']:.1e}")
    else:
        print(f"batch.c scalar: {res['c_scalar']}")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
