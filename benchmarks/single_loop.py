"""One trajectory: the compiled loop per step against C with the kernel's own formulas.

    python benchmarks/single_loop.py            # about a minute
    python benchmarks/single_loop.py --quick    # fewer repeats
    python benchmarks/single_loop.py --smoke    # one repeat: checks that it all runs
    python benchmarks/single_loop.py --json results.json

The run is ``dn.simulate(dn.scenarios.paper())`` with the default integrator (switch
location and sliding, guarded steps, every check and metric, every step recorded): its
kernel time (``metrics["wall_time"]``) over the steps it took to the goal. The baseline is
``benchmarks/c/batch.c`` built here as its scalar variant (``gcc -O3 -march=native
-fopenmp -DMFIX=3``, as a shared library whose ``main`` this process calls, on one
thread): the same closed loop for the paper's world, gains and start, plain fixed-step RK4
with the law at every stage and nothing else (no checks, no recording, no switch location),
as many steps as the compiled run took, one vehicle.

The two run in this one thread in alternation, each run timed whole by the thread's CPU
time (the whole ``dn.simulate`` call for the compiled loop), and the ratio is taken
pair by pair (the host is shared: its speed drifts, and a drift between two separate series
would bias the ratio); the medians and the best of each are reported. Nothing is asserted:
the test suite checks results, this reports speed.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import dipolarnav as dn
from dipolarnav._simulate import _pack

ROOT = Path(__file__).resolve().parents[1]
BATCH_C = ROOT / "benchmarks" / "c" / "batch.c"
VEHICLES = 1


def build_scalar(folder: Path) -> Path | str:
    """batch.c's scalar build in ``folder`` as a shared library, or why it could not be built."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return "needs a C compiler (gcc or cc on PATH)"
    lib = folder / "batch_scalar.so"
    build = subprocess.run([cc, "-O3", "-march=native", "-fopenmp", "-DMFIX=3", "-shared", "-fPIC",
                            "-Dmain=batch_main", str(BATCH_C), "-lm", "-o", str(lib)],
                           capture_output=True, text=True)
    if build.returncode != 0:
        return f"{Path(cc).name} could not build {BATCH_C.name}: {build.stderr.strip()[:200]}"
    return lib


def write_input(path: Path, scenario: dn.Scenario, steps: int, vehicles: int) -> None:
    """batch.c's input: ``N, m, steps, dt``, the packed parameters, obstacles, starts."""
    params, obstacles = _pack(scenario)
    head = [vehicles, len(obstacles), steps, scenario.time_step]
    starts = np.tile(scenario.start.state, (vehicles, 1))
    np.concatenate([np.array(head, float), params[:18], obstacles.ravel(),
                    starts.ravel()]).astype("<f8").tofile(path)


class ScalarC:
    """batch.c's ``main`` called in this process (one OpenMP thread) on ``folder``'s input."""

    def __init__(self, lib: Path, folder: Path):
        os.environ["OMP_NUM_THREADS"] = "1"  # read when the OpenMP runtime starts
        self.main = ctypes.CDLL(str(lib)).batch_main
        self.main.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p)]
        self.argv = (ctypes.c_char_p * 3)(b"batch", str(folder / "in.bin").encode(),
                                          str(folder / "out.bin").encode())
        self.out = folder / "out.bin"
        self.libc = ctypes.CDLL(None)

    def seconds(self) -> float:
        """CPU seconds of one run in this thread, timed whole (its 200 bytes of input and 48 of
        output included); the line it prints goes to /dev/null."""
        sys.stdout.flush()
        saved = os.dup(1)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        try:
            t0 = time.thread_time()
            code = self.main(3, self.argv)
            t = time.thread_time() - t0
            self.libc.fflush(None)
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(null)
        if code != 0:
            raise RuntimeError("batch.c failed")
        return t

    def final(self) -> np.ndarray:
        return np.fromfile(self.out, "<f8")


def measure(repeats: int) -> dict:
    paper = dn.scenarios.paper()
    traj = dn.simulate(paper)  # compiles (or loads) the kernel, warms the caches
    steps = traj.metrics["steps"]
    res: dict = {"scenario": "paper", "status": traj.status.value, "steps": steps,
                 "time_to_goal": traj.metrics["time_to_goal"],
                 "switching_events": traj.metrics["switching_events"],
                 "refined_steps": traj.metrics["refined_steps"]}
    folder = Path(tempfile.mkdtemp(prefix="dipolarnav-single-"))
    lib = build_scalar(folder)
    scalar = None
    if isinstance(lib, str):
        res["c_scalar"] = f"not measured: {lib}"
    else:
        write_input(folder / "in.bin", paper, steps, VEHICLES)
        scalar = ScalarC(lib, folder)
        scalar.seconds()
    loop, c, ratios = [], [], []
    wall = []
    for _ in range(repeats):
        t0 = time.thread_time()
        run = dn.simulate(paper)
        t = (time.thread_time() - t0) / steps
        loop.append(t)
        wall.append(run.metrics["wall_time"] / steps)
        if scalar is not None:
            c.append(scalar.seconds() / (steps * VEHICLES))
            ratios.append(t / c[-1])
    # CPU time of the whole dn.simulate call (its Python around the kernel included), in this
    # thread: on a shared (virtual) host, wall-clock time also counts the time others ran.
    res["loop_ns_per_step"] = 1e9 * statistics.median(loop)
    res["loop_ns_per_step_best"] = 1e9 * min(loop)
    res["loop_wall_ns_per_step_best"] = 1e9 * min(wall)  # metrics["wall_time"]: the kernel alone
    if c:
        res["c_scalar_ns_per_step"] = 1e9 * statistics.median(c)
        res["c_scalar_ns_per_step_best"] = 1e9 * min(c)
        res["ratio_loop_to_c"] = statistics.median(ratios)
        res["ratio_best_to_best"] = min(loop) / min(c)
        final = scalar.final()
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
          f"(best {res['loop_ns_per_step_best']:.0f}; CPU time of dn.simulate; kernel wall time, "
          f"best: {res['loop_wall_ns_per_step_best']:.0f})")
    if "ratio_loop_to_c" in res:
        print(f"batch.c scalar (plain RK4, same formulas): {res['c_scalar_ns_per_step']:.0f} "
              f"ns/step (best {res['c_scalar_ns_per_step_best']:.0f})")
        print(f"ratio compiled / C: {res['ratio_loop_to_c']:.2f}x (median pair by pair), "
              f"{res['ratio_best_to_best']:.2f}x (best to best)")
        print(f"C end state vs compiled plain RK4: {res['c_vs_plain_rk4_end_difference']:.1e}")
    else:
        print(f"batch.c scalar: {res['c_scalar']}")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
