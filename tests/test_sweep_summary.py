"""The sweep summary: counts, rates, Wilson intervals, groups, failures, files, real runs."""

from __future__ import annotations

import csv
import doctest
import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest

import dipolarnav as dn
from dipolarnav.experiments import _sweep_summary as ss
from dipolarnav.experiments._sweep import load_results
from dipolarnav.experiments._sweep_summary import (
    SweepSummary,
    rows_from_trajectories,
    summarize,
    wilson_interval,
)

STATUSES = [s.value for s in dn.Status]
PNG = b"\x89PNG\r\n\x1a\n"


def fabricate(outcomes, parameters=None, *, n_points=1, seed0=1000):
    """A results table with the contract's columns; ``outcomes`` is one tuple per run.

    Each outcome is ``(status, lyapunov_ok)`` or ``(status, lyapunov_ok, extra)`` where
    ``extra`` overrides metrics (``min_clearance``, ``time_to_goal``, ...). Runs are numbered
    0.. with ``point = run % n_points`` and ``replicate = run // n_points``.
    """
    rows = []
    for run, outcome in enumerate(outcomes):
        status, ok = outcome[:2]
        extra = outcome[2] if len(outcome) > 2 else {}
        reached = status == "reached"
        rise = extra.get("max_potential_increase", -1e-8 if ok else 3e-6)
        row = {
            "run": run, "point": run % n_points, "replicate": run // n_points,
            "seed": seed0 + run // n_points,
            "n_obstacles": extra.get("n_obstacles", 3),
            "status": status, "success": bool(reached and ok),
            "message": f"{status} (run {run})",
            "field": "dipolar",
            "time_to_goal": extra.get("time_to_goal", 100.0 + run if reached else None),
            "final_time": 100.0 + run,
            "min_clearance": extra.get("min_clearance", 1.0 + run),
            "min_clearance_to": "obstacle 0",
            "path_length": extra.get("path_length", 50.0 + run),
            "max_potential_increase": rise,
            "lyapunov_check": "passed" if ok else f"FAILED: V rose by {rise:.3g} in one step",
            "steps": 1000 + run,
            "wall_time": 0.01,
        }
        rows.append(row)
    parameters = parameters or {}
    names = ["run", "point", "replicate", "seed", *parameters, "n_obstacles", "status", "success",
             "message", "field", "time_to_goal", "final_time", "min_clearance", "min_clearance_to",
             "path_length", "max_potential_increase", "lyapunov_check", "steps", "wall_time"]
    types = {"run": pa.int64(), "point": pa.int64(), "replicate": pa.int64(), "seed": pa.int64(),
             "n_obstacles": pa.int64(), "status": pa.string(), "success": pa.bool_(),
             "message": pa.string(), "field": pa.string(), "time_to_goal": pa.float64(),
             "final_time": pa.float64(), "min_clearance": pa.float64(),
             "min_clearance_to": pa.string(), "path_length": pa.float64(),
             "max_potential_increase": pa.float64(), "lyapunov_check": pa.string(),
             "steps": pa.int64(), "wall_time": pa.float64()}
    columns = {}
    for name in names:
        if name in parameters:
            values = list(parameters[name])
            assert len(values) == len(rows)
            present = [v for v in values if v is not None]
            kind = (pa.string() if present and isinstance(present[0], str) else
                    pa.int64() if present and all(isinstance(v, int) for v in present) else
                    pa.float64())
            columns[name] = pa.array(values, type=kind)
        else:
            columns[name] = pa.array([r[name] for r in rows], type=types[name])
    return pa.table(columns)


def _mixed():
    """12 runs over field.k = 1, 2, 4 (4 replicates): known outcomes."""
    outcomes = [("reached", True)] * 12
    outcomes[1] = ("collided", True, {"min_clearance": -0.2})   # k = 2
    outcomes[4] = ("stalled", True)                              # k = 2 (point 1)
    outcomes[5] = ("timeout", True)                              # k = 4
    outcomes[6] = ("reached", False)                             # k = 1: Lyapunov failure
    outcomes[9] = ("reached", False, {"max_potential_increase": 5e-5})  # k = 1
    ks = [[1.0, 2.0, 4.0][r % 3] for r in range(12)]
    # replicate = run // 3 with 3 points
    return fabricate(outcomes, {"field.k": ks}, n_points=3), outcomes, ks


