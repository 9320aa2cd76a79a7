"""Speed of the compiled closed loop, measured side by side with its baselines in one run.

    python benchmarks/bench.py            # everything, a few minutes on 2 cores
    python benchmarks/bench.py --quick    # fewer repeats and smaller sizes
    python benchmarks/bench.py --smoke    # tiny sizes, one repeat: checks that it all runs
    python benchmarks/bench.py --json results.json

Every number is the median of repeated runs in this process (or in fresh processes for the
start-up figures); the ratios compare numbers measured minutes apart on the same machine,
which is what makes them meaningful on a noisy one. Nothing here is asserted: the test
suite checks correctness, this script reports speed.

Baselines:

- the C yardstick ``benchmarks/c/limit.c`` (plain C, compiled here with ``gcc -O3
  -march=native``; without a C compiler its rows say that they need one): the same closed
  loop (the reconstruction's check gains, fixed-step RK4);
- the plain NumPy closed loop (``dipolarnav.engines._reference``), the test oracle;
- SciPy's ``solve_ivp`` (RK45, ``rtol = 1e-6``) on the paper's run, with the NumPy law and
  with the compiled law as its right-hand side;
- ``simulate_batch`` on 1 thread against 2.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import dipolarnav as dn
from dipolarnav import Sphere, World
from dipolarnav.engines import _kernel
from dipolarnav.engines._reference import reference_states
from dipolarnav.engines._simulate import _pack
from dipolarnav.kinematics import state_derivative
from dipolarnav.laws._dispatch import law_tag

ROOT = Path(__file__).resolve().parents[1]
YARDSTICK = ROOT / "benchmarks" / "c" / "limit.c"


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def spec_loop(n_obstacles: int = 3):
    """The C yardstick's closed loop: the paper's world and start with the check gains
    (``k_u = 2e-3``, ``k_phi = 2``) of docs/mathematics.md."""
    paper = dn.scenarios.paper()
    obstacles = list(paper.world.obstacles[:n_obstacles])
    if n_obstacles > 3:  # as limit.c adds them: radius 2 on a circle of radius 120
        obstacles += [Sphere((120 * np.cos(i), 120 * np.sin(i), 10.0 * (i % 5) - 20), 2.0)
                      for i in range(3, n_obstacles)]
    return paper.replace(world=World(paper.world.radius, obstacles), k_u=2e-3, k_phi=2.0)


def shell_world(m: int) -> World:
    """The paper's three obstacles plus ``m - 3`` small ones spread over a sphere of radius 135
    (a Fibonacci lattice: disjoint for any m up to a few thousand, away from the path)."""
    paper = dn.scenarios.paper()
    extra = max(m - 3, 0)
    i = np.arange(extra) + 0.5
    polar = np.arccos(1 - 2 * i / max(extra, 1))
    azim = np.pi * (1 + 5**0.5) * i
    centres = 135 * np.c_[np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar), np.cos(polar)]
    obstacles = list(paper.world.obstacles[:min(m, 3)]) + [Sphere(c, 0.8) for c in centres]
    return World(paper.world.radius, obstacles)


def per_step(scenario, steps: int, repeats: int, locate: bool) -> tuple[float, np.ndarray]:
    """Median seconds per RK4 step of ``steps`` steps that never stop early, and the end state."""
    sc = scenario.replace(duration=steps * scenario.time_step, position_tolerance=1e-12,
                          stall_window=0.0)
    traj = dn.simulate(sc, record_every=steps + 1, locate_switches=locate)  # compile, warm up
    assert traj.metrics["steps"] == steps, traj.message
    t = median_time(lambda: dn.simulate(sc, record_every=steps + 1, locate_switches=locate),
                    repeats)
    return t / steps, traj.states[-1]


def yardstick(steps: int, repeats: int, m: int = 3) -> tuple[float, np.ndarray] | str:
    """ns per step and end state of the C yardstick, or why it could not be measured."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return "needs a C compiler (gcc or cc on PATH)"
    exe = Path(tempfile.mkdtemp(prefix="dipolarnav-bench-")) / "limit"
    build = subprocess.run([cc, "-O3", "-march=native", "-o", str(exe), str(YARDSTICK), "-lm"],
                           capture_output=True, text=True)
    if build.returncode != 0:
        return f"{Path(cc).name} could not build {YARDSTICK.name}: {build.stderr.strip()[:200]}"
    runs = []
    for _ in range(repeats):
        out = subprocess.run([str(exe), str(steps), "0.01", str(m)], check=True,
                             capture_output=True, text=True).stdout
        ns = float(re.search(r"ns_per_rk4_step ([0-9.]+)", out).group(1))
        final = np.array([float(x) for x in re.search(r"final (.*)", out).group(1).split()])
        runs.append((ns, final))
    return statistics.median(r[0] for r in runs) * 1e-9, runs[0][1]


