"""Do the defaults arrive and stay? Random single-vehicle worlds flown with the defaults.

Worlds of :func:`dipolarnav.worlds.random_scenario` with ``random_goal=True`` (a random goal
pose, the world drawn around it): ``R = 150``, 1 to 12 obstacles of radius 5 to 25 (the
count drawn uniformly per world from the world's seed), a random start. Each world is flown
``stop_at_goal = false`` for 120 s, so that ``reached`` means "arrived and still within the
tolerance at the end" and ``left_goal`` that it arrived and did not stay. Variants, the same
worlds for each:

- ``defaults``: the :class:`~dipolarnav.Scenario` defaults (``k = "auto"``, ``k_l = 0.05``,
  ``max_speed = "auto"``, ``approach_rate = 0.5``);
- ``defaults, k = 4``: the same with ``k = 4`` (the old default);
- ``paper's law, k = 4``: ``k = 4``, no bound, ``k_l = 0``, no approach (the paper's law);
- with ``--laws``: the defaults under ``settling_bank`` and ``body_rate``, and ``body_rate``
  with ``max_rates = 1``.

For each: the statuses, contacts, the final position error of the runs that stayed, the
heading error at arrival and at the end (medians), the time to goal, the guard-halved steps
and the time ``k = "auto"`` took (certificates of the worlds, once each).

Run: ``python benchmarks/arrivals.py`` (1000 worlds; a few minutes on 2 cores once the
kernels are compiled), ``--worlds 200`` for a quicker look, ``--json FILE`` to keep the
numbers. Results in docs/laws.md ("Defaults that arrive").
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings

import numpy as np

import dipolarnav as dn
from dipolarnav.model._certify import certify_k

#: Each variant: the scenario fields it changes.
VARIANTS = {
    "defaults": {},
    "defaults, k = 4": {"k": 4.0},
    "paper's law, k = 4": {"k": 4.0, "max_speed": None, "k_l": 0.0, "approach_rate": None},
}
LAW_VARIANTS = {
    "defaults, settling_bank": {"law": "settling_bank"},
    "defaults, body_rate": {"law": "body_rate"},
    "defaults, body_rate, max_rates = 1": {"law": "body_rate", "max_rates": 1.0},
}


def random_worlds(n: int, seed0: int = 0) -> list[dn.Scenario]:
    """``n`` random single-vehicle scenarios with the defaults, flown on after arriving.

    Parameters
    ----------
    n : int
        How many worlds (world ``i`` has seed ``seed0 + i``).
    seed0 : int
        The first seed.

    Returns
    -------
    list of Scenario
    """
    base = dn.Scenario(world=dn.World(150.0), start=dn.Pose((100.0, 0.0, 0.0)),
                       stop_at_goal=False, duration=120.0)
    out = []
    for i in range(n):
        seed = seed0 + i
        n_obstacles = int(np.random.default_rng([seed, 99]).integers(1, 13))
        out.append(dn.worlds.random_scenario(seed, base, random_goal=True,
                                             n_obstacles=n_obstacles,
                                             obstacle_radius=(5.0, 25.0)))
    return out


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def study(scenarios: list[dn.Scenario], changes: dict) -> dict:
    """Fly every scenario with ``changes``; the counts and medians of what happened.

    Parameters
    ----------
    scenarios : list of Scenario
    changes : dict
        Scenario fields to replace.

    Returns
    -------
    dict
    """
    runs = [sc.replace(**changes) for sc in scenarios]
    certify = time.perf_counter()
    for sc in runs:
        if sc.k == "auto":
            sc.k_certificate()
    certify = time.perf_counter() - certify
    wall = time.perf_counter()
    batch = dn.simulate_batch(runs)
    wall = time.perf_counter() - wall
    metrics = [t.metrics for t in batch.runs]
    statuses: dict[str, int] = {}
    for m in metrics:
        statuses[m["status"]] = statuses.get(m["status"], 0) + 1
    arrived = [m for m in metrics if m["time_to_goal"] is not None]
    stayed = [m for m in metrics if m["status"] == "reached"]
    ks: dict[str, int] = {}
    for m in metrics:
        ks[f"{m['k']:g}"] = ks.get(f"{m['k']:g}", 0) + 1
    failures = [(sc.name, m["status"], m["message"]) for sc, m in zip(runs, metrics, strict=True)
                if m["status"] != "reached"]
    return {
        "runs": len(metrics),
        "statuses": statuses,
        "reached": statuses.get("reached", 0),
        "contacts": statuses.get("collided", 0) + statuses.get("left_workspace", 0),
        "k_used": ks,
        "final_position_error_max_stayed": max((m["final_position_error"] for m in stayed),
                                               default=None),
        "final_position_error_median_stayed": _median([m["final_position_error"]
                                                       for m in stayed]),
        "arrival_heading_deg_median": _median([math.degrees(m["arrival_heading_error"])
                                               for m in arrived]),
        "final_heading_deg_median": _median([math.degrees(m["final_heading_error"])
                                             for m in arrived]),
        "time_to_goal_median": _median([m["time_to_goal"] for m in arrived]),
        "peak_speed_max": float(max(m["peak_speed"] for m in metrics)),
        "refined_steps": int(sum(m["refined_steps"] for m in metrics)),
        "lyapunov_failed": int(sum(m["lyapunov_check"].startswith("FAILED") for m in metrics)),
        "certify_seconds": certify,
        "wall_time": wall,
        "failures": failures[:20],
    }


def _fmt(v, spec=".3g") -> str:
    return "-" if v is None else format(v, spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", type=int, default=1000)
    parser.add_argument("--laws", action="store_true", help="also the other laws")
    parser.add_argument("--json", help="write the numbers here")
    args = parser.parse_args()
    warnings.simplefilter("ignore", dn.FlatFieldWarning)
    scenarios = random_worlds(args.worlds)
    certify_k.cache_clear()
    variants = VARIANTS | (LAW_VARIANTS if args.laws else {})
    print(f"{args.worlds} random worlds (R = 150, 1-12 obstacles of radius 5-25, random goal "
          f"poses), stop_at_goal = false, 120 s")
    print("| variant | reached and stayed | other statuses | contacts | final error of those "
          "that stayed, median / max | heading error at arrival / at the end, medians | time "
          "to goal, median | guard-halved steps | k used | certifying / flying |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    results = {}
    for name, changes in variants.items():
        r = study(scenarios, changes)
        results[name] = r
        others = ", ".join(f"{k} {v}" for k, v in sorted(r["statuses"].items()) if k != "reached")
        ks = ", ".join(f"{k}: {v}" for k, v in sorted(r["k_used"].items(), key=lambda x: float(x[0])))
        print(f"| {name} | {r['reached']} of {r['runs']} ({100 * r['reached'] / r['runs']:.1f}%) "
              f"| {others or '-'} | {r['contacts']} | "
              f"{_fmt(r['final_position_error_median_stayed'])} / "
              f"{_fmt(r['final_position_error_max_stayed'])} | "
              f"{_fmt(r['arrival_heading_deg_median'], '.1f')} / "
              f"{_fmt(r['final_heading_deg_median'], '.1f')} deg | "
              f"{_fmt(r['time_to_goal_median'], '.1f')} s | {r['refined_steps']} | {ks} | "
              f"{r['certify_seconds']:.1f} s / {r['wall_time']:.1f} s |", flush=True)
        for failure in r["failures"][:5]:
            print(f"    {failure[0]}: {failure[1]}: {failure[2]}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
