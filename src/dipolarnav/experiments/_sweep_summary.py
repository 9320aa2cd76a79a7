"""The summary of a sweep: how often the controller succeeds, how close it gets, for which values.

A sweep writes one row per run to ``DIR/results/part-*.parquet`` (the columns are those of
``SWEEP_CONTRACT.md``: ``run``, ``point``, ``replicate``, ``seed``, one column per parameter,
``n_obstacles``, ``status``, ``success`` and every entry of :attr:`Trajectory.metrics`).
:func:`load_results` reads them back as one table, :func:`summarize` turns it into a
:class:`SweepSummary` (overall counts and rates with 95% Wilson intervals, the same per value
of each parameter, distributions of clearance and time to goal, every failed run with the
command that reproduces it) and :meth:`SweepSummary.write` stores ``summary.json``,
``failures.csv`` and ``figures/*.png``. :func:`rows_from_trajectories` builds such a table from
simulated :class:`Trajectory` objects.

Examples
--------
>>> import dipolarnav as dn
>>> from dipolarnav.experiments._sweep_summary import rows_from_trajectories, summarize
>>> paper = dn.scenarios.paper()
>>> runs = [dn.simulate(paper, record_every=1000), dn.simulate(paper, duration=5.0)]
>>> table = rows_from_trajectories(runs, parameters={"simulation.duration": [250.0, 5.0]})
>>> summary = summarize(table, ["simulation.duration"])
>>> print(summary.headline())  # doctest: +NORMALIZE_WHITESPACE
2 runs: success 50.0% [9.5, 90.5] (95% CI), reached 50.0%, collided 0, left_workspace 0,
stalled 0, timeout 1, diverged 0, step_limit 0, left_goal 0
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from statistics import NormalDist
from typing import Any

import numpy as np

from .._errors import DipolarNavError
from ..model._limits import check_path, check_strings, describe
from ..results._trajectory import TEXT_METRICS, Status, Trajectory, jsonable
from ._sweep_folder import atomic_write

__all__ = ["SweepSummary", "summarize", "rows_from_trajectories", "wilson_interval",
           "REPRODUCE", "BASE_COLUMNS", "MAX_DISCRETE_VALUES", "N_BINS", "TEXT_FAILURES"]

#: The default command that reproduces one run of a sweep.
REPRODUCE = "dipolarnav run --from-sweep {directory} --run {run}"
#: The columns every results table starts with (the parameters follow).
BASE_COLUMNS = ("run", "point", "replicate", "seed")
#: A numeric parameter with more distinct values than this is grouped into quantile bins.
MAX_DISCRETE_VALUES = 12
#: Number of quantile bins of a continuous parameter.
N_BINS = 5
#: Failed runs listed in :meth:`SweepSummary.text` (all of them are in ``failures.csv``).
#: The text report lists design points one by one up to this many (summary.json: all).
MAX_POINT_ROWS = 60
TEXT_FAILURES = 20
#: Failed runs given in full in ``summary.json`` (all their ids are listed).
JSON_FAILURES = 100

_STATUSES = [s.value for s in Status]
_QUANTILES = (("min", 0.0), ("q01", 0.01), ("q05", 0.05), ("median", 0.5), ("q95", 0.95),
              ("max", 1.0))
_REQUIRED = ("run", "point", "replicate", "seed", "status", "success")


# -- statistics ------------------------------------------------------------------------------

def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score confidence interval of a binomial proportion.

    Parameters
    ----------
    successes : int
        Number of successes, ``0 <= successes <= n``.
    n : int
        Number of trials.
    confidence : float
        Confidence level, in (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper bound, within [0, 1]; ``(nan, nan)`` when ``n == 0``.

    Raises
    ------
    DipolarNavError
        If the counts or the confidence are out of range.

    Examples
    --------
    >>> lo, hi = wilson_interval(997, 1000)
    >>> round(lo, 4), round(hi, 4)
    (0.9912, 0.999)
    """
    if n < 0 or not 0 <= successes <= n:
        raise DipolarNavError(f"wilson_interval: need 0 <= successes <= n, got {successes} of {n}")
    if not 0.0 < confidence < 1.0:
        raise DipolarNavError(f"wilson_interval: confidence must lie in (0, 1), got {confidence}")
    if n == 0:
        return math.nan, math.nan
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    p = successes / n
    z2n = z * z / n
    centre = (p + z2n / 2) / (1 + z2n)
    half = z / (1 + z2n) * math.sqrt(p * (1 - p) / n + z2n / (4 * n))
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def _proportion(count: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(count, n)
    return {"count": int(count), "n": int(n), "rate": count / n if n else None,
            "ci95": [lo, hi] if n else None}


def _finite(values) -> np.ndarray:
    a = np.array([math.nan if v is None else v for v in values], dtype=float)
    return a[np.isfinite(a)]


def _distribution(values) -> dict[str, Any]:
    a = _finite(values)
    out: dict[str, Any] = {"n": int(a.size)}
    for name, q in _QUANTILES:
        out[name] = float(np.quantile(a, q)) if a.size else None
    return out


def _median(values) -> float | None:
    a = _finite(values)
    return float(np.median(a)) if a.size else None


# -- reading and building tables -------------------------------------------------------------

def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, int | np.integer):
        return str(int(v))
    return repr(float(v))


