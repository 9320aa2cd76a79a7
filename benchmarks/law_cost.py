"""What each control law, bound and speed term costs per step, against the paper's law, measured
in the same run (alternating, best of the repeats).

Rows: the paper's law as the default run compiles it; the same run forced through the kernel
compiled *with* bounds (infinite bounds, so the states are the same bit for bit: the cost of
the comparisons alone); the paper's law with the linear speed term; bounded; the settling-bank
and the body-rate laws. Every run is the paper's scenario, whole (17 528 steps).

Run: ``python benchmarks/law_cost.py`` (about a minute; ``--repeats``). The first run after
installing also compiles the kernel once per variant (about 10 s each).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import dipolarnav as dn
from dipolarnav._simulate import _Loop
from dipolarnav.laws._dispatch import law_tag


def timed(scenario: dn.Scenario, tag: tuple | None = None) -> tuple[float, np.ndarray]:
    """Nanoseconds per step of one whole run, and its final state."""
    loop = _Loop(scenario, None, True)
    if tag is not None:
        loop.law = tag
    t = time.perf_counter()
    loop.advance(loop.n_steps + 1)
    return (time.perf_counter() - t) / max(loop.steps, 1) * 1e9, loop.state.copy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="alternating repeats (15)")
    args = parser.parse_args()
    paper = dn.scenarios.paper()
    variants = {
        "paper (default)": (paper, None),
        "paper, kernel with bounds (all infinite)": (paper, law_tag(0, bounded=True)),
        "paper, k_l = 0.05": (paper.replace(k_l=0.05), None),
        "paper, bounded (10, 1 rad/s)": (paper.replace(max_speed=10.0, max_rates=1.0), None),
        "settling_bank": (paper.replace(law="settling_bank"), None),
        "body_rate": (paper.replace(law="body_rate"), None),
    }
    for scenario, tag in variants.values():  # compile or load every variant first
        dn.simulate(scenario, duration=0.1)
        timed(scenario.replace(duration=0.1), tag)
    best = dict.fromkeys(variants, math.inf)
    finals = {}
    for _ in range(args.repeats):
        for name, (scenario, tag) in variants.items():
            ns, final = timed(scenario, tag)
            best[name] = min(best[name], ns)
            finals[name] = final
    same = np.array_equal(finals["paper (default)"], finals["paper, kernel with bounds (all infinite)"])
    base = best["paper (default)"]
    print("| variant | ns per step (best) | against the paper's law |")
    print("|---|---|---|")
    for name, ns in best.items():
        print(f"| {name} | {ns:.0f} | {ns / base:.3f} |")
    print(f"\ninfinite bounds give the default run's final state bit for bit: {same}")


if __name__ == "__main__":
    main()
