"""Batches through the vector units: the issue's table, every row measured in this run.

    python benchmarks/batch_simd.py            # N = 1000 vehicles, 2000 steps, best of 3
    python benchmarks/batch_simd.py --quick    # N = 200, best of 2
    python benchmarks/batch_simd.py --smoke    # tiny sizes, one repeat: checks that it runs
    python benchmarks/batch_simd.py --json results.json

Rows (vehicle-steps per second on the paper's world, 2000 steps per vehicle; ratios against
``simulate_batch`` per run on one thread, measured in this process; the three
``simulate_batch`` rows in rounds, each round timing each of them once in turn):

- ``simulate_batch(engine="runs")``, one thread: each run by the per-run kernel;
- ``simulate_batch(engine="block")``, one and two threads: the block engine;
- NumPy vectorised over the vehicles (plain RK4, the law at every stage, k = 4 direct form);
- C, ``benchmarks/c/batch.c`` (a copy of the yardstick the issue measured with), scalar and
  SIMD (AVX2; AVX-512 where the CPU has it), one thread (and the AVX2 build on two), built
  here with gcc; without gcc these rows say so. C and NumPy run plain RK4 without checks;
  the two ``simulate_batch`` rows are the default integrator with every check and metric;
- the per-obstacle cost: plain RK4 steps at the paper's start with 60 more obstacles (the
  product of the factors leaves the direct form's range: the field's log form), the
  difference per obstacle and vehicle-step, for the kernel and the block engine;
- the block engine's law alone (64 vehicles, ns per vehicle and evaluation) and its
  held-mode RK4 step (four evaluations of the field and the law, ns per vehicle), timed in
  compiled loops: where the time of a vehicle-step goes, before the bookkeeping;
- two threads against one, for the block engine and for the C program's SIMD build (the
  host's own factor for the same layout, without Python or checks).

Wall times, best of the repeats. Nothing is asserted: the tests check correctness.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

import dipolarnav as dn
from dipolarnav import Sphere, World
from dipolarnav.engines import _block, _kernel
from dipolarnav.engines._simulate import _pack
from dipolarnav.laws._dispatch import tag_for

ROOT = Path(__file__).resolve().parents[1]
BATCH_C = ROOT / "benchmarks" / "c" / "batch.c"


def machine() -> dict:
    """CPU model, cores this process may use, and its vector extensions."""
    model = platform.processor() or platform.machine()
    flags: set[str] = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
            elif line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model, "cores": cores, "avx2": "avx2" in flags,
            "avx512": "avx512f" in flags, "python": platform.python_version(),
            "numpy": np.__version__}


def starts_for(paper: dn.Scenario, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    starts = np.tile(paper.start.state, (n, 1))
    starts[:, :3] += rng.uniform(-4, 4, (n, 3))
    starts[:, 3:] += rng.uniform(-0.5, 0.5, (n, 3))
    return starts


def shell_world(paper: dn.Scenario, extra: int) -> World:
    """The paper's obstacles plus ``extra`` small ones on a sphere of radius 135 (off the path)."""
    i = np.arange(extra) + 0.5
    polar = np.arccos(1 - 2 * i / max(extra, 1))
    azim = np.pi * (1 + 5**0.5) * i
    centres = 135 * np.c_[np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar),
                          np.cos(polar)]
    return World(paper.world.radius, [*paper.world.obstacles,
                                      *(Sphere(c, 2.0) for c in centres)])


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def batch_rates(sc: dn.Scenario, starts: np.ndarray, setups: dict[str, tuple[str, int]],
                repeats: int) -> tuple[dict[str, float], int]:
    """(vehicle-steps per second of each ``name: (engine, workers)``, vehicle-steps) of
    simulate_batch, best of ``repeats`` rounds, each round timing every setup once in turn:
    the host's speed drifts, and a drift between separate series would bias the ratios."""
    for engine, _ in setups.values():
        dn.simulate_batch(sc, starts=starts[:2], engine=engine, workers=1, progress=False)
    steps = 0
    walls: dict[str, list[float]] = {name: [] for name in setups}
    for _ in range(repeats):
        for name, (engine, workers) in setups.items():
            t0 = time.perf_counter()
            batch = dn.simulate_batch(sc, starts=starts, engine=engine, workers=workers,
                                      progress=False)
            walls[name].append(time.perf_counter() - t0)
            steps = int(sum(run.metrics["steps"] for run in batch))
    return {name: steps / min(w) for name, w in walls.items()}, steps