def solve_ivp_runs(repeats: int) -> dict:
    from scipy.integrate import solve_ivp

    paper = dn.scenarios.paper()
    ours = dn.simulate(paper)
    t_end = ours.metrics["time_to_goal"]
    ctrl = paper.controller()
    params, obstacles = _pack(paper)
    out = np.empty(6)

    def numpy_rhs(t, y):
        return state_derivative(y, ctrl.command(y))

    def compiled_rhs(t, y):
        _kernel.derivative(y, params, obstacles, 0.0, 0.0, out, law_tag(0))
        return out.copy()

    res = {"t_end": t_end}
    for name, rhs in (("numpy_rhs", numpy_rhs), ("compiled_rhs", compiled_rhs)):
        sol = solve_ivp(rhs, (0.0, t_end), paper.start.state, method="RK45", rtol=1e-6)
        res[name] = {
            "seconds": median_time(lambda rhs=rhs: solve_ivp(rhs, (0.0, t_end), paper.start.state,
                                                             method="RK45", rtol=1e-6), repeats),
            "nfev": int(sol.nfev),
            "position_difference": float(np.linalg.norm(sol.y[:3, -1] - ours.states[-1, :3])),
        }
    res["ours_seconds"] = median_time(lambda: dn.simulate(paper), repeats)
    return res


def batch_runs(n: int, repeats: int) -> dict:
    paper = dn.scenarios.paper().replace(duration=20.0)
    rng = np.random.default_rng(0)
    starts = np.tile(paper.start.state, (n, 1))
    starts[:, :3] += rng.uniform(-4, 4, (n, 3))
    dn.simulate_batch(paper, starts=starts[:4], workers=2)
    res = {"vehicles": n, "steps_each": paper.n_steps}
    # 1 and 2 threads alternate, and the ratio is taken pair by pair: the machine's speed
    # drifts (shared hosts), and a drift between two separate series would bias the ratio.
    times: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(repeats):
        for workers in (1, 2):
            times[workers].append(median_time(
                lambda w=workers: dn.simulate_batch(paper, starts=starts, workers=w), 1))
    res["seconds_1"] = statistics.median(times[1])
    res["seconds_2"] = statistics.median(times[2])
    res["speedup"] = statistics.median(a / b for a, b in zip(times[1], times[2], strict=True))
    batch = dn.simulate_batch(paper, starts=starts, workers=1)
    kernel = sum(run.metrics["wall_time"] for run in batch)
    res["python_share"] = max(batch.wall_time - kernel, 0.0) / batch.wall_time
    return res


def scaling(ms, steps: int, repeats: int) -> dict:
    """Per-step cost in worlds of m obstacles. The speed gains are scaled down a million
    times, so that every world runs all its steps in free space (the paper's gains fly an
    empty world's vehicle into the boundary); a step does the same work whatever the gains."""
    paper = dn.scenarios.paper().replace(k_u=5e-9, k_z=2e-2)
    out = {}
    for m in ms:
        sc = paper.replace(world=shell_world(m))
        out[m] = {"plain": per_step(sc, steps, repeats, False)[0],
                  "located": per_step(sc, steps, repeats, True)[0]}
    return out


_STARTUP = r"""
import time, json, sys
t0 = time.perf_counter()
import dipolarnav as dn
t1 = time.perf_counter()
from dipolarnav.engines import _kernel
import numpy as np
sc = dn.scenarios.paper()
traj = dn.simulate(sc)              # loads the compiled kernel from the cache, then runs
t2 = time.perf_counter()
dn.simulate(sc)                     # the same run, everything loaded
t3 = time.perf_counter()
import matplotlib
matplotlib.use("Agg")
from dipolarnav.plotting import save_figures
save_figures(traj, sys.argv[1])
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "cache_load": (t2 - t1) - (t3 - t2), "simulation": t3 - t2,
                  "figures": t4 - t3}))
"""


