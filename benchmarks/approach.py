"""The settling approach (``controller.approach_rate``) measured on random single-vehicle worlds.

Worlds of :func:`dipolarnav.worlds.random_scenario` (1 to 8 obstacles of radius 5 to 20 in
``R = 150``), each with a random goal attitude and ``--starts`` random starts, flown with
``k = 8``, ``k_l = 0.05``, ``max_speed = 20``, ``stop_at_goal = false`` for 120 s: the runs fly
on after arriving, so that ``reached`` means "arrived and still within the tolerance at the
end". For each approach rate (none, 0.25, 0.5, 1, 2 1/s): the statuses, the final position
error, the heading error at arrival and at the end, the peak speed, the guard-halved steps and
the time to goal. ``--laws`` adds the paper's and the body-rate law with ``max_rates = 1``.

Run: ``python benchmarks/approach.py`` (160 worlds, one start each: 160 runs per row, about
10 s a row on 2 cores once the kernels are compiled); ``--worlds``, ``--starts`` to change
the study, ``--k 4`` for the same worlds at ``k = 4``, ``--rates none,0.5`` for other rates,
``--json FILE`` to keep the numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings

import numpy as np

import dipolarnav as dn

RATES = (None, 0.25, 0.5, 1.0, 2.0)
BASE = dict(k=8.0, k_l=0.05, max_speed=20.0, stop_at_goal=False, duration=120.0)


def worlds(n_worlds: int, n_starts: int, seed0: int = 1000,
           k: float = 8.0) -> list[tuple[dn.Scenario, np.ndarray]]:
    """``n_worlds`` random worlds, each with its goal attitude and ``n_starts`` start states.

    Parameters
    ----------
    n_worlds, n_starts : int
        How many worlds, and how many starts in each.
    seed0 : int
        The first world's seed (world ``i`` has seed ``seed0 + i``).
    k : float
        The field's exponent (the same worlds and starts for every ``k``).

    Returns
    -------
    list of (Scenario, ndarray)
        Each world's scenario (with :data:`BASE`) and its starts, shape ``(n_starts, 6)``.
    """
    base = dn.scenarios.paper().replace(**(BASE | dict(k=k)))
    out = []
    for i in range(n_worlds):
        seed = seed0 + i
        rng = np.random.default_rng(seed)
        goal = dn.Pose([0.0, 0.0, 0.0], [rng.uniform(-math.pi / 6, math.pi / 6),
                                          rng.uniform(-math.pi / 3, math.pi / 3),
                                          rng.uniform(-math.pi, math.pi)])
        sc = dn.worlds.random_scenario(seed, base.replace(goal=goal),
                                       n_obstacles=int(rng.integers(1, 9)),
                                       obstacle_radius=(5.0, 20.0))
        starts = [sc.start.state] + [
            dn.worlds.random_start(seed * 100 + j, sc.world, goal=goal).state
            for j in range(1, n_starts)]
        out.append((sc, np.array(starts, dtype=float)))
    return out


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def study(cases: list[tuple[dn.Scenario, np.ndarray]], changes: dict) -> dict:
    """Fly every start of every world with ``changes``, and summarise the runs.

    Parameters
    ----------
    cases : list
        What :func:`worlds` returns.
    changes : dict
        Scenario fields to replace (``approach_rate``, ``law``, ``max_rates``).

    Returns
    -------
    dict
        Counts by status, medians and extremes of the metrics (angles in degrees).
    """
    runs = []
    wall = time.perf_counter()
    for sc, starts in cases:
        runs += list(dn.simulate_batch(sc.replace(**changes), starts=starts).runs)
    wall = time.perf_counter() - wall
    metrics = [t.metrics for t in runs]
    statuses: dict[str, int] = {}
    for m in metrics:
        statuses[m["status"]] = statuses.get(m["status"], 0) + 1
    arrived = [m for m in metrics if m["time_to_goal"] is not None]
    errors = [m["final_position_error"] for m in metrics]
    end_speeds = [abs(float(t.commands[-1, 0])) for t in runs]
    return {
        "runs": len(metrics),
        "statuses": statuses,
        "reached": statuses.get("reached", 0),
        "final_position_error_median": float(np.median(errors)),
        "final_position_error_max_reached": max(
            (m["final_position_error"] for m in metrics if m["status"] == "reached"), default=None),
        "arrival_heading_deg_median": _median([math.degrees(m["arrival_heading_error"])
                                               for m in arrived]),
        "final_heading_deg_median": _median([math.degrees(m["final_heading_error"])
                                             for m in arrived]),
        "final_heading_deg_p95": (float(np.percentile([math.degrees(m["final_heading_error"])
                                                       for m in arrived], 95))
                                  if arrived else None),
        # |u| at the last state: at rest at the goal, or still circling it.
        "end_speed_median": float(np.median(end_speeds)),
        "end_speed_max": float(np.max(end_speeds)),
        "moving_at_the_end": int(sum(v > 1.0 for v in end_speeds)),
        "peak_speed_median": float(np.median([m["peak_speed"] for m in metrics])),
        "peak_speed_max": float(max(m["peak_speed"] for m in metrics)),
        "refined_steps": int(sum(m["refined_steps"] for m in metrics)),
        "refined_runs": int(sum(m["refined_steps"] > 0 for m in metrics)),
        "time_to_goal_median": _median([m["time_to_goal"] for m in arrived]),
        "lyapunov_failed": int(sum(m["lyapunov_check"].startswith("FAILED") for m in metrics)),
        "wall_time": wall,
    }


def _fmt(v, spec=".3g") -> str:
    return "-" if v is None else format(v, spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", type=int, default=160)
    parser.add_argument("--starts", type=int, default=1)
    parser.add_argument("--k", type=float, default=8.0, help="the field's exponent (default 8)")
    parser.add_argument("--rates", type=lambda text: [None if r == "none" else float(r)
                                                      for r in text.split(",")],
                        default=list(RATES), help="approach rates, e.g. none,0.5,1")
    parser.add_argument("--laws", action="store_true",
                        help="also the paper's and the body-rate law with max_rates = 1")
    parser.add_argument("--json", help="write the numbers here")
    args = parser.parse_args()
    warnings.simplefilter("ignore", dn.FlatFieldWarning)  # k = 8 is flat far from the goal
    cases = worlds(args.worlds, args.starts, k=args.k)
    rows = [(f"approach_rate = {rate}", dict(approach_rate=rate)) for rate in args.rates]
    if args.laws:
        for law in ("paper", "body_rate"):
            for rate in (None, 0.5, 1.0):
                rows.append((f"{law}, max_rates = 1, approach_rate = {rate}",
                             dict(law=law, max_rates=1.0, approach_rate=rate)))
    print(f"{args.worlds} worlds x {args.starts} starts; k = {args.k:g}, k_l = 0.05, max_speed = 20, "
          f"stop_at_goal = false, 120 s")
    print("| variant | reached (stayed) | other statuses | final position error median / max "
          "(reached) | speed at the end, median / max (runs above 1) | heading at arrival, "
          "median | heading at the end, median / 95% | peak speed median / max | guard-halved "
          "steps (runs) | time to goal, median |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    results = {}
    for name, changes in rows:
        r = study(cases, changes)
        results[name] = r
        others = ", ".join(f"{k} {v}" for k, v in sorted(r["statuses"].items()) if k != "reached")
        print(f"| {name} | {r['reached']} of {r['runs']} | {others or '-'} | "
              f"{_fmt(r['final_position_error_median'])} / "
              f"{_fmt(r['final_position_error_max_reached'])} | "
              f"{_fmt(r['end_speed_median'])} / {_fmt(r['end_speed_max'])} "
              f"({r['moving_at_the_end']}) | "
              f"{_fmt(r['arrival_heading_deg_median'], '.1f')} deg | "
              f"{_fmt(r['final_heading_deg_median'], '.1f')} / "
              f"{_fmt(r['final_heading_deg_p95'], '.1f')} deg | "
              f"{_fmt(r['peak_speed_median'])} / {_fmt(r['peak_speed_max'])} | "
              f"{r['refined_steps']} ({r['refined_runs']}) | "
              f"{_fmt(r['time_to_goal_median'], '.1f')} s |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