#: Metrics whose inf is null in a results table, as in ``summary.json`` and a fleet sweep's
#: rows: ``min_separation``, no other vehicle came within the sensing radius (one vehicle's:
#: there is none).
NULL_IF_INFINITE = ("min_separation",)


def metric_column(name: str, values: list[Any]):
    """A pyarrow array of one column of a results table: strings, bools, int64, float64 (or
    float64 of nulls; :data:`TEXT_METRICS` strings, also where every value is null;
    :data:`NULL_IF_INFINITE` null for inf). The one writer of a run's metric into a sweep's
    rows (``run_sweep``'s parts, :func:`rows_from_trajectories`)."""
    import pyarrow as pa

    if name in NULL_IF_INFINITE:
        values = [None if isinstance(v, float) and math.isinf(v) else v for v in values]
    if name in TEXT_METRICS:
        return pa.array(values, type=pa.string())
    present = [v for v in values if v is not None]
    if any(isinstance(v, list | tuple | np.ndarray) for v in present):
        values = [None if v is None else _toml_value(v) for v in values]
        return pa.array(values, type=pa.string())
    if present and all(isinstance(v, str) for v in present):
        return pa.array(values, type=pa.string())
    if present and all(isinstance(v, bool | np.bool_) for v in present):
        return pa.array([None if v is None else bool(v) for v in values], type=pa.bool_())
    if present and all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in present):
        return pa.array([None if v is None else int(v) for v in values], type=pa.int64())
    try:
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    except (TypeError, ValueError) as err:
        raise DipolarNavError(f"{name}: values must be numbers, strings or vectors ({err})") from err


def rows_from_trajectories(trajectories: Sequence[Trajectory], *, runs: Sequence[int] | None = None,
                           points: Sequence[int] | None = None,
                           replicates: Sequence[int] | None = None,
                           seeds: Sequence[int] | None = None,
                           parameters: Mapping[str, Sequence[Any]] | None = None,
                           n_obstacles: Sequence[int] | None = None):
    """The results table of a sweep (the contract's columns and types) from simulated runs.

    Columns, in order: ``run``, ``point``, ``replicate``, ``seed`` (int64), one column per
    parameter (int64 if every value is an integer, float64 for numbers, string for strings,
    vectors as their TOML form such as ``"[4.0, 4.0, 8.0]"``), ``n_obstacles`` (int64),
    ``status`` (string), ``success`` (bool), then every entry of :attr:`Trajectory.metrics`
    but ``status``, in its order (``None`` as null).

    Parameters
    ----------
    trajectories : sequence of Trajectory
        One per run (for instance ``simulate_batch(...).runs``).
    runs, points, replicates, seeds : sequence of int, optional
        One per run; by default ``runs = points = 0, 1, 2 ...``, ``replicates = seeds = 0``.
    parameters : mapping of key path to sequence, optional
        Each parameter's value for every run (``None`` for a missing value).
    n_obstacles : sequence of int, optional
        Obstacles of each run's world; by default read from ``trajectory.scenario``.

    Returns
    -------
    pyarrow.Table

    Raises
    ------
    DipolarNavError
        If a sequence has the wrong length, or ``n_obstacles`` is not given and a trajectory
        has no scenario.
    """
    import pyarrow as pa

    trajectories = list(trajectories)
    n = len(trajectories)
    defaults = {"run": range(n), "point": range(n), "replicate": [0] * n, "seed": [0] * n}
    given = {"run": runs, "point": points, "replicate": replicates, "seed": seeds}
    columns: dict[str, Any] = {}
    for name in BASE_COLUMNS:
        values = list(defaults[name] if given[name] is None else given[name])
        if len(values) != n:
            raise DipolarNavError(f"{name}: {len(values)} values for {n} trajectories")
        columns[name] = pa.array([int(v) for v in values], type=pa.int64())
    for name, values in (parameters or {}).items():
        values = list(values)
        if len(values) != n:
            raise DipolarNavError(f"parameters[{name!r}]: {len(values)} values for {n} trajectories")
        if name in columns or name in ("n_obstacles", "status", "success"):
            raise DipolarNavError(f"parameters[{name!r}]: clashes with a column of the results table")
        columns[name] = metric_column(name, values)
    if n_obstacles is None:
        if any(t.scenario is None for t in trajectories):
            raise DipolarNavError("n_obstacles: required when a trajectory has no scenario")
        n_obstacles = [len(t.scenario.world.obstacles) for t in trajectories]
    n_obstacles = list(n_obstacles)
    if len(n_obstacles) != n:
        raise DipolarNavError(f"n_obstacles: {len(n_obstacles)} values for {n} trajectories")
    columns["n_obstacles"] = pa.array([int(v) for v in n_obstacles], type=pa.int64())
    columns["status"] = pa.array([t.status.value for t in trajectories], type=pa.string())
    columns["success"] = pa.array([bool(t.success) for t in trajectories], type=pa.bool_())
    names: list[str] = []
    for t in trajectories:
        names += [k for k in t.metrics if k not in names and k != "status"]
    for name in names:
        if name in columns:
            raise DipolarNavError(f"metric {name!r}: clashes with a parameter of the same name")
        columns[name] = metric_column(name, [t.metrics.get(name) for t in trajectories])
    if not trajectories:
        return pa.table({k: v for k, v in columns.items()})
    return pa.table(columns)