@njit(nogil=True)
def _kernel_steps(states, steps, dt, params, obstacles, law, k1, k2, k3, k4, tmp, out):
    for v in range(states.shape[0]):
        s = states[v]
        for _ in range(steps):
            _kernel.derivative(s, params, obstacles, 1.0, 1.0, k1, law)
            _kernel.rk4_step(s, dt, params, obstacles, 1.0, 1.0, k1, k2, k3, k4, tmp, out, law)


@njit(nogil=True)
def _block_steps(Z, steps, dt, params, obstacles, law):
    for _ in range(steps):
        _block._rk4_block(_block.LANES, dt, Z, params, obstacles, law)


@njit(nogil=True)
def _law_evaluations(Z, evaluations, params, law):
    for _ in range(evaluations):
        _block._law_block(_block.LANES, Z, params, law)


def law_ns(sc: dn.Scenario, repeats: int, evaluations: int) -> float:
    """ns per lane of the block engine's law alone (``_block._law_block``: the gradient from
    the field's sums, the law and the model's derivative) for 64 vehicles about ``sc``'s
    start, their field evaluated once before."""
    params, obstacles = _pack(sc)
    law = tag_for(params)
    n = _block.LANES
    starts = starts_for(sc, n)
    Z = np.zeros(_block.N_Z * n).reshape(_block.N_Z, n)
    Z[_block.Z_T:_block.Z_T + 6] = starts.T
    Z[_block.Z_LS + _block.L_HOLD] = 1.0
    Z[_block.Z_LS + _block.L_SIDE] = 1.0
    flat = Z.reshape(-1)
    _block._lay_constants(flat, params)
    _block._derivative_block(n, flat, params, obstacles, law)
    _law_evaluations(flat, 1, params, law)
    wall = best(lambda: _law_evaluations(flat, evaluations, params, law), repeats)
    return wall / (n * evaluations) * 1e9


