"""Critical points of V and the choice of k: the search, its classification, and what a
spurious minimum does to a simulated run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _worlds import HYPOTHESIS, controllers
from hypothesis import given

import dipolarnav as dn
from dipolarnav.model import _critical, _critical_search

ROOT = Path(__file__).resolve().parents[1]
#: SPEC's k example (R = 50, one obstacle of radius 8 on the x axis behind the goal) with
#: the rotational symmetry about the x axis broken: the obstacle is moved 1.8 units off the
#: axis, so that the spurious minimum of small k is an isolated point instead of a circle.
#: k = 1.5; the start is behind the obstacle, heading for the spurious minimum.
SPURIOUS_EXAMPLE = ROOT / "examples" / "spurious_minimum.toml"
SPURIOUS_TOML = SPURIOUS_EXAMPLE.read_text()
#: Where that minimum is for k = 1.5 (found by this search; checked below independently).
SPURIOUS_MINIMUM = np.array([-21.9433, -18.1203, -12.0802])


def spurious_scenario(k: float = 1.5) -> dn.Scenario:
    scenario = dn.load_scenario(SPURIOUS_EXAMPLE).replace(k=k)
    assert scenario.k == k and scenario.world.obstacles[0].center.tolist() == [-20.0, 1.5, 1.0]
    return scenario


def spec_field(k: float) -> dn.DipolarField:
    world = dn.World(50.0, [dn.Sphere((-20.0, 0.0, 0.0), 8.0)])
    return dn.DipolarField(world, dn.Pose(), vehicle_radius=1.0, k=k, eps=0.1)


@pytest.fixture(scope="module")
def spurious_search():
    return dn.critical_points(spurious_scenario().field(), starts=300, seed=3)


@pytest.fixture(scope="module")
def paper_search():
    return dn.critical_points(dn.scenarios.paper().field(), starts=300, seed=3)


def fd_hessian(field: dn.DipolarField, p: np.ndarray, h: float) -> np.ndarray:
    """Fourth-order central differences of the field's gradient, symmetrised."""
    def g(q):
        return field.gradient(q)

    cols = [(-g(p + 2 * h * e) + 8 * g(p + h * e) - 8 * g(p - h * e) + g(p - 2 * h * e)) / (12 * h)
            for e in np.eye(3)]
    H = np.array(cols).T
    return 0.5 * (H + H.T)


def fd_step(field: dn.DipolarField, point: dn.CriticalPoint) -> float:
    """A difference step well inside every length scale at the point: the world, the dipole
    layer (sqrt(eps) wide) and the clearance."""
    return 1e-4 * min(field.world.radius, np.sqrt(field.eps), point.clearance)


def assert_critical_and_classified(field: dn.DipolarField, point: dn.CriticalPoint) -> None:
    """Independent checks with finite differences of the field's own gradient."""
    p = point.position
    H = fd_hessian(field, p, fd_step(field, point))
    g = field.gradient(p)
    around = np.mean([np.linalg.norm(field.gradient(p + s * 1e3 * fd_step(field, point) * e))
                      for e in np.eye(3) for s in (-1, 1)])
    assert np.linalg.norm(g) <= 1e-6 * around  # small against the gradient 0.1 clearance away
    assert point.gradient_norm <= 1e-6 * around
    lam = np.linalg.eigvalsh(H)
    top = np.abs(lam).max()
    # Newton's step computed from the finite-difference Hessian: the nearest zero of the
    # gradient is within round-off of the point.
    if point.zero_eigenvalues == 0:
        assert np.linalg.norm(np.linalg.solve(H, g)) <= 1e-7 * field.world.radius
    # The same eigenvalues, within the error bound the search reports (where V is close to 1
    # the analytic Hessian loses digits to cancellation) ...
    np.testing.assert_allclose(point.eigenvalues, lam, rtol=1e-6,
                               atol=2 * point.hessian_error + 1e-9 * top)
    # ... hence the same signs where the sign is resolved, and the same kind.
    zero = np.abs(lam) <= _critical_search.ZERO_EIGENVALUE * top
    resolved = np.abs(lam) > 10 * np.maximum(np.abs(lam - point.eigenvalues),
                                             point.hessian_error)
    assert np.array_equal(np.sign(point.eigenvalues[resolved]), np.sign(lam[resolved]))
    if np.all(resolved | zero):
        negative = int(np.count_nonzero(lam[~zero] < 0))
        assert point.zero_eigenvalues == np.count_nonzero(zero) and point.index == negative
        kind = {0: "minimum", 1: "saddle", 2: "saddle", 3: "maximum"}[negative]
        assert point.kind == ("degenerate" if zero.any() else kind)
    assert float(field.value(p)) == pytest.approx(point.value, rel=1e-12)
    assert point.clearance == pytest.approx(field.world.clearance(p, field.vehicle_radius).distance)


