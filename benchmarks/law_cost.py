"""What each control law, bound and speed term costs per step, against the paper's law, measured
in the same run (alternating, best of the repeats).

Rows: the paper's law as the default run has it; with bounds of 1e300 (never reached: the
same states bit for bit); with the linear speed term; bounded; the settling-bank and the
body-rate laws. Every run is the paper's scenario, whole (17 528 steps). The bounds and the
linear term are run-time inputs of one kernel per law, so the first four rows run the same
machine code (what the unused bounds cost, against the kernels compiled without them before
2026-12-23, is measured in docs/laws.md).

Run: ``python benchmarks/law_cost.py`` (about a minute; ``--repeats``). The first run after
installing also compiles the kernel once per law (about 30 s each).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import dipolarnav as dn
from dipolarnav.engines._simulate import _Loop


def timed(scenario: dn.Scenario) -> tuple[float, np.ndarray]:
    """Nanoseconds per step of one whole run, and its final state."""
    loop = _Loop(scenario, None, True)
    t = time.perf_counter()
    loop.advance(loop.n_steps + 1)
    return (time.perf_counter() - t) / max(loop.steps, 1) * 1e9, loop.state.copy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="alternating repeats (15)")
    args = parser.parse_args()
    paper = dn.scenarios.paper()
    variants = {
        "paper (default)": paper,
        "paper, bounds of 1e300 (never reached)": paper.replace(max_speed=1e300, max_rates=1e300),
        "paper, k_l = 0.05": paper.replace(k_l=0.05),
        "paper, bounded (10, 1 rad/s)": paper.replace(max_speed=10.0, max_rates=1.0),
        "settling_bank": paper.replace(law="settling_bank"),
        "body_rate": paper.replace(law="body_rate"),
    }
    for scenario in variants.values():  # compile or load every law first
        dn.simulate(scenario, duration=0.1)
        timed(scenario.replace(duration=0.1))
    best = dict.fromkeys(variants, math.inf)
    finals = {}
    for _ in range(args.repeats):
        for name, scenario in variants.items():
            ns, final = timed(scenario)
            best[name] = min(best[name], ns)
            finals[name] = final
    same = np.array_equal(finals["paper (default)"],
                          finals["paper, bounds of 1e300 (never reached)"])
    base = best["paper (default)"]
    print("| variant | ns per step (best) | against the paper's law |")
    print("|---|---|---|")
    for name, ns in best.items():
        print(f"| {name} | {ns:.0f} | {ns / base:.3f} |")
    print(f"\nbounds never reached give the default run's final state bit for bit: {same}")


if __name__ == "__main__":
    main()