# -- Wilson ------------------------------------------------------------------------------------

@pytest.mark.parametrize("k,n", [(0, 1), (1, 1), (0, 10), (3, 10), (10, 10), (997, 1000),
                                 (1, 7), (500, 1000), (0, 1000)])
def test_wilson_matches_scipy(k, n):
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ref.low, abs=1e-12)
    assert hi == pytest.approx(ref.high, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 5000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))),
       st.sampled_from([0.8, 0.9, 0.95, 0.99]))
def test_wilson_matches_scipy_everywhere(kn, confidence):
    k, n = kn
    ref = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    lo, hi = wilson_interval(k, n, confidence)
    assert lo == pytest.approx(ref.low, abs=1e-10) and hi == pytest.approx(ref.high, abs=1e-10)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_bad_input_and_no_trials():
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(dn.DipolarNavError, match="successes"):
        wilson_interval(5, 3)
    with pytest.raises(dn.DipolarNavError, match="confidence"):
        wilson_interval(1, 3, 1.5)


# -- counts, rates, groups -----------------------------------------------------------------------

def test_overall_counts_rates_and_alarms():
    table, outcomes, _ = _mixed()
    d = summarize(table, ["field.k"], directory="out/k").to_dict()
    assert d["runs"] == 12
    assert d["status_counts"] == {"reached": 9, "collided": 1, "left_workspace": 0, "stalled": 1,
                                  "timeout": 1, "diverged": 0, "step_limit": 0,
                                  "left_goal": 0}
    assert list(d["status_counts"]) == STATUSES
    assert d["success"]["count"] == 7 and d["success"]["rate"] == pytest.approx(7 / 12)
    ref = binomtest(7, 12).proportion_ci(method="wilson")
    assert d["success"]["ci95"] == pytest.approx([ref.low, ref.high])
    assert d["reached"]["count"] == 9 and d["reached"]["rate"] == pytest.approx(0.75)
    assert d["collisions"] == {"count": 1, "runs": [1]}
    assert d["stalls"] == {"count": 1, "runs": [4]}
    lyap = d["lyapunov_failures"]
    assert lyap["count"] == 2 and lyap["runs"] == [6, 9]
    assert lyap["v_rise"] == {"n": 2, "min": 3e-6, "max": 5e-5}
    assert lyap["reasons"] == {"V rose in a step": 2}
    assert d["contacts"] == {"count": 1, "runs": [1]}


def test_per_value_groups():
    table, outcomes, ks = _mixed()
    groups = summarize(table, ["field.k"]).to_dict()["by_parameter"]["field.k"]
    assert groups["binned"] is False
    assert [g["value"] for g in groups["values"]] == [1.0, 2.0, 4.0]
    by = {g["value"]: g for g in groups["values"]}
    for k in (1.0, 2.0, 4.0):
        rows = [i for i in range(12) if ks[i] == k]
        ok = sum(outcomes[i][0] == "reached" and outcomes[i][1] for i in rows)
        assert by[k]["n"] == len(rows) == 4
        assert by[k]["success"]["count"] == ok
        ref = binomtest(ok, 4).proportion_ci(method="wilson")
        assert by[k]["success"]["ci95"] == pytest.approx([ref.low, ref.high])
        for s in STATUSES:
            assert by[k]["status_counts"][s] == sum(outcomes[i][0] == s for i in rows)
        reached = [100.0 + i for i in rows if outcomes[i][0] == "reached"]
        assert by[k]["median_time_to_goal"] == pytest.approx(np.median(reached))
        clear = [-0.2 if i == 1 else 1.0 + i for i in rows]
        assert by[k]["median_min_clearance"] == pytest.approx(np.median(clear))
    assert by[1.0]["success"]["count"] == 2 and by[2.0]["status_counts"]["collided"] == 1
    # n_obstacles is always summarized
    assert [g["value"] for g in summarize(table, ["field.k"]).to_dict()["by_parameter"]
            ["n_obstacles"]["values"]] == [3]