# -- the search on known worlds ---------------------------------------------------------------
@pytest.mark.parametrize("which", ["spurious", "paper"])
def test_found_points_are_critical_and_classified_like_finite_differences(
        which, spurious_search, paper_search):
    found = spurious_search if which == "spurious" else paper_search
    assert len(found.points) >= 2
    for point in found.points:
        assert point.relative_gradient <= _critical.RELATIVE_GRADIENT_TOLERANCE
        assert point.kind != "unresolved"
        assert point.hessian_error < 1e-4 * np.abs(point.eigenvalues).max()
        assert_critical_and_classified(found.field, point)
    # Distinct points are distinct.
    P = np.array([p.position for p in found.points])
    dist = np.linalg.norm(P[:, None] - P[None], axis=-1) + np.eye(len(P)) * 1e9
    assert dist.min() > _critical.MERGE_DISTANCE * found.field.world.radius


@pytest.mark.parametrize("which", ["spurious", "paper"])
def test_goal_is_found_as_a_minimum_with_the_analytic_curvature(which, spurious_search,
                                                              paper_search):
    found = spurious_search if which == "spurious" else paper_search
    f = found.field
    goal = found.goal
    assert goal is not None and goal.kind == "minimum" and found.points[0] is goal
    assert np.linalg.norm(goal.position - f.goal.position) < 1e-9 * f.world.radius
    assert goal.hits > 10  # reached from random starts too, not only from the goal itself
    # At the goal V = gamma / B^(1/k) to second order (k > 1): Hess V = 2 B^(-1/k) I, with
    # B = eps G beta0 evaluated by hand from the world.
    w, r = f.world, f.vehicle_radius
    G = np.prod([np.sum((f.goal.position - o.center) ** 2) - (o.radius + r) ** 2
                 for o in w.obstacles])
    B = f.eps * G * ((w.radius - r) ** 2 - np.sum(f.goal.position ** 2))
    np.testing.assert_allclose(goal.eigenvalues, 2 * B ** (-1 / f.k), rtol=1e-6)


def test_paper_scenario_has_only_the_goal_and_one_saddle_per_obstacle(paper_search):
    found = paper_search
    assert found.goal_is_only_minimum
    assert [p.kind for p in found.points] == ["minimum", "saddle", "saddle", "saddle"]
    world, goal = found.field.world, found.field.goal.position
    nearest = set()
    for saddle in found.saddles:
        assert saddle.index == 2
        i = int(np.argmin(world.distances(saddle.position, 1.0)[:-1]))  # nearest obstacle
        nearest.add(i)
        # on the obstacle's far half from the goal
        center = world.obstacles[i].center
        assert (saddle.position - center) @ (center - goal) > 0
    assert nearest == {0, 1, 2}


def test_search_is_deterministic_and_seed_independent_here(spurious_search):
    field = spurious_search.field
    again = dn.critical_points(field, starts=300, seed=3)
    assert again.to_dict() == spurious_search.to_dict()
    other = dn.critical_points(field, starts=300, seed=11)
    a = sorted((p.kind, round(p.value, 9)) for p in spurious_search.points)
    b = sorted((p.kind, round(p.value, 9)) for p in other.points)
    assert a == b


