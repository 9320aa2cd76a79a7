"""The control laws side by side: the paper's law against each variant, on the paper's scenario
and on the 1000 random worlds of the benchmark sweep (the same worlds and starts for every law).

Variants: the paper's law (eq. 4), with input bounds, the settling-bank law, the body-rate law
(with and without bounds), and the paper's law with the linear speed term. For each: success
rate (Wilson 95% interval), collisions, median time to goal, final heading and bank errors
(median and 95th percentile over the runs that reached the goal), RMS and peak body yaw rate,
peak speed, peak rates, minimum clearance and guarded (retaken) steps. Also the paper run for a
few level angles, and, with ``--figures DIR``, bank angle and heading error over time on the
paper's scenario for every law (``laws_history.png``, :func:`dipolarnav.plotting.history_figure`).

Run: ``python benchmarks/laws.py`` (1000 worlds, a few minutes on 2 cores), ``--worlds 200``
for a quicker look, ``--figures docs/laws`` to redraw the README's figure, ``--json FILE`` to
keep the numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import dipolarnav as dn
from dipolarnav.experiments._sweep_summary import wilson_interval

SWEEP = Path(__file__).parent / "sweeps" / "paper_random_worlds.toml"
BOUNDS = dict(max_speed=10.0, max_rates=1.0)

#: name -> the scenario changes that make the variant.
VARIANTS = {
    "paper": {},
    "paper, bounded": BOUNDS,
    "settling_bank": dict(law="settling_bank"),
    "body_rate": dict(law="body_rate"),
    "body_rate, bounded": dict(law="body_rate", **BOUNDS),
    "paper, k_l = 0.05": dict(k_l=0.05),
}

COLUMNS = ["success", "collisions", "time to goal", "heading err. (deg) median / 95%",
           "bank err. (rad) median / 95%", "RMS r median", "peak r median / max",
           "peak speed median / max", "peak input rate median / max", "min clearance", "guarded steps"]


def benchmark_worlds(n: int) -> list[dn.Scenario]:
    """The first ``n`` worlds and starts of the benchmark sweep, at its k = 4."""
    design = dn.SweepDesign.from_file(SWEEP)
    runs = [r for r in range(design.n_runs) if design.run_info(r).values["field.k"] == 4.0]
    return [design.scenario_for(r) for r in runs[:n]]


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if len(x) else math.nan


def row(batch: dn.BatchResult) -> dict:
    status = np.array([s.value for s in batch.status])
    reached = status == "reached"
    n = len(status)
    lo, hi = wilson_interval(int(reached.sum()), n)
    m = {name: batch.metric(name).astype(float) for name in (
        "final_heading_error", "final_bank_error", "rms_yaw_rate", "peak_yaw_rate", "peak_speed",
        "peak_w1", "peak_w2", "peak_w3", "peak_p", "peak_q", "min_clearance", "refined_steps")}
    ttg = np.array([np.nan if v is None else v for v in batch.metric("time_to_goal")], dtype=float)
    # The law's own inputs: Euler rates, or body rates for the body-rate law (its Euler rates
    # grow without bound near the Euler angles' gimbal lock, a property of the angles).
    body = batch[0].scenario.law == "body_rate"
    inputs = ("peak_p", "peak_q") if body else ("peak_w1", "peak_w2", "peak_w3")
    peak_rate = np.max([m[name] for name in inputs], axis=0)
    heading_deg = np.degrees(m["final_heading_error"][reached])
    bank = np.abs(m["final_bank_error"][reached])
    return {
        "runs": n,
        "success": float(reached.mean()), "success_interval": [lo, hi],
        "collisions": int(np.isin(status, ["collided", "left_workspace"]).sum()),
        "statuses": batch.counts(),
        "time_to_goal_median": float(np.nanmedian(ttg)) if reached.any() else math.nan,
        "heading_error_deg": [_pct(heading_deg, 50), _pct(heading_deg, 95)],
        "bank_error": [_pct(bank, 50), _pct(bank, 95)],
        "rms_yaw_rate_median": _pct(m["rms_yaw_rate"], 50),
        "peak_yaw_rate": [_pct(m["peak_yaw_rate"], 50), float(m["peak_yaw_rate"].max())],
        "peak_speed": [_pct(m["peak_speed"], 50), float(m["peak_speed"].max())],
        "peak_rate": [_pct(peak_rate, 50), float(peak_rate.max())],
        "min_clearance": float(m["min_clearance"].min()),
        "guarded_steps": int(m["refined_steps"].sum()),
        "runs_with_guarded_steps": int((m["refined_steps"] > 0).sum()),
    }


def cells(r: dict) -> list[str]:
    lo, hi = r["success_interval"]
    return [
        f"{100 * r['success']:.1f}% ({100 * lo:.1f}-{100 * hi:.1f})" if r["runs"] > 1
        else ("reached" if r["success"] else next(iter(r["statuses"]))),
        str(r["collisions"]),
        f"{r['time_to_goal_median']:.1f} s",
        "{:.1f} / {:.1f}".format(*r["heading_error_deg"]),
        "{:.3f} / {:.3f}".format(*r["bank_error"]),
        f"{r['rms_yaw_rate_median']:.3g}",
        "{:.3g} / {:.3g}".format(*r["peak_yaw_rate"]),
        "{:.3g} / {:.3g}".format(*r["peak_speed"]),
        "{:.3g} / {:.3g}".format(*r["peak_rate"]),
        f"{r['min_clearance']:.3g}",
        f"{r['guarded_steps']} in {r['runs_with_guarded_steps']} runs",
    ]


def table(rows: dict[str, dict]) -> str:
    lines = ["| law | " + " | ".join(COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(cells(r)) + " |" for name, r in rows.items()]
    return "\n".join(lines)


def figure(paper: dn.Scenario, path: Path) -> None:
    """The state over time on the paper's scenario, one colour per law (bank, heading error...)."""
    from dipolarnav.plotting import history_figure

    names = ("paper", "settling_bank", "body_rate", "paper, k_l = 0.05")
    runs = [dn.simulate(paper.replace(**VARIANTS[name])) for name in names]
    fig = history_figure(runs, labels=list(names))
    fig.suptitle("The paper's scenario under each law: the bank settles with settling_bank "
                 "and body_rate; k_l arrives 4x sooner")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=1000, help="random worlds (default 1000)")
    parser.add_argument("--figures", type=Path, metavar="DIR", help="write the figure there")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the numbers as JSON")
    args = parser.parse_args()
    paper = dn.scenarios.paper()
    dn.simulate(paper, duration=0.1)  # compile or load the kernel outside the timings
    results: dict = {"paper_scenario": {}, "random_worlds": {}, "level_angle": {}}
    for name, changes in VARIANTS.items():
        results["paper_scenario"][name] = row(dn.simulate_batch([paper.replace(**changes)],
                                                                progress=False))
    print("## The paper's scenario\n")
    print(table(results["paper_scenario"]))
    for law in ("settling_bank", "body_rate"):
        for level in (0.03, 0.1, 0.3):
            traj = dn.simulate(paper.replace(law=law, level_angle=level))
            results["level_angle"][f"{law}, level_angle = {level:g}"] = {
                "time_to_goal": traj.metrics["time_to_goal"],
                "heading_error_deg": math.degrees(traj.metrics["final_heading_error"]),
                "bank_error": traj.metrics["final_bank_error"],
                "rms_yaw_rate": traj.metrics["rms_yaw_rate"]}
    print("\n## The level angle, paper's scenario\n")
    print("| law, level angle | time to goal | heading error at arrival | bank error | RMS r |")
    print("|---|---|---|---|---|")
    for name, r in results["level_angle"].items():
        print(f"| {name} | {r['time_to_goal']:.1f} s | {r['heading_error_deg']:.1f} deg | "
              f"{r['bank_error']:+.3f} rad | {r['rms_yaw_rate']:.3g} |")
    worlds = benchmark_worlds(args.worlds)
    for name, changes in VARIANTS.items():
        t = time.perf_counter()
        batch = dn.simulate_batch([s.replace(**changes) for s in worlds], progress=False)
        results["random_worlds"][name] = row(batch)
        results["random_worlds"][name]["wall_time"] = time.perf_counter() - t
    print(f"\n## {len(worlds)} random worlds of {SWEEP.name} (k = 4), the same for every law\n")
    print(table(results["random_worlds"]))
    # Guarded steps exist for the steep fields of large k: how often do bounds spare them?
    results["guarded_k8"] = {}
    for name in ("paper", "paper, bounded", "body_rate", "body_rate, bounded"):
        batch = dn.simulate_batch([s.replace(k=8.0, **VARIANTS[name]) for s in worlds],
                                  progress=False)
        results["guarded_k8"][name] = row(batch)
    print(f"\n## The same {len(worlds)} worlds at k = 8\n")
    print(table(results["guarded_k8"]))
    if args.figures:
        figure(paper, args.figures / "laws_history.png")
        print(f"\nwrote {args.figures / 'laws_history.png'}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