# -- grouping by parameter -------------------------------------------------------------------

def _fmt_number(v: float) -> str:
    return f"{v:.4g}"


def _label(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, float):
        return _fmt_number(v)
    return str(v)


def _groups(values: list[Any]) -> tuple[bool, list[tuple[Any, str, list[float] | None, np.ndarray]]]:
    """(binned, [(value, label, range or None, row indices)]) for one parameter column."""
    idx = np.arange(len(values))
    present = [v for v in values if v is not None]
    numeric = bool(present) and all(isinstance(v, int | float) and not isinstance(v, bool)
                                    for v in present)
    is_none = np.array([v is None for v in values], dtype=bool)
    groups: list[tuple[Any, str, list[float] | None, np.ndarray]] = []
    binned = False
    distinct = set(present)
    if numeric and len(distinct) > MAX_DISCRETE_VALUES:
        binned = True
        x = np.array([math.nan if v is None else float(v) for v in values])
        finite = np.isfinite(x)
        edges = np.unique(np.quantile(x[finite], np.linspace(0.0, 1.0, N_BINS + 1)))
        inner = edges[1:-1]
        which = np.searchsorted(inner, x, side="right")
        for b in range(len(edges) - 1):
            lo, hi = float(edges[b]), float(edges[b + 1])
            close = "]" if b == len(edges) - 2 else ")"
            label = f"[{_fmt_number(lo)}, {_fmt_number(hi)}{close}"
            groups.append((label, label, [lo, hi], idx[finite & (which == b)]))
        other = ~finite & ~is_none
        if other.any():
            groups.append(("non-finite", "non-finite", None, idx[other]))
    else:
        if numeric:
            x = np.array([math.nan if v is None else float(v) for v in values])
            for v in sorted(distinct, key=float):
                groups.append((v, _label(v), None, idx[x == float(v)]))
        else:
            for v in sorted(distinct, key=lambda v: (type(v).__name__, str(v))):
                rows = idx[[u is not None and type(u) is type(v) and u == v for u in values]]
                groups.append((v, _label(v), None, rows))
    if is_none.any():
        groups.append((None, "null", None, idx[is_none]))
    return binned, groups


# -- the summary ----------------------------------------------------------------------------

