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

A third row is batch.c's loop written in Numba (``same_loop`` below: its formulas, plain
RK4, no checks): what Numba's code gives for the C program's work, so that the ratio of the
compiled loop to C can be told apart into what the kernel does more and what the compiler
does differently.

The three run in this one thread in alternation, each run timed whole by the thread's CPU
time (the whole ``dn.simulate`` call for the compiled loop), and the ratio is taken
pair by pair (the host is shared: its speed drifts, and a drift between two separate series
would bias the ratio); the medians and the best of each are reported. Nothing is asserted:
the test suite checks results, this reports speed.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

import dipolarnav as dn
from dipolarnav.engines._simulate import _pack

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


_TWO_PI = 2.0 * math.pi


@njit(inline="always")
def _wrap(a):
    """batch.c's ``wrapa`` (scalar build)."""
    if -math.pi < a <= math.pi:
        return a
    r = (math.pi - a) % _TWO_PI
    w = math.pi - r
    return w + _TWO_PI if w <= -math.pi else w


@njit(inline="always")
def _deriv(x, y, z, a1, a2, a3, P, obst):
    """batch.c's ``deriv`` (k = 4, the direct form), line for line."""
    dx = x - P[0]
    dy = y - P[1]
    dz = z - P[2]
    gamma = dx * dx + dy * dy + dz * dz
    xn = P[3] * dx + P[4] * dy + P[5] * dz
    H = P[7] + xn * xn
    f = 2.0 * xn / H
    sx = f * P[3]
    sy = f * P[4]
    sz = f * P[5]
    G = 1.0
    for i in range(obst.shape[0]):
        ex = x - obst[i, 0]
        ey = y - obst[i, 1]
        ez = z - obst[i, 2]
        g = ex * ex + ey * ey + ez * ez - obst[i, 3]
        G *= g
        fi = 2.0 / g
        sx += fi * ex
        sy += fi * ey
        sz += fi * ez
    b0 = P[6] - (x * x + y * y + z * z)
    fb = 2.0 / b0
    sx -= fb * x
    sy -= fb * y
    sz -= fb * z
    B = H * G * b0
    g2 = gamma * gamma
    D = g2 * g2 + B
    scale = B / (math.sqrt(math.sqrt(D)) * D)
    c = 0.25 * gamma
    gx = scale * (2.0 * dx - c * sx)
    gy = scale * (2.0 * dy - c * sy)
    gz = scale * (2.0 * dz - c * sz)
    c2 = math.cos(a2)
    s2 = math.sin(a2)
    c3 = math.cos(a3)
    s3 = math.sin(a3)
    side = 1.0 if xn >= 0.0 else -1.0
    F1 = P[8] * gamma + P[9] * (gx * gx + gy * gy + gz * gz)
    hx = c3 * c2
    hy = s3 * c2
    hg = hx * gx + hy * gy - s2 * gz
    phi3d = math.atan2(side * gy + 0.0, side * gx + 0.0)
    phi2d = math.atan2(-side * gz + 0.0, math.hypot(gx, gy))
    w2 = P[11] * _wrap(phi2d - a2)
    w3 = P[12] * _wrap(phi3d - a3)
    phi1d = math.atan2(side * c2 * w3 + 0.0, side * w2 + 0.0)
    u = -F1 if hg >= 0.0 else F1
    return hx * u, hy * u, -s2 * u, P[10] * _wrap(phi1d - a1), w2, w3


@njit(error_model="numpy", nogil=True)
def same_loop(s, steps, dt, P, obst):
    """batch.c's ``rk4`` loop for one vehicle, ``steps`` steps from ``s`` (in place)."""
    x0, x1, x2, x3, x4, x5 = s[0], s[1], s[2], s[3], s[4], s[5]
    h = 0.5 * dt
    c6 = dt / 6.0
    for _ in range(steps):
        a0, a1, a2, a3, a4, a5 = _deriv(x0, x1, x2, x3, x4, x5, P, obst)
        b0, b1, b2, b3, b4, b5 = _deriv(x0 + h * a0, x1 + h * a1, x2 + h * a2, x3 + h * a3,
                                        x4 + h * a4, x5 + h * a5, P, obst)
        c0, c1, c2, c3, c4, c5 = _deriv(x0 + h * b0, x1 + h * b1, x2 + h * b2, x3 + h * b3,
                                        x4 + h * b4, x5 + h * b5, P, obst)
        e0, e1, e2, e3, e4, e5 = _deriv(x0 + dt * c0, x1 + dt * c1, x2 + dt * c2,
                                        x3 + dt * c3, x4 + dt * c4, x5 + dt * c5, P, obst)
        x0 = x0 + c6 * (a0 + 2.0 * b0 + 2.0 * c0 + e0)
        x1 = x1 + c6 * (a1 + 2.0 * b1 + 2.0 * c1 + e1)
        x2 = x2 + c6 * (a2 + 2.0 * b2 + 2.0 * c2 + e2)
        x3 = x3 + c6 * (a3 + 2.0 * b3 + 2.0 * c3 + e3)
        x4 = x4 + c6 * (a4 + 2.0 * b4 + 2.0 * c4 + e4)
        x5 = x5 + c6 * (a5 + 2.0 * b5 + 2.0 * c5 + e5)
    s[0], s[1], s[2], s[3], s[4], s[5] = x0, x1, x2, x3, x4, x5


def same_loop_inputs(scenario: dn.Scenario) -> tuple[np.ndarray, np.ndarray]:
    """``(P, obst)`` for :func:`same_loop`: batch.c's globals (goal, normal, ``(R - r)^2``,
    eps, k_u, k_z, k_phi) and its obstacles ``(cx, cy, cz, (r + r_i)^2)``."""
    params, obstacles = _pack(scenario)
    if params[7] != 4.0 or params[17] != 1.0:
        raise ValueError("same_loop is batch.c's loop: k = 4 and a dipole weight of 1 only")
    P = np.array([*params[0:6], params[6] ** 2, params[8], params[9], params[10],
                  *params[11:14]])
    obst = obstacles.copy()
    obst[:, 3] = obst[:, 3] ** 2
    return P, obst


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
    P, obst = same_loop_inputs(paper)
    start = np.array(paper.start.state, dtype=float)
    same_loop(start.copy(), 2, paper.time_step, P, obst)  # compiles
    loop, c, ratios = [], [], []
    wall, same, same_end = [], [], start.copy()
    for _ in range(repeats):
        same_end = start.copy()
        t0 = time.thread_time()
        same_loop(same_end, steps, paper.time_step, P, obst)
        same.append((time.thread_time() - t0) / steps)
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
    res["same_loop_ns_per_step"] = 1e9 * statistics.median(same)
    res["same_loop_ns_per_step_best"] = 1e9 * min(same)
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
        res["ratio_same_loop_to_c"] = min(same) / min(c)
        res["c_vs_same_loop_end_difference"] = float(np.max(np.abs(final[:6] - same_end)))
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
        print(f"batch.c's loop written in Numba (same formulas, no checks): "
              f"{res['same_loop_ns_per_step']:.0f} ns/step (best "
              f"{res['same_loop_ns_per_step_best']:.0f}), {res['ratio_same_loop_to_c']:.2f}x "
              f"C best to best; end state vs C {res['c_vs_same_loop_end_difference']:.1e}")
    else:
        print(f"batch.c scalar: {res['c_scalar']}")
        print(f"batch.c's loop written in Numba (same formulas, no checks): "
              f"{res['same_loop_ns_per_step']:.0f} ns/step (best "
              f"{res['same_loop_ns_per_step_best']:.0f})")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