def test_result_as_dict_json_and_table(spurious_search):
    d = json.loads(json.dumps(spurious_search.to_dict()))
    assert d["spurious_minima"] == 1 and d["goal_is_only_minimum"] is False
    assert len(d["points"]) == len(spurious_search.points)
    assert d["points"][0]["is_goal"] and d["points"][0]["kind"] == "minimum"
    assert d["descent_converged"] + d["newton_converged"] + d["rejected_flat"] + \
        d["not_converged"] == d["runs"] == 2 * d["starts"]
    table = spurious_search.table()
    assert "1 spurious minimum" in table and "seed 3" in table
    assert len(table.splitlines()) == len(spurious_search.points) + 3


# -- SPEC's k example ---------------------------------------------------------------------------
@pytest.mark.parametrize(("k", "spurious"), [(1.0, True), (1.5, True), (2.0, False), (3.0, False)])
def test_spec_example_spurious_minima_for_k_below_2(k, spurious):
    found = dn.critical_points(spec_field(k), starts=200, seed=0)
    assert found.goal.kind == "minimum"
    assert bool(found.spurious_minima) is spurious
    # With or without them: one saddle on the x axis behind the obstacle.
    behind = [p for p in found.saddles if p.position[0] < -28 and abs(p.position[1]) < 1e-6
              and abs(p.position[2]) < 1e-6]
    assert len(behind) == 1 and behind[0].index == 2


def test_spec_example_small_k_minimum_is_a_circle_about_the_axis():
    field = spec_field(1.5)
    found = dn.critical_points(field, starts=200, seed=0)
    (ring,) = [p for p in found.spurious_minima if p.position[0] < 0]
    # The world is symmetric about the x axis: a circle of minima, one zero eigenvalue.
    assert ring.kind == "degenerate" and ring.index == 0 and ring.zero_eigenvalues == 1
    assert ring.members > 1
    x, rho = ring.position[0], np.hypot(*ring.position[1:])
    for angle in np.linspace(0, 2 * np.pi, 7):  # the rotated points are critical too
        p = np.array([x, rho * np.cos(angle), rho * np.sin(angle)])
        g = np.linalg.norm(field.gradient(p))
        around = np.linalg.norm(field.gradient(p + [0.05, 0.0, 0.0]))
        assert g < 1e-6 * around
        assert float(field.value(p)) == pytest.approx(ring.value, rel=1e-9)


# -- what a spurious minimum does to a run, and the k that removes it ---------------------------
@pytest.fixture(scope="module")
def k_search():
    return dn.find_k(spurious_scenario(), starts=300, seed=3)


def test_spurious_minimum_stalls_a_run_and_find_k_removes_it(spurious_search, k_search):
    (minimum,) = spurious_search.spurious_minima
    assert minimum.kind == "minimum"
    np.testing.assert_allclose(minimum.position, SPURIOUS_MINIMUM, atol=1e-3)
    assert minimum.value > 1e-3  # not the goal's basin: V is well above 0 there

    stalled = dn.simulate(spurious_scenario(1.5))
    assert stalled.status is dn.Status.STALLED and stalled.trusted
    assert np.linalg.norm(stalled.positions[-1] - minimum.position) < 0.1
    assert np.linalg.norm(stalled.positions[-1]) > 25  # far from the goal

    assert [r.field.k for r in k_search.results] == [1.0, 1.5, 2.0]
    assert k_search.k == 2.0
    assert [bool(r.spurious_minima) for r in k_search.results] == [True, True, False]
    assert k_search.results[-1].goal_is_only_minimum
    reached = dn.simulate(spurious_scenario(k_search.k))
    assert reached.status is dn.Status.REACHED and reached.success


def test_find_k_reports_none_when_no_grid_value_works():
    found = dn.find_k(spurious_scenario(), grid=[1.5, 1.0], starts=100, seed=0)
    assert found.k is None and found.grid == (1.0, 1.5)
    assert len(found.results) == 2
    assert "no k of the grid" in found.summary()
    assert json.loads(json.dumps(found.to_dict()))["k"] is None