def test_design_points_give_the_joint_outcome():
    # A 2 x 2 grid (k x obstacles), 3 replicates: success only for k = 8 with 10 obstacles
    # and for both k with 3, which the marginal tables cannot show.
    ks = [[4.0, 8.0, 4.0, 8.0][r % 4] for r in range(12)]
    obstacles = [[3, 3, 10, 10][r % 4] for r in range(12)]
    eps = [0.05 + 0.01 * r for r in range(12)]  # a [random] draw: varies within a point
    outcomes = [("stalled", True) if (obstacles[r] == 10 and ks[r] == 4.0) else ("reached", True)
                for r in range(12)]
    table = fabricate(outcomes, {"field.k": ks, "random_world.n_obstacles": obstacles,
                                 "field.eps": eps}, n_points=4)
    summary = summarize(table, ["random_world.n_obstacles", "field.k", "field.eps"])
    points = summary.to_dict()["by_point"]
    assert [g["point"] for g in points] == [0, 1, 2, 3]
    for g in points:
        rows = [r for r in range(12) if r % 4 == g["point"]]
        assert g["n"] == 3
        assert g["parameters"] == {"random_world.n_obstacles": obstacles[rows[0]],
                                   "field.k": ks[rows[0]], "n_obstacles": 3}
        assert g["success"]["count"] == sum(outcomes[r][0] == "reached" for r in rows)
    assert points[2]["status_counts"]["stalled"] == 3 and points[3]["success"]["rate"] == 1.0
    text = summary.text()
    assert "by design point:" in text
    line = next(t for t in text.splitlines() if t.strip().startswith("2 "))
    assert line.split()[1:4] == ["10", "4", "3"]  # obstacles, k, n; eps is not constant
    # One parameter: the points are that parameter's table already.
    assert "by design point" not in summarize(_mixed()[0], ["field.k"]).text()


def test_continuous_parameter_is_binned_by_quantiles():
    rng = np.random.default_rng(3)
    eps = rng.uniform(0.05, 0.2, 100)
    # success exactly when eps < 0.1: the bins' rates must follow
    outcomes = [("reached", True) if e < 0.1 else ("timeout", True) for e in eps]
    kind = ["dipolar" if i % 2 else "classic" for i in range(100)]
    table = fabricate(outcomes, {"field.eps": eps.tolist(), "field.kind": kind})
    by = summarize(table, ["field.eps", "field.kind"]).to_dict()["by_parameter"]
    p = by["field.eps"]
    assert p["binned"] is True and len(p["values"]) == ss.N_BINS
    edges = np.quantile(eps, np.linspace(0, 1, ss.N_BINS + 1))
    assert sum(g["n"] for g in p["values"]) == 100
    for b, g in enumerate(p["values"]):
        lo, hi = edges[b], edges[b + 1]
        assert g["range"] == pytest.approx([lo, hi])
        inside = (eps >= lo) & ((eps < hi) if b < ss.N_BINS - 1 else (eps <= hi))
        assert g["n"] == inside.sum() == 20
        assert g["success"]["count"] == int((inside & (eps < 0.1)).sum())
        assert g["label"].startswith(f"[{lo:.4g}, {hi:.4g}")
    # strings are not binned: one group per value, sorted
    assert [g["value"] for g in by["field.kind"]["values"]] == ["classic", "dipolar"]
    assert [g["n"] for g in by["field.kind"]["values"]] == [50, 50]


def test_integer_parameter_with_few_values_and_nulls():
    outcomes = [("reached", True)] * 6
    table = fabricate(outcomes, {"random_world.n_obstacles": [1, 2, 2, None, 6, 1]})
    g = summarize(table, ["random_world.n_obstacles"]).to_dict()["by_parameter"]
    values = g["random_world.n_obstacles"]["values"]
    assert [(v["value"], v["n"]) for v in values] == [(1, 2), (2, 2), (6, 1), (None, 1)]
    assert values[-1]["label"] == "null"