@dataclass
class _Summary:
    """What a sweep of either kind found: its JSON-able ``data`` and its failed runs, and the
    files both kinds write from them (:class:`SweepSummary`, and
    :class:`~dipolarnav.fleet.FleetSweepSummary` of a fleet sweep, say what is in them)."""

    data: dict[str, Any]
    failures: list[dict[str, Any]] = field(default_factory=list)
    parameters: list[str] = field(default_factory=list)
    directory: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The summary as JSON-able data (NaN and infinities as ``None``), what summary.json holds."""
        return jsonable(self.data)

    def _failure_fields(self) -> list[str]:
        """The columns of failures.csv after the run's ids and parameters (keys of a failure)."""
        raise NotImplementedError

    def _write_figures(self, folder: Path) -> dict[str, Path]:
        return {}  # a fleet sweep's summary has none

    def write(self, directory: str | Path) -> dict[str, Path]:
        """Write ``summary.json``, ``failures.csv`` and the figures (``figures/*.png``, of a
        sweep of single vehicles) into ``directory``, each atomically.

        Parameters
        ----------
        directory : str or Path
            Created if missing (usually the sweep's output folder).

        Returns
        -------
        dict
            Name -> path of every file written (``"summary"``, ``"failures"``, the figures).
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        written: dict[str, Path] = {}
        path = out / "summary.json"
        atomic_write(path, json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")
        written["summary"] = path
        fields = self._failure_fields()
        text = io.StringIO(newline="")
        w = csv.writer(text)  # None as the empty string
        w.writerow([*BASE_COLUMNS, *self.parameters, *fields])
        for f in self.failures:
            w.writerow([*(f[c] for c in BASE_COLUMNS),
                        *(f["parameters"].get(p) for p in self.parameters),
                        *(f[c] for c in fields)])
        written["failures"] = out / "failures.csv"
        atomic_write(written["failures"], text.getvalue())  # a full disk leaves the old file
        written.update(self._write_figures(out / "figures"))
        return written


@dataclass
class SweepSummary(_Summary):
    """What a sweep found, computed by :func:`summarize`.

    Attributes
    ----------
    data : dict
        The summary as plain JSON-able values (:meth:`to_dict` returns a copy); undefined
        numbers (a rate over no runs, a median of nothing) are ``None``.
    failures : list of dict
        Every run that did not succeed, in run order: ``run``, ``point``, ``replicate``,
        ``seed``, ``parameters`` (a dict), ``n_obstacles``, ``status``, ``message``,
        ``lyapunov_check`` and ``command`` (its reproducing command).
    parameters : list of str
        The parameters summarized, in the order given.
    directory : str or None
        The sweep folder named in the reproducing commands.
    """

    _table_columns: dict[str, list[Any]] = field(default_factory=dict, repr=False)

    # -- text

    def headline(self) -> str:
        """One line: runs, success and reached rates (95% CI), count of every failing status."""
        d = self.data
        n = d["runs"]
        counts = d["status_counts"]
        rest = ", ".join(f"{s} {counts[s]}" for s in _STATUSES if s != Status.REACHED.value)
        return (f"{n} run{'' if n == 1 else 's'}: success {_rate_ci(d['success'])}, "
                f"reached {_rate(d['reached'])}, {rest}")

    def text(self) -> str:
        """The report for a terminal: headline, alarms, per-parameter tables, distributions, failures."""
        d = self.data
        out = [f"sweep {self.directory}" if self.directory else "sweep summary", self.headline()]
        coll = d["collisions"]
        if coll["count"]:
            out += ["", f"!! COLLISIONS: {coll['count']} run(s) collided with an obstacle; the theory "
                        f"says none can. Runs: {_id_list(coll['runs'])}"]
        for key, alarm in (("left_workspace", "LEFT THE WORKSPACE"), ("diverged", "DIVERGED")):
            if d[key]["count"]:
                out += [f"!! {alarm}: {d[key]['count']} run(s). Runs: {_id_list(d[key]['runs'])}"]
        step_limits = d["status_counts"].get(Status.STEP_LIMIT.value, 0)
        if step_limits:
            out += [f"!! STEP LIMIT: {step_limits} run(s) needed a step shorter than the "
                    f"integrator allows (stopped, not taken); see the failed runs below"]
        lyap = d["lyapunov_failures"]
        if lyap["count"]:
            line = (f"Lyapunov check failed on {lyap['count']} reached run(s) (reached, not counted "
                    f"as success): runs {_id_list(lyap['runs'])}")
            rise = lyap["v_rise"]
            if rise["n"]:
                span = (_fmt_number(rise["min"]) if rise["min"] == rise["max"] else
                        f"{_fmt_number(rise['min'])} .. {_fmt_number(rise['max'])}")
                line += f"; V rose by {span} in one step in {rise['n']} of them"
            out += ["", line]
        if d["stalls"]["count"]:
            out += [f"stalled: {d['stalls']['count']} run(s), V no longer falling or no progress "
                    f"(likely held by spurious minima of V: dipolarnav check): "
                    f"{_id_list(d['stalls']['runs'])}"]

        for name in self.parameters + (["n_obstacles"] if "n_obstacles" in d["by_parameter"]
                                       and "n_obstacles" not in self.parameters else []):
            out += ["", *self._parameter_table(name)]

        points = d.get("by_point", [])
        if 1 < len(points) <= MAX_POINT_ROWS and len(self.parameters) > 1:
            out += ["", *self._point_table(points)]

        rows = [["", "n", "min", "1%", "5%", "median", "95%", "max"]]
        for key, title in (("min_clearance", "min clearance [length units], all runs"),
                           ("time_to_goal", "time to goal [s], reached runs"),
                           ("path_length", "path length [length units], all runs")):
            dist = d["distributions"][key]
            rows.append([title, str(dist["n"]), *(_opt(dist[q]) for q, _ in _QUANTILES)])
        out += ["", "distributions:", *_aligned(rows)]
        clear = d["distributions"]["min_clearance"]
        if clear["n"]:
            out.append(f"  runs with min clearance <= 0 (contact): {d['contacts']['count']}")

        fails = self.failures
        out += ["", f"failed runs (success false): {len(fails)}"]
        for f in fails[:TEXT_FAILURES]:
            params = ", ".join(f"{k}={_label(v)}" for k, v in f["parameters"].items())
            lyapunov = "" if f["lyapunov_check"] == "passed" else f"; Lyapunov check: {f['lyapunov_check']}"
            out.append(f"  run {f['run']} (point {f['point']}, replicate {f['replicate']}, "
                       f"seed {f['seed']}{'; ' + params if params else ''}): {f['status']}: "
                       f"{f['message']}{lyapunov}")
            out.append(f"      {f['command']}")
        if len(fails) > TEXT_FAILURES:
            where = (str(Path(self.directory) / "failures.csv") if self.directory
                     else "failures.csv (written by SweepSummary.write)")
            out.append(f"  ... and {len(fails) - TEXT_FAILURES} more; the full list is in {where}")
        return "\n".join(out)

    def _parameter_table(self, name: str) -> list[str]:
        p = self.data["by_parameter"][name]
        title = f"by {name}" + (f" ({N_BINS} quantile bins)" if p["binned"] else "")
        header = ["value", "n", "success [95% CI]", "reached", "collided", "left_ws", "stalled",
                  "timeout", "diverged", "t_goal med [s]", "clear med"]
        rows = [header]
        for g in p["values"]:
            c = g["status_counts"]
            rows.append([g["label"], str(g["n"]), _rate_ci(g["success"], short=True), _rate(g["reached"]),
                         str(c["collided"]), str(c["left_workspace"]), str(c["stalled"]),
                         str(c["timeout"]), str(c["diverged"]), _opt(g["median_time_to_goal"]),
                         _opt(g["median_min_clearance"])])
        if len(rows) == 1:
            rows.append(["(no runs)"] + [""] * (len(header) - 1))
        return [title + ":", *_aligned(rows)]


    def _point_table(self, points: list[dict[str, Any]]) -> list[str]:
        names = [p for p in self.parameters if all(p in g["parameters"] for g in points)]
        header = ["point", *names, "n", "success [95% CI]", "reached", "collided", "stalled",
                  "timeout", "t_goal med [s]", "clear med"]
        rows = [header]
        for g in points:
            c = g["status_counts"]
            rows.append([str(g["point"]), *(_label(g["parameters"][p]) for p in names), str(g["n"]),
                         _rate_ci(g["success"], short=True), _rate(g["reached"]), str(c["collided"]),
                         str(c["stalled"]), str(c["timeout"]), _opt(g["median_time_to_goal"]),
                         _opt(g["median_min_clearance"])])
        return ["by design point:", *_aligned(rows)]

    # -- files

    def _failure_fields(self) -> list[str]:
        return ["n_obstacles", "status", "message", "lyapunov_check", "command"]

    def _write_figures(self, folder: Path) -> dict[str, Path]:
        from matplotlib.figure import Figure

        folder.mkdir(parents=True, exist_ok=True)
        d = self.data
        figures: dict[str, Figure] = {}
        names = list(self.parameters)
        if "n_obstacles" in d["by_parameter"] and "n_obstacles" not in names:
            names.append("n_obstacles")
        for name in names:
            figures[f"success_by_{_safe(name)}"] = _success_figure(name, d["by_parameter"][name])
        cols = self._table_columns
        figures["min_clearance"] = _clearance_figure(cols.get("min_clearance", []))
        reached = [t for t, s in zip(cols.get("time_to_goal", []), cols.get("status", []), strict=True)
                   if s == Status.REACHED.value]
        figures["time_to_goal"] = _histogram_figure(
            reached, "time to goal [s]", f"time to goal of the reached runs (n = {len(_finite(reached))})")
        figures["status_counts"] = _status_figure(d["status_counts"], d["runs"])
        written = {}
        for key, fig in figures.items():
            path = folder / f"{key}.png"
            atomic_write(path, lambda tmp, fig=fig: fig.savefig(tmp, dpi=100, format="png"))
            written[key] = path
        return written


def _aligned(rows: list[list[str]], indent: str = "  ") -> list[str]:
    """Rows of cells as text columns: the first left-aligned, the others right-aligned."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for r in rows:
        cells = [r[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(r[1:], widths[1:], strict=True)]
        lines.append(indent + "  ".join(cells).rstrip())
    return lines


def _rate(p: dict[str, Any]) -> str:
    return "n/a" if p["rate"] is None else f"{100 * p['rate']:.1f}%"


def _rate_ci(p: dict[str, Any], short: bool = False) -> str:
    if p["rate"] is None:
        return "n/a"
    lo, hi = p["ci95"]
    return f"{100 * p['rate']:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]" + ("" if short else " (95% CI)")


def _opt(v: float | None) -> str:
    return "n/a" if v is None else _fmt_number(v)


def _id_list(ids: list[int], limit: int = 30) -> str:
    text = ", ".join(str(i) for i in ids[:limit])
    return text + (f", ... ({len(ids) - limit} more)" if len(ids) > limit else "")


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "parameter"


# -- figures ---------------------------------------------------------------------------------

def _no_data(ax, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def _success_figure(name: str, p: dict[str, Any]):
    from matplotlib.figure import Figure

    groups = [g for g in p["values"] if g["n"]]
    total = sum(g["n"] for g in groups)
    fig = Figure(figsize=(max(6.0, 0.9 * len(groups) + 3.0), 4.6), layout="constrained")
    ax = fig.add_subplot()
    if groups:
        x = np.arange(len(groups))
        rate = np.array([g["success"]["rate"] for g in groups])
        lo = np.array([g["success"]["ci95"][0] for g in groups])
        hi = np.array([g["success"]["ci95"][1] for g in groups])
        # The reached marks sit beside the success points, so both show where they are equal.
        ax.errorbar(x - 0.08, rate, yerr=[rate - lo, hi - rate], fmt="o", capsize=4, color="C0",
                    label="success (95% Wilson CI)")
        reached = [g["reached"]["rate"] for g in groups]
        ax.plot(x + 0.08, reached, "x", color="C2", markersize=8, label="reached")
        for xi, g in zip(x, groups, strict=True):
            ax.annotate(f"n={g['n']}", (xi, 0.0), xytext=(0, 4), textcoords="offset points",
                        ha="center", fontsize=8, color="0.3")
        ax.set_xticks(x, [g["label"] for g in groups], rotation=30 if len(groups) > 6 or
                      max(len(g["label"]) for g in groups) > 8 else 0)
        ax.set_xlim(-0.6, len(groups) - 0.4)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    else:
        _no_data(ax, "no runs")
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlabel(name + (" (quantile bins)" if p["binned"] else ""))
    ax.set_ylabel("fraction of runs")
    ax.set_title(f"success rate by {name} (n = {total})")
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def _clearance_figure(values):
    from matplotlib.figure import Figure
    from matplotlib.scale import SymmetricalLogTransform
    from matplotlib.ticker import MaxNLocator

    a = _finite(values)
    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    contacts = int((a <= 0).sum())
    positive = a[a > 0]
    if a.size:
        label = "min clearance [length units]"
        if positive.size and positive.max() > 10 * positive.min():
            # Orders of magnitude: a log axis that is linear near 0, so that 0 and contacts show.
            linthresh = 10.0 ** math.floor(math.log10(positive.min()))
            transform = SymmetricalLogTransform(10, linthresh, 1.0)
            lo, hi = transform.transform(np.array([[min(a.min(), 0.0)], [a.max()]]))[:, 0]
            bins = transform.inverted().transform(np.linspace(lo, hi, 41)[:, None])[:, 0]
            bins[0], bins[-1] = min(a.min(), 0.0), a.max()   # exactly, despite round-off
            ax.hist(a, bins=bins, color="C0", edgecolor="white")
            ax.set_xscale("symlog", linthresh=linthresh)
            label += f" (log scale, linear below {linthresh:g})"
        else:
            ax.hist(a, bins=30, color="C0", edgecolor="white")
        ax.axvline(0.0, color="C3", lw=1.5, label=f"0 (contact): {contacts} run(s) at or below")
        ax.legend(fontsize=8)
        ax.set_xlabel(label)
    else:
        _no_data(ax)
        ax.set_xlabel("min clearance [length units]")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"minimum clearance of each run (n = {a.size})")
    return fig


def _histogram_figure(values, xlabel: str, title: str):
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    a = _finite(values)
    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    if a.size:
        ax.hist(a, bins=30, color="C0", edgecolor="white")
    else:
        _no_data(ax)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(title)
    return fig


def _status_figure(counts: dict[str, int], n: int):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    names = list(counts)
    colors = ["C2" if s == Status.REACHED.value else "C3" for s in names]
    bars = ax.bar(names, [counts[s] for s in names], color=colors)
    ax.bar_label(bars, [str(counts[s]) for s in names])
    ax.set_ylabel("runs")
    ax.set_xlabel("status")
    ax.set_title(f"how the runs ended (n = {n})")
    ax.margins(y=0.15)
    return fig


# -- summarize -------------------------------------------------------------------------------

def _lyapunov_reason(text: str) -> str:
    if "V rose" in text:
        return "V rose in a step"
    if "jumped" in text:
        return "a step jumped out of free space"
    if "clearance" in text:
        return "a step longer than its clearance"
    if "half the way" in text:
        return "a step covered half the way to the goal"
    return "other"


# The steps both kinds of summary take (summarize here, summarize_fleets for fleet sweeps): the
# same checks of the table, the same grouping by parameter, the same failed-run records.

def _checked(table, parameters) -> list[str]:
    """``parameters`` as a list, once ``table`` is known to be a table."""
    import pyarrow as pa

    if not isinstance(table, pa.Table):
        raise DipolarNavError(f"table: must be a pyarrow.Table, got {type(table).__name__}")
    return check_strings(parameters, "parameters")


def _columns(table, parameters: list[str], required: Sequence[str], optional: Sequence[str],
             hint: str) -> dict[str, list[Any]]:
    """The columns of ``table`` a summary reads, as lists (``optional`` ones missing: nulls).

    Raises
    ------
    DipolarNavError
        If a ``required`` column or a parameter's column is missing.
    """
    missing = [c for c in required if c not in table.column_names]
    if missing:
        raise DipolarNavError(f"table: missing column(s) {', '.join(missing)} ({hint})")
    for p in parameters:
        if p not in table.column_names:
            raise DipolarNavError(f"parameters: {p!r} is not a column of the results table")
    wanted = {*required, *parameters, *optional}
    cols = {c: table.column(c).to_pylist() for c in table.column_names if c in wanted}
    for c in optional:
        cols.setdefault(c, [None] * table.num_rows)
    return cols


def _by_parameter(cols: dict[str, list[Any]], names: Sequence[str], of_rows) -> dict[str, Any]:
    """Each parameter's groups of runs (its values, or quantile bins): value, label, range
    (of a bin), then what ``of_rows(rows)`` says of the group's rows."""
    out = {}
    for name in names:
        binned, groups = _groups(cols[name])
        out[name] = {"binned": binned, "values": [
            {"value": value, "label": label, **({"range": rng} if rng is not None else {}),
             **of_rows(rows)} for value, label, rng, rows in groups]}
    return out


def _failed_run(cols: dict[str, list[Any]], i: int, parameters: Sequence[str]) -> dict[str, Any]:
    """The first entries of the record of a failed run: its ids and parameters."""
    return {**{c: int(cols[c][i]) for c in BASE_COLUMNS},
            "parameters": {p: cols[p][i] for p in parameters}}


def _failures_data(failures: list[dict[str, Any]]) -> dict[str, Any]:
    """summary.json's ``failures``: every failed run's id, the first ones in full."""
    return {"count": len(failures), "runs": [f["run"] for f in failures],
            "first": failures[:JSON_FAILURES], "all_in": "failures.csv"}


def summarize(table, parameters: Sequence[str], *, directory: str | Path | None = None,
              reproduce: str = REPRODUCE) -> SweepSummary:
    """Summarize the results table of a sweep of single vehicles: the parameters, returns
    and errors of :func:`dipolarnav.summarize`, which takes a fleet sweep's rows as well
    (to :func:`dipolarnav.fleet.summarize_fleets`). Returns a :class:`SweepSummary`."""
    parameters = _checked(table, parameters)
    if directory is not None:
        directory = check_path(directory, "directory")
    if not isinstance(reproduce, str):
        raise DipolarNavError(f"reproduce: must be a string, got {describe(reproduce)}")
    cols = _columns(table, parameters, _REQUIRED,
                    ("message", "lyapunov_check", "time_to_goal", "min_clearance", "path_length",
                     "max_potential_increase", "n_obstacles"), "see SWEEP_CONTRACT")
    dir_text = "DIR" if directory is None else shlex.quote(str(directory))
    try:
        reproduce.format(directory=dir_text, run=0)
    except (KeyError, IndexError, ValueError) as err:
        raise DipolarNavError(f"reproduce: only {{directory}} and {{run}} may be used, got "
                              f"{reproduce!r} ({err})") from err

    n = table.num_rows
    status = cols["status"]
    success = np.array([bool(s) for s in cols["success"]], dtype=bool)
    runs = cols["run"]
    reached = np.array([s == Status.REACHED.value for s in status], dtype=bool)

    counts = {s: 0 for s in _STATUSES}
    for s in status:
        counts[s] = counts.get(s, 0) + 1

    def ids(mask) -> list[int]:
        return [int(runs[i]) for i in np.flatnonzero(mask)]

    def of_status(s: str) -> dict[str, Any]:
        mask = np.array([x == s for x in status], dtype=bool)
        return {"count": int(mask.sum()), "runs": ids(mask)}

    lyap_mask = reached & ~success
    rises = [cols["max_potential_increase"][i] for i in np.flatnonzero(lyap_mask)]
    rises = _finite(rises)
    rises = rises[rises > 0]
    reasons: dict[str, int] = {}
    for i in np.flatnonzero(lyap_mask):
        r = _lyapunov_reason(str(cols["lyapunov_check"][i] or ""))
        reasons[r] = reasons.get(r, 0) + 1
    clear = np.array([math.nan if v is None else v for v in cols["min_clearance"]], dtype=float)

    data: dict[str, Any] = {
        "format": 1,
        "directory": None if directory is None else str(directory),
        "runs": n,
        "status_counts": counts,
        "success": _proportion(int(success.sum()), n),
        "reached": _proportion(int(reached.sum()), n),
        "collisions": of_status(Status.COLLIDED.value),
        "left_workspace": of_status(Status.LEFT_WORKSPACE.value),
        "stalls": of_status(Status.STALLED.value),
        "timeouts": {"count": counts[Status.TIMEOUT.value]},
        "diverged": of_status(Status.DIVERGED.value),
        "lyapunov_failures": {
            "count": int(lyap_mask.sum()), "runs": ids(lyap_mask), "reasons": reasons,
            "v_rise": {"n": int(rises.size),
                       "min": float(rises.min()) if rises.size else None,
                       "max": float(rises.max()) if rises.size else None}},
        "contacts": {"count": int((clear <= 0).sum()), "runs": ids(clear <= 0)},
        "distributions": {
            "min_clearance": _distribution(cols["min_clearance"]),
            "time_to_goal": _distribution([t for t, r in zip(cols["time_to_goal"], reached, strict=True)
                                           if r]),
            "path_length": _distribution(cols["path_length"]),
        },
    }
    # n_obstacles always, unless a swept parameter is the same column (random_world.n_obstacles).
    names = parameters + (["n_obstacles"] if "n_obstacles" in table.column_names
                          and not any(cols[p] == cols["n_obstacles"] for p in parameters)
                          else [])
    t_goal, min_clear = cols["time_to_goal"], cols["min_clearance"]

    def outcome(rows: np.ndarray) -> dict[str, Any]:
        g_counts = {s: 0 for s in _STATUSES}
        for i in rows:
            g_counts[status[i]] = g_counts.get(status[i], 0) + 1
        return {
            "n": int(rows.size),
            "success": _proportion(int(success[rows].sum()), int(rows.size)),
            "reached": _proportion(int(reached[rows].sum()), int(rows.size)),
            "status_counts": g_counts,
            "median_time_to_goal": _median([t_goal[i] for i in rows if reached[i]]),
            "median_min_clearance": _median([min_clear[i] for i in rows]),
        }

    data["by_parameter"] = _by_parameter(cols, names, outcome)
    # Design points (the grid's combinations): the joint answer, such as which k for how many
    # obstacles, that the per-parameter margins average away. Parameters listed are those
    # constant over the point (the grid's; [random] draws vary within it).
    point = np.array(cols["point"], dtype=np.int64) if n else np.zeros(0, dtype=np.int64)
    data["by_point"] = []
    for pt in np.unique(point):
        rows = np.flatnonzero(point == pt)
        first = rows[0]
        values = {p: cols[p][first] for p in names
                  if all(cols[p][i] == cols[p][first] for i in rows)}
        data["by_point"].append({"point": int(pt), "parameters": values, **outcome(rows)})

    failures = []
    for i in np.flatnonzero(~success):
        run = int(runs[i])
        failures.append({
            **_failed_run(cols, i, parameters),
            "n_obstacles": cols["n_obstacles"][i],
            "status": status[i], "message": cols["message"][i] or "",
            "lyapunov_check": cols["lyapunov_check"][i] or "",
            "command": reproduce.format(directory=dir_text, run=run)})
    data["failures"] = _failures_data(failures)
    return SweepSummary(data=data, failures=failures, parameters=parameters,
                        directory=None if directory is None else str(directory),
                        _table_columns={"min_clearance": cols["min_clearance"],
                                        "time_to_goal": cols["time_to_goal"], "status": status})