# -- numerical flatness ------------------------------------------------------------------------
def test_numerically_flat_points_are_told_apart():
    """For large k, V is 1 to within 1e-60 far from the goal and |grad V| is as small as
    1e-70 there, although no point there is critical. The search must not report such
    points, and its descent runs must still come home (Newton on the power law
    1 - c |p|^(-2k) gains only 1/(2k + 1) of the distance per step: the default iteration
    budget grows with k)."""
    field = dn.scenarios.paper().replace(k=20.0).field()
    rng = np.random.default_rng(0)
    P = _critical._random_free_points(field, 400, rng)
    g = np.linalg.norm(field.gradient(P), axis=1)
    assert np.median(g) < 1e-40  # the flat regime
    rel, _, _ = _critical._verify(field, P)
    assert np.all(rel > 1e-2)  # the gradient is no smaller there than around the point
    found = dn.critical_points(field, starts=300, seed=0)
    assert found.goal_is_only_minimum and len(found.saddles) == 3
    assert found.descent_converged > 0.95 * found.starts
    for point in found.points:
        assert_critical_and_classified(field, point)
    assert _critical.default_iterations(20.0) == 500 and _critical.default_iterations(2.0) == 100


def test_progress_bar_on_request(capsys):
    dn.critical_points(spec_field(2.0), starts=50, seed=0, max_iterations=20, progress=True)
    err = capsys.readouterr().err
    assert "critical points, k = 2 [" in err and "100%" in err and "iterations/s" in err


def test_unresolved_and_degenerate_points_without_negative_eigenvalue_may_be_minima():
    def point(kind, index):
        return _critical.CriticalPoint(np.ones(3), 0.5, 0.0, 0.0, np.ones(3), 0.0, kind, index,
                                       0, False, 1.0)

    assert point("minimum", 0).may_be_minimum and point("degenerate", 0).may_be_minimum
    assert point("unresolved", 0).may_be_minimum
    assert not point("unresolved", 1).may_be_minimum and not point("saddle", 1).may_be_minimum


def test_classification_rules():
    assert _critical._classify(np.array([1.0, 2.0, 3.0]), 0.0)[:2] == ("minimum", 0)
    assert _critical._classify(np.array([-1.0, 2.0, 3.0]), 0.0)[:2] == ("saddle", 1)
    assert _critical._classify(np.array([-1.0, -2.0, 3.0]), 0.0)[:2] == ("saddle", 2)
    assert _critical._classify(np.array([-3.0, -2.0, -1.0]), 0.0)[:2] == ("maximum", 3)
    assert _critical._classify(np.array([1e-9, 2.0, 3.0]), 0.0) == ("degenerate", 0, 1)
    assert _critical._classify(np.array([-1.0, 1e-9, 3.0]), 0.0) == ("degenerate", 1, 1)
    assert _critical._classify(np.array([1.0, 2.0, 3.0]), 0.4)[0] == "minimum"
    assert _critical._classify(np.array([1.0, 2.0, 3.0]), 0.5)[0] == "unresolved"
    assert _critical._classify(np.array([-1e-3, 2.0, 3.0]), 1e-4)[:2] == ("saddle", 1)
    assert _critical._classify(np.array([-1e-3, 2.0, 3.0]), 1e-3)[0] == "unresolved"


@HYPOTHESIS
@given(controllers())
def test_random_worlds_every_reported_point_is_critical(case):
    controller, _ = case
    field = controller.field
    found = dn.critical_points(field, starts=40, seed=0, max_iterations=60)
    assert found.goal is not None and found.goal.kind == "minimum"
    for point in found.points:
        if point.kind != "unresolved":
            assert_critical_and_classified(field, point)


@pytest.mark.parametrize(("kwargs", "message"), [
    (dict(starts=0), "starts: must be a positive integer"),
    (dict(starts=2.5), "starts: must be a positive integer"),
    (dict(seed=-1), "seed: must be a non-negative integer"),
    (dict(max_iterations=0), "max_iterations: must be a positive integer"),
])
def test_bad_search_arguments(kwargs, message):
    with pytest.raises(dn.DipolarNavError, match=message):
        dn.critical_points(spec_field(2.0), **kwargs)