def step_ns(sc: dn.Scenario, engine: str, repeats: int, steps: int) -> float:
    """ns per vehicle-step of plain held-mode RK4 steps (the field, the law, four evaluations)
    of 64 vehicles at ``sc``'s start: the kernel's functions one vehicle at a time, or the
    block engine's vector step (the state is not advanced: the same step, timed)."""
    params, obstacles = _pack(sc)
    law = tag_for(params)
    n = _block.LANES
    states = np.tile(sc.start.state, (n, 1))
    states[:, 0] += np.linspace(0.0, 1.0, n)
    steps = max(steps // 10, 2)
    if engine == "runs":
        bufs = [np.empty(6) for _ in range(6)]
        _kernel_steps(states[:1], 1, sc.time_step, params, obstacles, law, *bufs)
        wall = best(lambda: _kernel_steps(states, steps, sc.time_step, params, obstacles, law,
                                          *bufs), repeats)
    else:
        Z = np.zeros(_block.N_Z * n).reshape(_block.N_Z, n)
        Z[_block.Z_S:_block.Z_S + 6] = states.T
        Z[_block.Z_LS + _block.L_HOLD] = 1.0
        Z[_block.Z_LS + _block.L_SIDE] = 1.0
        flat = Z.reshape(-1)
        _block._lay_constants(flat, params)
        _block_steps(flat, 1, sc.time_step, params, obstacles, law)
        wall = best(lambda: _block_steps(flat, steps, sc.time_step, params, obstacles, law),
                    repeats)
    return wall / (n * steps) * 1e9


def numpy_batch(params: np.ndarray, obstacles: np.ndarray, starts: np.ndarray, steps: int,
                dt: float) -> np.ndarray:
    """Plain RK4 of the paper's closed loop, vectorised over the vehicles (k = 4, direct form)."""
    goal, normal = params[0:3], params[3:6]
    ri2, eps, k_u, k_z, k_phi = params[6] ** 2, params[8], params[9], params[10], params[11:14]
    centres, rr2 = obstacles[:, :3], obstacles[:, 3] ** 2

    def wrap(a):
        return np.pi - np.mod(np.pi - a, 2 * np.pi)

    def deriv(s):
        p = s[:, :3]
        d = p - goal
        gamma = np.einsum("ij,ij->i", d, d)
        xn = d @ normal
        H = eps + xn * xn
        S = (2 * xn / H)[:, None] * normal
        e = p[:, None, :] - centres[None]
        g = np.einsum("ijk,ijk->ij", e, e) - rr2
        S += np.einsum("ij,ijk->ik", 2 / g, e)
        b0 = ri2 - np.einsum("ij,ij->i", p, p)
        S -= (2 / b0)[:, None] * p
        B = H * g.prod(axis=1) * b0
        D = gamma**4 + B
        scale = B / (np.sqrt(np.sqrt(D)) * D)
        grad = scale[:, None] * (2 * d - (0.25 * gamma)[:, None] * S)
        a1, a2, a3 = s[:, 3], s[:, 4], s[:, 5]
        c2, s2, c3, s3 = np.cos(a2), np.sin(a2), np.cos(a3), np.sin(a3)
        side = np.where(xn >= 0, 1.0, -1.0)
        gx, gy, gz = grad[:, 0], grad[:, 1], grad[:, 2]
        w2 = k_phi[1] * wrap(np.arctan2(-side * gz + 0.0, np.hypot(gx, gy)) - a2)
        w3 = k_phi[2] * wrap(np.arctan2(side * gy + 0.0, side * gx + 0.0) - a3)
        w1 = k_phi[0] * wrap(np.arctan2(side * c2 * w3 + 0.0, side * w2 + 0.0) - a1)
        hg = c3 * c2 * gx + s3 * c2 * gy - s2 * gz
        u = -np.sign(hg + 0.0) * (k_u * gamma + k_z * np.einsum("ij,ij->i", grad, grad))
        return np.stack([c3 * c2 * u, s3 * c2 * u, -s2 * u, w1, w2, w3], axis=1)

    s = starts.copy()
    for _ in range(steps):
        k1 = deriv(s)
        k2 = deriv(s + 0.5 * dt * k1)
        k3 = deriv(s + 0.5 * dt * k2)
        k4 = deriv(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def c_rows(params: np.ndarray, obstacles: np.ndarray, starts: np.ndarray, steps: int,
           dt: float, repeats: int, info: dict) -> dict:
    """Vehicle-steps per second of batch.c's builds, or why they were not measured."""
    cc = shutil.which("gcc")
    if cc is None:
        return {"C": "needs gcc on PATH"}
    work = Path(tempfile.mkdtemp(prefix="dipolarnav-batch-"))
    m = len(obstacles)
    data = np.concatenate([[len(starts), m, steps, dt], params[:18], obstacles.ravel(),
                           starts.ravel()]).astype("<f8")
    (work / "in.bin").write_bytes(data.tobytes())
    simd = ["-O3", "-ffast-math", "-fno-builtin-sin", "-fno-builtin-cos", "-fopenmp", "-DSIMD",
            f"-DMFIX={m}"]
    builds = {"C scalar": ["-O3", "-march=native", "-fopenmp", f"-DMFIX={m}"],
              "C SIMD, AVX2": ["-march=x86-64-v3", "-mtune=native", *simd]}
    if info["avx512"]:
        builds["C SIMD, AVX-512"] = ["-march=native", "-mprefer-vector-width=512", *simd]
    rows: dict[str, float | str] = {}
    for name, flags in builds.items():
        exe = work / name.replace(" ", "_").replace(",", "")
        built = subprocess.run([cc, *flags, str(BATCH_C), "-lm", "-o", str(exe)],
                               capture_output=True, text=True)
        if built.returncode != 0:
            rows[name] = f"gcc could not build it: {built.stderr.strip()[:200]}"
            continue
        for threads in (1, 2) if "AVX2" in name else (1,):
            env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
            secs = []
            for _ in range(repeats):
                out = subprocess.run([str(exe), str(work / "in.bin"), str(work / "out.bin")],
                                     capture_output=True, text=True, env=env, check=True).stdout
                secs.append(float(out.split()[1]))
            rows[f"{name}, {threads} thread{'s' * (threads > 1)}"] = (
                len(starts) * steps / min(secs))
    return rows


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true")
    size.add_argument("--smoke", action="store_true")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    n, steps, repeats = (1000, 2000, 3) if not (args.quick or args.smoke) else (
        (200, 2000, 2) if args.quick else (8, 50, 1))
    info = machine()
    paper = dn.scenarios.paper()
    dt = paper.time_step
    sc = paper.replace(duration=steps * dt)
    starts = starts_for(paper, n)
    rows: dict[str, float | str] = {}
    batch, total = batch_rates(sc, starts, {
        "simulate_batch, per run, 1 thread": ("runs", 1),
        "simulate_batch, block engine, 1 thread": ("block", 1),
        "simulate_batch, block engine, 2 threads": ("block", 2)}, repeats)
    rows.update(batch)
    params, obstacles = _pack(sc)
    n_np = min(n * 10, 10_000)
    np_steps = max(steps // 20, 5)
    np_starts = starts_for(paper, n_np)
    wall = best(lambda: numpy_batch(params, obstacles, np_starts, np_steps, dt), repeats)
    rows[f"NumPy vectorised, N = {n_np}"] = n_np * np_steps / wall
    rows.update(c_rows(params, obstacles, starts, steps, dt, repeats, info))

    # Per obstacle: 60 more (the field in its log form), the same plain RK4 steps of 64
    # vehicles at the paper's start, timed in compiled loops (no dynamics in the difference).
    many = sc.replace(world=shell_world(paper, 60))
    per_obstacle = {
        engine: (step_ns(many, engine, repeats, steps) - step_ns(sc, engine, repeats, steps))
        / 60 for engine in ("runs", "block")}
    law = law_ns(sc, max(repeats, 5), 20 * steps)
    held_step = step_ns(sc, "block", max(repeats, 5), steps)
    baseline = rows["simulate_batch, per run, 1 thread"]
    result = {"machine": info, "vehicles": n, "steps_per_vehicle": steps,
              "vehicle_steps": total, "rows": rows,
              "ns_per_obstacle_per_vehicle_step": per_obstacle,
              "block_law_ns_per_lane_evaluation": law,
              "block_held_rk4_step_ns_per_vehicle": held_step,
              "block_min_runs": _block.BLOCK_MIN_RUNS}
    print(f"machine: {info['cpu']}, {info['cores']} cores, AVX2 {info['avx2']}, "
          f"AVX-512 {info['avx512']}; Python {info['python']}, NumPy {info['numpy']}")
    print(f"paper world, {n} vehicles x {steps} steps (best of {repeats}):\n")
    print("| implementation | vehicle-steps per second | against simulate_batch, per run |")
    print("|---|---|---|")
    for name, value in rows.items():
        if isinstance(value, str):
            print(f"| {name} | {value} | |")
        else:
            print(f"| {name} | {value / 1e6:.2f} M | {value / baseline:.1f}x |")
    print(f"\nper obstacle and vehicle-step (plain RK4 steps, 3 against 63 obstacles, the "
          f"log form): per run {per_obstacle['runs']:.1f} ns, block engine "
          f"{per_obstacle['block']:.1f} ns")
    print(f"block engine, one thread, 64 vehicles: the law alone {law:.1f} ns per vehicle and "
          f"evaluation; a held-mode RK4 step (four evaluations of the field and the law) "
          f"{held_step:.1f} ns per vehicle")
    # Two threads against one, for the block engine and for the C program's SIMD build: the
    # C program's factor is this host's own for the same layout (no Python, no checks), so
    # it says how much of a shortfall is the host's.
    factors = {}
    for name, one_row, two_row in (
            ("block engine", "simulate_batch, block engine, 1 thread",
             "simulate_batch, block engine, 2 threads"),
            ("C SIMD", "C SIMD, AVX2, 1 thread", "C SIMD, AVX2, 2 threads")):
        one, two = rows.get(one_row), rows.get(two_row)
        if isinstance(one, float) and isinstance(two, float):
            factors[name] = two / one
    result["two_threads_against_one"] = factors
    if factors:
        print("two threads against one: " + ", ".join(
            f"{name} {factor:.2f}x" for name, factor in factors.items()))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    sys.exit(main() and 0)