def startup(repeats: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cli = shutil.which("dipolarnav")
        cmd = [cli] if cli else [sys.executable, "-m", "dipolarnav"]
        subprocess.run([*cmd, "run", "paper", "--out", tmp, "--quiet"], check=True)  # fill cache
        total = median_time(lambda: subprocess.run([*cmd, "run", "paper", "--out", tmp, "--quiet"],
                                                   check=True), repeats)
        splits = [json.loads(subprocess.run([sys.executable, "-c", _STARTUP, tmp], check=True,
                                            capture_output=True, text=True).stdout)
                  for _ in range(repeats)]
    res = {"cli_total": total}
    for key in splits[0]:
        res[key] = statistics.median(s[key] for s in splits)
    return res


_MEMORY = r"""
import json, resource, sys
import numpy as np
import dipolarnav as dn
what, size = sys.argv[1], float(sys.argv[2])
sc = dn.scenarios.paper()
dn.simulate(sc.replace(duration=1.0))
dn.simulate_batch(sc.replace(duration=0.1), starts=np.tile(sc.start.state, (2, 1)))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if what == "trajectory":
    traj = dn.simulate(sc.replace(duration=10_000.0 * size, position_tolerance=1e-12,
                                  stall_window=0.0))
    arrays = sum(a.nbytes for a in (traj.t, traj.states, traj.commands, traj.nearest))
    arrays += 3 * traj.potential.size * 8   # potential, clearance, yaw rate
    rows = len(traj.t)
else:
    n = int(10_000 * size)
    starts = np.tile(sc.start.state, (n, 1))
    starts[:, 2] += np.linspace(0.0, 5.0, n)
    batch = dn.simulate_batch(sc.replace(duration=2.0), starts=starts)
    arrays, rows = 0, len(batch)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"rows": rows, "arrays_mb": arrays / 2**20, "rss_before_mb": before / 1024,
                  "peak_rss_mb": after / 1024, "growth_mb": (after - before) / 1024}))
"""


def memory(smoke: bool = False) -> dict:
    scale = "0.01" if smoke else "1"
    return {what: json.loads(subprocess.run([sys.executable, "-c", _MEMORY, what, scale],
                                            check=True, capture_output=True, text=True).stdout)
            for what in ("trajectory", "batch")}


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, NumPy {np.__version__}, "
            f"Numba {__import__('numba').__version__}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, smaller sizes")
    parser.add_argument("--smoke", action="store_true",
                        help="tiny sizes and one repeat: that everything runs (the test suite)")
    parser.add_argument("--json", type=Path, help="also write the numbers as JSON")
    args = parser.parse_args()
    q = args.quick or args.smoke
    smoke = args.smoke
    repeats = 1 if smoke else 3 if q else 7
    steps = 2_000 if smoke else 20_000 if q else 100_000
    results: dict = {"machine": machine()}
    rows: list[tuple[str, str, str]] = []

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    log(f"machine: {results['machine']}")
    log("per-step cost, the C yardstick's closed loop ...")
    spec = spec_loop()
    plain, plain_end = per_step(spec, steps, repeats, locate=False)
    located, _ = per_step(spec, steps, repeats, locate=True)
    paper_located, _ = per_step(dn.scenarios.paper(), steps, repeats, locate=True)
    results["per_step"] = {"compiled_plain": plain, "compiled_located": located,
                           "compiled_paper_gains_located": paper_located}
    rows.append(("compiled, plain RK4 (C's loop)", f"{plain * 1e9:.0f} ns/step", "1"))
    rows.append(("compiled, switches located (C's loop)", f"{located * 1e9:.0f} ns/step",
                 f"{located / plain:.2f}x plain"))
    rows.append(("compiled, paper gains, located", f"{paper_located * 1e9:.0f} ns/step", ""))
    c = yardstick(steps, repeats)
    if isinstance(c, str):
        log(f"  C yardstick not measured: {c}")
        results["per_step"]["c_yardstick_not_measured"] = c
        rows.append(("C yardstick (benchmarks/c/limit.c)", "not measured", c))
    else:
        c_step, c_end = c
        results["per_step"]["c_yardstick"] = c_step
        results["per_step"]["end_state_difference_vs_c"] = float(np.abs(c_end - plain_end).max())
        rows.append(("C yardstick (gcc -O3 -march=native)", f"{c_step * 1e9:.0f} ns/step",
                     f"compiled plain is {c_step / plain:.2f}x faster; located "
                     f"{c_step / located:.2f}x"))
        rows.append(("  end state, compiled vs C (1e-6 printed)",
                     f"{results['per_step']['end_state_difference_vs_c']:.1e}", "max difference"))

    log("NumPy reference ...")
    n_ref = 20 if smoke else 100 if q else 300
    ref = median_time(lambda: reference_states(spec, n_ref), 3) / n_ref
    results["per_step"]["numpy_reference"] = ref
    rows.append(("NumPy reference (the oracle)", f"{ref * 1e6:.0f} us/step",
                 f"compiled is {ref / plain:.0f}x faster"))

    log("solve_ivp RK45 rtol 1e-6 on the paper's run ...")
    ivp = solve_ivp_runs(1 if smoke else 3 if q else 5)
    results["solve_ivp"] = ivp
    for name, label in (("numpy_rhs", "NumPy law"), ("compiled_rhs", "compiled law")):
        r = ivp[name]
        rows.append((f"solve_ivp RK45 rtol 1e-6, {label} ({r['nfev']} evals)",
                     f"{r['seconds'] * 1e3:.1f} ms",
                     f"simulate ({ivp['ours_seconds'] * 1e3:.1f} ms) is "
                     f"{r['seconds'] / ivp['ours_seconds']:.1f}x faster; end differs by "
                     f"{r['position_difference']:.1e}"))

    log("simulate_batch, 1 vs 2 threads ...")
    batch = batch_runs(20 if smoke else 200 if q else 1000, 1 if smoke else 3 if q else 7)
    results["batch"] = batch
    rows.append((f"simulate_batch {batch['vehicles']} x {batch['steps_each']} steps, 1 thread",
                 f"{batch['seconds_1']:.2f} s", ""))
    rows.append((f"simulate_batch {batch['vehicles']} x {batch['steps_each']} steps, 2 threads",
                 f"{batch['seconds_2']:.2f} s", f"{batch['speedup']:.2f}x one thread (Python "
                 f"outside the kernel: {batch['python_share']:.0%} of one thread's time)"))

    log("cost against the number of obstacles ...")
    ms = (0, 3, 10, 30, 100, 1000)
    scale = scaling(ms, 500 if smoke else 5_000 if q else 20_000, repeats)
    results["scaling"] = {str(m): v for m, v in scale.items()}
    base = scale[0]["plain"]
    slope = (scale[1000]["plain"] - scale[100]["plain"]) / 900
    for m in ms:
        rows.append((f"m = {m} obstacles", f"{scale[m]['plain'] * 1e9:.0f} ns/step plain, "
                     f"{scale[m]['located'] * 1e9:.0f} located",
                     f"{scale[m]['plain'] / base:.1f}x m = 0"))
    rows.append(("  cost per obstacle (m = 100..1000)", f"{slope * 1e9:.1f} ns", "linear: "
                 f"t(1000)/t(100) = {scale[1000]['plain'] / scale[100]['plain']:.1f}"))

    log("start-up in new processes ...")
    start = startup(1 if smoke else 3)
    results["startup"] = start
    rows.append(("`dipolarnav run paper`, figures included, new process",
                 f"{start['cli_total']:.2f} s",
                 f"import {start['import']:.2f}, cache load {start['cache_load']:.2f}, "
                 f"simulation {start['simulation']:.2f}, figures {start['figures']:.2f} s"))

    log("memory ...")
    mem = memory(smoke)
    results["memory"] = mem
    tr, bt = mem["trajectory"], mem["batch"]
    rows.append((f"recording {tr['rows']:,} steps", f"+{tr['growth_mb']:.0f} MB peak RSS",
                 f"its arrays: {tr['arrays_mb']:.0f} MB"))
    rows.append((f"batch of {bt['rows']:,} vehicles, no recording",
                 f"{bt['peak_rss_mb']:.0f} MB peak RSS", f"+{bt['growth_mb']:.0f} MB"))

    width = max(len(r[0]) for r in rows)
    width2 = max(len(r[1]) for r in rows)
    mode = 'smoke' if smoke else 'quick' if q else 'full'
    print(f"dipolarnav benchmark ({mode}): {results['machine']}")
    print(f"{'what':<{width}}  {'measured':<{width2}}  ratio / note")
    for a, b, c_ in rows:
        print(f"{a:<{width}}  {b:<{width2}}  {c_}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