@pytest.mark.parametrize(("grid", "message"), [
    ([], "at least one value"), ([1.0, -2.0], "positive"), ([float("nan")], "positive"),
    (["a"], "must be numbers"),
])
def test_bad_k_grid(grid, message):
    with pytest.raises(dn.DipolarNavError, match=message):
        dn.find_k(spurious_scenario(), grid=grid)


# -- the command line ----------------------------------------------------------------------------
def cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dipolarnav", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


@pytest.fixture()
def spurious_toml(tmp_path):
    path = tmp_path / "spurious.toml"
    path.write_text(SPURIOUS_TOML)
    return path


def test_cli_check_reports_spurious_minimum_exit_1(spurious_toml, tmp_path):
    out = tmp_path / "check.json"
    proc = cli("check", str(spurious_toml), "--starts", "300", "--seed", "3", "--json", str(out))
    assert proc.returncode == 1, proc.stderr
    assert "1 spurious minimum" in proc.stdout and "--find-k" in proc.stdout
    assert proc.stderr == ""
    report = json.loads(out.read_text())
    assert report["scenario"] == "spurious_minimum" and report["search"]["spurious_minima"] == 1
    (minimum,) = [p for p in report["search"]["points"] if p["kind"] == "minimum"
                  and not p["is_goal"]]
    np.testing.assert_allclose(minimum["position"], SPURIOUS_MINIMUM, atol=1e-3)


def test_cli_find_k_exit_0_and_the_k_found(spurious_toml, tmp_path):
    out = tmp_path / "k.json"
    proc = cli("check", str(spurious_toml), "--find-k", "--starts", "300", "--seed", "3",
               "--json", str(out), "--progress")
    assert proc.returncode == 0, proc.stderr
    assert "k = 2 (a numerical search from" in proc.stdout and "not a proof" in proc.stdout
    assert "finding k" in proc.stderr and "k values" in proc.stderr
    assert json.loads(out.read_text())["find_k"]["k"] == 2.0
    # ... and check at that k finds nothing but the goal and a saddle.
    fixed = tmp_path / "fixed.toml"
    assert "\nk = 1.5\n" in SPURIOUS_TOML
    fixed.write_text(SPURIOUS_TOML.replace("\nk = 1.5\n", "\nk = 2.0\n"))
    proc = cli("check", str(fixed), "--starts", "300", "--seed", "3")
    assert proc.returncode == 0, proc.stderr
    assert "0 spurious minima, 1 saddle " in proc.stdout


def test_cli_find_k_no_grid_value_exit_1(spurious_toml):
    proc = cli("check", str(spurious_toml), "--find-k", "--k-grid", "1,1.5", "--starts", "100")
    assert proc.returncode == 1, proc.stderr
    assert "no k of the grid (1, 1.5)" in proc.stdout


def test_cli_check_paper_exit_0():
    proc = cli("check", "paper", "--starts", "200")
    assert proc.returncode == 0, proc.stderr
    assert "goal is a minimum; 0 spurious minima, 3 saddles" in proc.stdout


@pytest.mark.parametrize(("args", "expected"), [
    (["--starts", "0"], "--starts: must be a positive integer"),
    (["--seed", "-1"], "--seed: must be a non-negative integer"),
    (["--max-iterations", "x"], "--max-iterations: must be a positive integer"),
    (["--find-k", "--k-grid", "1,x"], "--k-grid: must be a comma-separated list of positive"),
    (["--find-k", "--k-grid", "2,0"], "--k-grid: must be a comma-separated list of positive"),
    (["--k-grid", "1,2"], "--k-grid: only with --find-k"),
    (["--json", "no/such/folder/x.json"], "--json no/such/folder/x.json: no such folder"),
])
def test_cli_check_bad_options_exit_2_one_line(spurious_toml, tmp_path, args, expected):
    proc = cli("check", str(spurious_toml), *args, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert expected in lines[0]


def test_cli_check_bad_scenario_exit_2(tmp_path):
    proc = cli("check", "nonesuch", cwd=tmp_path)
    assert proc.returncode == 2 and "not a built-in scenario" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
