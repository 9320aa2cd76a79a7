"""The cost of ``field.k = "auto"``: one certification (dipolarnav.model._certify.certify_k) per goal.

For worlds of 1, 4, 8 and 12 obstacles (``worlds.random_scenario(seed, n_obstacles=n,
obstacle_radius=(5, 30))``, the paper's workspace R = 150, ``--worlds`` seeds each): the
median time of one certification on one core with the compile excluded (one warm-up call
first), the time of the cached call (the same world again, as every run of a sweep in that
world pays), and the k found. CPU time (this process's, one thread) is the measure: on a
shared host the wall time also counts the other processes' turns. Then
:func:`dipolarnav.find_k` (the NumPy search, the same grid) on the first ``--find-k-worlds``
worlds of each size, measured in the same process, and the ratio. Prints the host (CPU,
vector width) first.

    python benchmarks/k_auto.py                 # about a minute and a half
    python benchmarks/k_auto.py --worlds 3 --find-k-worlds 0
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import dipolarnav as dn  # noqa: E402
from dipolarnav.model._certify import AUTO_K_GRID, RANDOM_STARTS, certify_k  # noqa: E402

SIZES = (1, 4, 8, 12)


def host() -> str:
    """The CPU, its vector width (AVX2, AVX-512) and the software, one line."""
    model, flags = platform.processor() or "unknown CPU", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
    except OSError:
        pass
    width = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "SSE"
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    import numba

    return (f"machine: {model}, {cores} cores, vector width {width} "
            f"({'512' if width == 'AVX-512' else '256' if width == 'AVX2' else '128'} bits); "
            f"Python {platform.python_version()}, NumPy {np.__version__}, Numba {numba.__version__}")


def scenario(n: int, i: int) -> dn.Scenario:
    return dn.worlds.random_scenario(1000 * n + i, n_obstacles=n, obstacle_radius=(5, 30))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=10, help="worlds per obstacle count")
    parser.add_argument("--find-k-worlds", type=int, default=2,
                        help="of those, how many find_k also searches (slow: seconds each)")
    args = parser.parse_args()
    print(host())
    print(f"grid {', '.join(f'{k:g}' for k in AUTO_K_GRID)}; structured starts plus "
          f"{RANDOM_STARTS} seeded random ones per k; one thread")
    s = scenario(1, 0)
    certify_k(s.world, s.goal, s.vehicle_radius, s.eps)  # compile (or load) first
    rows = []
    for n in SIZES:
        first, cpu, cached, ks, starts, find, agree = [], [], [], [], [], [], 0
        for i in range(args.worlds):
            s = scenario(n, i)
            certify_k.cache_clear()
            t, c = time.perf_counter(), time.process_time()
            cert = certify_k(s.world, s.goal, s.vehicle_radius, s.eps)
            first.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
            t = time.perf_counter()
            again = certify_k(s.world, s.goal, s.vehicle_radius, s.eps)
            cached.append(time.perf_counter() - t)
            assert again is cert
            ks.append(cert.k)
            starts.append(cert.starts)
            if i < args.find_k_worlds:
                c = time.process_time()
                found = dn.find_k(s, grid=AUTO_K_GRID, progress=False)
                find.append((time.process_time() - c, cpu[-1]))
                agree += found.k == cert.k
        rows.append((n, first, cpu, cached, ks, starts, find, agree))
    print()
    print("| obstacles | worlds | certify_k, CPU time, median (min-max) | wall time, median | "
          "cached call | k found (median, range) | starts per k | find_k, CPU time, median | "
          "find_k / certify_k | same k |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n, first, cpu, cached, ks, starts, find, agree in rows:
        found = [k for k in ks if k is not None]
        kk = (f"{statistics.median(found):g} ({min(found):g}-{max(found):g})" if found
              else "none")
        if find:
            slow = statistics.median(t for t, _ in find)
            ratio = statistics.median(t / c for t, c in find)
            fk = f"{slow:.2f} s | {ratio:.0f}x | {agree}/{len(find)}"
        else:
            fk = "- | - | -"
        print(f"| {n} | {len(first)} | {1000 * statistics.median(cpu):.1f} ms "
              f"({1000 * min(cpu):.1f}-{1000 * max(cpu):.1f}) | "
              f"{1000 * statistics.median(first):.1f} ms | "
              f"{1e6 * statistics.median(cached):.0f} us | {kk} | "
              f"{int(statistics.median(starts))} | {fk} |")


if __name__ == "__main__":
    main()