def test_all_null_parameter_empty_table_and_single_run(tmp_path):
    table = fabricate([("reached", True), ("timeout", True)], {"field.eps": [None, None]})
    s = summarize(table, ["field.eps"])
    values = s.to_dict()["by_parameter"]["field.eps"]["values"]
    assert [(v["value"], v["n"]) for v in values] == [(None, 2)]
    assert "nan" not in s.text().lower()

    empty = fabricate([], {"field.k": []})
    s = summarize(empty, ["field.k"])
    d = s.to_dict()
    assert d["runs"] == 0 and d["success"]["rate"] is None and d["success"]["ci95"] is None
    assert d["status_counts"] == dict.fromkeys(STATUSES, 0)
    text = s.text()
    assert text.splitlines()[1].startswith("0 runs: success n/a, reached n/a, collided 0")
    assert "nan" not in text.lower()
    written = s.write(tmp_path / "empty")
    assert all(p.stat().st_size > 0 for p in written.values())
    json.loads((tmp_path / "empty" / "summary.json").read_text())

    one = fabricate([("reached", True)], {"field.k": [4.0]})
    s = summarize(one, ["field.k"])
    assert s.headline().startswith("1 run: success 100.0% [20.7, 100.0] (95% CI)")
    assert s.to_dict()["distributions"]["time_to_goal"]["median"] == 100.0
    assert "nan" not in s.text().lower()


def test_distributions():
    rng = np.random.default_rng(0)
    clear = rng.uniform(0.5, 30, 50)
    outcomes = [("reached", True, {"min_clearance": c}) if i % 5 else ("timeout", True,
                {"min_clearance": c}) for i, c in enumerate(clear)]
    d = summarize(fabricate(outcomes), []).to_dict()["distributions"]
    for name, q in (("min", 0), ("q01", 0.01), ("q05", 0.05), ("median", 0.5), ("q95", 0.95),
                    ("max", 1)):
        assert d["min_clearance"][name] == pytest.approx(np.quantile(clear, q))
    t = [100.0 + i for i in range(50) if i % 5]
    assert d["time_to_goal"]["n"] == 40
    assert d["time_to_goal"]["median"] == pytest.approx(np.median(t))
    assert d["path_length"]["max"] == pytest.approx(99.0)


# -- failures, text, files ------------------------------------------------------------------------

def test_failures_listed_with_reproducing_commands(tmp_path):
    table, outcomes, ks = _mixed()
    s = summarize(table, ["field.k"], directory="my sweeps/k")
    failed = [i for i, o in enumerate(outcomes) if not (o[0] == "reached" and o[1])]
    assert [f["run"] for f in s.failures] == failed == [1, 4, 5, 6, 9]
    f = s.failures[0]
    assert (f["point"], f["replicate"], f["seed"]) == (1, 0, 1000)
    assert f["parameters"] == {"field.k": 2.0} and f["status"] == "collided"
    assert f["command"] == "dipolarnav run --from-sweep 'my sweeps/k' --run 1"
    assert s.failures[3]["lyapunov_check"].startswith("FAILED")

    s.write(tmp_path)
    with (tmp_path / "failures.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["run"]) for r in rows] == failed
    assert rows[0]["field.k"] == "2.0" and rows[0]["status"] == "collided"
    assert rows[2]["command"] == "dipolarnav run --from-sweep 'my sweeps/k' --run 5"
    assert set(rows[0]) >= {"run", "point", "replicate", "seed", "field.k", "status", "message",
                            "lyapunov_check", "command"}

    custom = summarize(table, ["field.k"], reproduce="repro {directory} {run}")
    assert custom.failures[0]["command"] == "repro DIR 1"
    with pytest.raises(dn.DipolarNavError, match="reproduce"):
        summarize(table, ["field.k"], reproduce="{nope}")


def test_text_report():
    table, _, _ = _mixed()
    text = summarize(table, ["field.k"], directory="out/k").text()
    lines = text.splitlines()
    ref = binomtest(7, 12).proportion_ci(method="wilson")
    assert lines[1] == (f"12 runs: success 58.3% [{100 * ref.low:.1f}, {100 * ref.high:.1f}] (95% CI), "
                        f"reached 75.0%, collided 1, left_workspace 0, stalled 1, timeout 1, diverged 0, "
                        f"step_limit 0, left_goal 0")
    assert "!! COLLISIONS: 1 run(s)" in text and "Runs: 1" in text
    assert "Lyapunov check failed on 2 reached run(s)" in text and "3e-06 .. 5e-05" in text
    assert "by field.k:" in text and "by n_obstacles:" in text
    table_lines = lines[lines.index("by field.k:") + 1:][:4]
    assert table_lines[0].split()[:2] == ["value", "n"]
    assert table_lines[1].split()[:3] == ["1", "4", "50.0%"]
    dist = {line.strip().split(",")[0]: line for line in lines
            if line.strip().startswith(("min clearance", "time to goal"))}
    assert dist["time to goal [s]"].split()[6:8] == ["9", "100"]   # n, min
    assert dist["min clearance [length units]"].split()[6:8] == ["12", "-0.2"]
    assert "  run 6 (point 0, replicate 2, seed 1002; field.k=1): reached: reached (run 6); " \
           "Lyapunov check: FAILED: V rose by 3e-06 in one step" in text
    assert "failed runs (success false): 5" in text
    assert "dipolarnav run --from-sweep out/k --run 9" in text
    assert "nan" not in text.lower()


def test_text_alarms_of_runs_that_left_the_workspace_or_diverged():
    """The alarm lines, word for word (written by one loop since issue 27)."""
    outcomes = [("reached", True), ("left_workspace", True), ("diverged", True),
                ("left_workspace", True), ("step_limit", True)]
    lines = summarize(fabricate(outcomes), []).text().splitlines()
    alarms = [line for line in lines if line.startswith("!! ")]
    assert alarms == ["!! LEFT THE WORKSPACE: 2 run(s). Runs: 1, 3",
                      "!! DIVERGED: 1 run(s). Runs: 2",
                      "!! STEP LIMIT: 1 run(s) needed a step shorter than the integrator "
                      "allows (stopped, not taken); see the failed runs below"]
    assert not [line for line in summarize(fabricate(outcomes[:1]), []).text().splitlines()
                if line.startswith("!! ")]


def test_text_lists_first_twenty_failures_and_points_to_csv():
    outcomes = [("timeout", True)] * 25 + [("reached", True)] * 5
    s = summarize(fabricate(outcomes), [], directory="d")
    text = s.text()
    assert text.count("dipolarnav run --from-sweep d --run") == 20
    assert "--run 19\n" in text and "--run 20\n" not in text
    assert "... and 5 more; the full list is in d/failures.csv" in text
    assert "COLLISIONS" not in text
    d = s.to_dict()["failures"]
    assert d["count"] == 25 and d["runs"] == list(range(25)) and len(d["first"]) == 25


def test_write_valid_json_round_trip_and_figures(tmp_path):
    table, _, _ = _mixed()
    s = summarize(table, ["field.k"], directory=str(tmp_path))
    written = s.write(tmp_path)
    text = (tmp_path / "summary.json").read_text()
    # strictly valid JSON: no NaN / Infinity tokens
    loaded = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert loaded == s.to_dict()
    assert loaded == json.loads(json.dumps(loaded))
    figures = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert figures == ["min_clearance.png", "status_counts.png", "success_by_field.k.png",
                       "success_by_n_obstacles.png", "time_to_goal.png"]
    for name in figures:
        data = (tmp_path / "figures" / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5000, name
    assert set(written) >= {"summary", "failures", "status_counts", "success_by_field.k"}


def test_nan_and_infinity_become_null():
    table = fabricate([("reached", True, {"max_potential_increase": float("-inf"),
                                          "min_clearance": float("nan")})])
    s = summarize(table, [])
    d = s.to_dict()
    assert d["distributions"]["min_clearance"] == {"n": 0, "min": None, "q01": None, "q05": None,
                                                   "median": None, "q95": None, "max": None}
    json.dumps(d, allow_nan=False)
    assert "nan" not in s.text().lower()


def test_bad_tables():
    table, _, _ = _mixed()
    with pytest.raises(dn.DipolarNavError, match="field.eps"):
        summarize(table, ["field.eps"])
    with pytest.raises(dn.DipolarNavError, match="missing column.*status"):
        summarize(table.drop_columns(["status"]), [])
    with pytest.raises(dn.DipolarNavError, match="pyarrow.Table"):
        summarize({"run": [1]}, [])


def test_load_results_concatenates_and_sorts(tmp_path):
    table, _, _ = _mixed()
    results = tmp_path / "results"
    results.mkdir()
    pq.write_table(table.slice(6, 6), results / "part-000001.parquet")
    pq.write_table(table.slice(0, 6), results / "part-000000.parquet")
    (results / "part-000002.parquet.tmp").write_text("half written")
    loaded = load_results(tmp_path)
    assert loaded.column("run").to_pylist() == list(range(12))
    assert loaded.equals(table)
    # a part where nobody reached, written without a schema: time_to_goal has the null type
    nobody = fabricate([("timeout", True)] * 2, {"field.k": [8.0, 8.0]}).to_pylist()
    for i, row in enumerate(nobody):
        row.update(run=12 + i, replicate=4)
    pq.write_table(pa.Table.from_pylist(nobody), results / "part-000002.parquet")
    assert pq.read_schema(results / "part-000002.parquet").field("time_to_goal").type == pa.null()
    merged = load_results(tmp_path)
    assert merged.num_rows == 14 and merged.schema.field("time_to_goal").type == pa.float64()
    d = summarize(merged, ["field.k"]).to_dict()
    assert d["status_counts"]["timeout"] == 3 and d["distributions"]["time_to_goal"]["n"] == 9
    with pytest.raises(dn.ScenarioError, match="no sweep results"):
        load_results(tmp_path / "nothing")
    (tmp_path / "empty" / "results").mkdir(parents=True)
    with pytest.raises(dn.ScenarioError, match="no sweep results"):
        load_results(tmp_path / "empty")
    (results / "part-000003.parquet").write_text("garbage")
    with pytest.raises(dn.ScenarioError, match="part-000003.parquet"):
        load_results(tmp_path)


def test_doctests():
    assert doctest.testmod(ss, optionflags=doctest.NORMALIZE_WHITESPACE).failed == 0


# -- real simulations ------------------------------------------------------------------------------

def test_real_runs_through_rows_from_trajectories(tmp_path):
    seeds = [1, 2, 3, 4, 5, 6]
    durations = [250.0, 250.0, 250.0, 30.0, 30.0, 250.0]
    scenarios = [dn.worlds.random_scenario(s).replace(duration=d)
                 for s, d in zip(seeds, durations, strict=True)]
    batch = dn.simulate_batch(scenarios, progress=False)
    table = rows_from_trajectories(batch.runs, runs=range(6), points=[0, 1] * 3,
                                   replicates=[0, 0, 1, 1, 2, 2], seeds=seeds,
                                   parameters={"simulation.duration": durations,
                                               "controller.k_phi": [[8.0, 8.0, 8.0]] * 6})
    metrics = list(batch.runs[0].metrics)
    assert table.column_names == ["run", "point", "replicate", "seed", "simulation.duration",
                                  "controller.k_phi", "n_obstacles", "status", "success",
                                  *[m for m in metrics if m != "status"]]
    assert table.schema.field("run").type == pa.int64()
    assert table.schema.field("simulation.duration").type == pa.float64()
    assert table.schema.field("controller.k_phi").type == pa.string()
    assert table.column("controller.k_phi")[0].as_py() == "[8.0, 8.0, 8.0]"
    assert table.schema.field("time_to_goal").type == pa.float64()
    assert table.schema.field("steps").type == pa.int64()
    assert table.schema.field("lyapunov_check").type == pa.string()
    assert table.column("n_obstacles").to_pylist() == [len(s.world.obstacles) for s in scenarios]

    s = summarize(table, ["simulation.duration", "controller.k_phi"], directory=tmp_path)
    d = s.to_dict()
    assert d["status_counts"] == {k: sum(v == k for v in (st.value for st in batch.status))
                                  for k in STATUSES}
    assert d["success"]["count"] == sum(t.success for t in batch.runs)
    assert d["status_counts"]["timeout"] >= 1          # the 30 s runs cannot arrive
    short = {g["value"]: g for g in d["by_parameter"]["simulation.duration"]["values"]}[30.0]
    assert short["n"] == 2 and short["status_counts"]["timeout"] == 2
    assert [f["run"] for f in s.failures] == [i for i, t in enumerate(batch.runs) if not t.success]
    clear = [t.metrics["min_clearance"] for t in batch.runs]
    assert d["distributions"]["min_clearance"]["min"] == pytest.approx(min(clear))

    pq.write_table(table, (tmp_path / "results").mkdir() or tmp_path / "results" / "part-000000.parquet")
    again = summarize(load_results(tmp_path), ["simulation.duration", "controller.k_phi"],
                      directory=tmp_path)
    assert again.to_dict() == d
    again.write(tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["runs"] == 6
    assert isinstance(again, SweepSummary) and "6 runs: success" in again.text()
