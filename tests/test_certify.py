"""``field.k = "auto"``: the compiled certification (dipolarnav.model._certify) against find_k, its
derivatives against finite differences and the field, its cache, and "auto" through every
way a scenario is given (issue 29)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav.model import _certify
from dipolarnav.model._certify import KCertificate, certify_k, spurious_minima_count
from dipolarnav.scenarios._file import parse_with_settings, read_scenario_data
from dipolarnav.scenarios._scenario import FLEET_AUTO_K

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "spurious_minimum.toml"
#: The SPEC's small-k example: R = 50, one obstacle of radius 8 at (-20, 0, 0), r = 1, eps = 0.1.
SPEC_WORLD = dn.World(50.0, [dn.Sphere((-20, 0, 0), 8)])


def _constants(world, goal, r=1.0, eps=0.1, k=4.0, classic=False):
    return (np.array(goal.position, float), dn.kinematics.heading(goal.attitude),
            0.0 if classic else 1.0, 1.0 if classic else eps, k,
            np.ascontiguousarray(world.centers.reshape(-1, 3)), world.radii + r,
            (world.radius - r) ** 2)


def _derivatives(p, const):
    grad, hess = np.empty(3), np.empty((3, 3))
    phi, _ = _certify._phi_derivatives(p[0], p[1], p[2], *const, grad, hess)
    return phi, grad, hess


@pytest.fixture(scope="module")
def world3():
    return dn.World(60.0, [dn.Sphere((-20, 5, 3), 7), dn.Sphere((10, -25, 8), 5),
                           dn.Sphere((5, 20, -15), 9)])


@pytest.mark.parametrize("classic", [False, True])
def test_phi_derivatives_against_finite_differences(world3, classic):
    goal = dn.Pose((3, -2, 1), (0.1, 0.3, -0.7))
    const = _constants(world3, goal, k=3.0, classic=classic)
    rng = np.random.default_rng(3)
    checked = 0
    for p in rng.uniform(-40, 40, (40, 3)):
        if world3.distances(p, 1.0).min() < 3 or np.linalg.norm(p - goal.position) < 3:
            continue
        phi, g, H = _derivatives(p, const)
        assert phi == pytest.approx(_certify._phi(*p, *const), rel=1e-13, abs=1e-12)
        h = 1e-5
        fd_g = np.array([(_certify._phi(*(p + h * e), *const) - _certify._phi(*(p - h * e), *const))
                         / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(g, fd_g, rtol=1e-6, atol=1e-8 * np.abs(g).max())
        fd_H = np.array([(_derivatives(p + h * e, const)[1] - _derivatives(p - h * e, const)[1])
                         / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(H, fd_H, rtol=1e-5, atol=1e-7 * np.abs(H).max())
        np.testing.assert_array_equal(H, H.T)
        checked += 1
    assert checked > 20


def test_phi_derivatives_against_the_field(world3):
    """Phi = -log(V^-k - 1): its gradient and Hessian from DipolarField's to round-off."""
    goal = dn.Pose((3, -2, 1), (0.0, 0.2, 0.4))
    k = 2.5
    field = dn.DipolarField(world3, goal, vehicle_radius=1.0, k=k, eps=0.1)
    const = _constants(world3, goal, k=k)
    P = np.array([[-5.0, 10.0, 4.0], [20.0, 3.0, -6.0], [-30.0, -10.0, 12.0], [8.0, 8.0, 8.0]])
    V, dV, HV = field.value(P), field.gradient(P), field.hessian(P)
    for i, p in enumerate(P):
        phi, g, H = _derivatives(p, const)
        u = V[i] ** -k - 1
        d1 = k * V[i] ** (-k - 1) / u  # dPhi/dV
        d2 = -(k * (k + 1) * V[i] ** (-k - 2) * u - (k * V[i] ** (-k - 1)) ** 2) / u**2
        assert phi == pytest.approx(-math.log(u), rel=1e-10)
        np.testing.assert_allclose(g, d1 * dV[i], rtol=1e-9, atol=1e-12 * np.abs(g).max())
        expect = d1 * HV[i] + d2 * np.outer(dV[i], dV[i])
        np.testing.assert_allclose(H, expect, rtol=1e-7, atol=1e-9 * np.abs(H).max())


def test_jacobi_eigen_decomposition():
    rng = np.random.default_rng(0)
    for _ in range(50):
        A = rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-8, 8)
        A = A + A.T
        D, U = A.copy(), np.empty((3, 3))
        _certify._jacobi3(D, U)
        lam = np.sort(np.diag(D))
        np.testing.assert_allclose(lam, np.linalg.eigvalsh(A), atol=1e-13 * np.abs(A).max())
        np.testing.assert_allclose(U @ np.diag(np.diag(D)) @ U.T, A, atol=1e-12 * np.abs(A).max())


def test_goal_ball_holds_no_other_critical_point(world3):
    """Inside the goal ball Phi rises along every ray from the goal."""
    goal = dn.Pose((3, -2, 1), (0.0, 0.2, 0.4))
    for k in (2.0, 4.0, 8.0):
        const = _constants(world3, goal, k=k)
        ball = _certify._goal_ball(const[0], const[2], k, const[5], const[6], const[7])
        assert ball > 0
        rng = np.random.default_rng(1)
        u = rng.normal(size=(2000, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        for t, d in zip(rng.uniform(0.01, 1, 2000) * ball, u, strict=True):
            _, g, _ = _derivatives(goal.position + t * d, const)
            assert g @ d > 0


@pytest.fixture(autouse=True)
def _fresh_cache():
    certify_k.cache_clear()
    yield
    certify_k.cache_clear()


@pytest.mark.parametrize("world", [SPEC_WORLD, dn.World(50.0, [dn.Sphere((-20, 1.5, 1), 8)])],
                         ids=["spec", "spurious_minimum.toml"])
def test_certified_k_equals_find_k(world):
    """The worlds with known spurious minima: k = 1 and 1.5 leave them, k = 2 does not."""
    grid = (1, 1.5, 2, 2.5, 3)
    scenario = dn.Scenario(world, dn.Pose((-35, -12, -8)), k=1.5)
    expected = dn.find_k(scenario, grid=grid, starts=300, progress=False).k
    assert expected == 2.0
    cert = certify_k(world, dn.Pose(), 1.0, 0.1, grid=grid)
    assert cert.k == expected
    assert [k for k, _ in cert.tried] == [1.0, 1.5, 2.0]
    assert all(n >= 1 for _, n in cert.tried[:2]) and cert.tried[-1][1] == 0
    assert certify_k(world, dn.Pose(), 1.0, 0.1).k == 2.0  # the auto grid starts at 2


def test_the_example_file_is_certified_at_the_same_k_as_find_k():
    scenario = dn.load_scenario(EXAMPLE)
    assert scenario.replace(k="auto").resolved_k == 2.0
    assert spurious_minima_count(scenario.world, scenario.goal, 1.0, 0.1, 1.5) == 1
    assert spurious_minima_count(scenario.world, scenario.goal, 1.0, 0.1, 2.0) == 0


def test_random_worlds_agree_with_find_k():
    """Two of the random worlds of docs/critical-points.md's comparison (the rest: the
    benchmark); world 108 has spurious minima near the boundary, far from every obstacle."""
    for seed, n, k in ((104, 5, 3.0), (108, 9, 6.0)):
        s = dn.worlds.random_scenario(seed, n_obstacles=n, obstacle_radius=(5, 30))
        assert certify_k(s.world, s.goal, s.vehicle_radius, s.eps).k == k


def test_certificate_summary_and_dict():
    cert = certify_k(SPEC_WORLD, dn.Pose(), 1.0, 0.1, grid=(1.5, 2))
    assert isinstance(cert, KCertificate)
    line = cert.summary()
    assert line.startswith("k = 2 certified") and "not a proof" in line
    assert "spurious minima found for k = 1.5" in line
    d = cert.to_dict()
    assert d["k"] == 2.0 and d["tried"][0] == {"k": 1.5, "spurious_minima": 1}
    assert d["starts"] == cert.starts > 300
    none = certify_k(SPEC_WORLD, dn.Pose(), 1.0, 0.1, grid=(1, 1.5))
    assert none.k is None and none.summary().startswith("no k of the grid (1, 1.5) certified")
    assert dn.Scenario(SPEC_WORLD, dn.Pose((-35, -12, -8)), k="auto").resolved_k == 2.0


def test_cache_same_world_same_object_and_changed_world_recomputed(monkeypatch):
    calls = []
    spurious = _certify._Search.spurious

    def counted(self, k, **kw):
        calls.append(k)
        return spurious(self, k, **kw)

    monkeypatch.setattr(_certify._Search, "spurious", counted)
    first = certify_k(SPEC_WORLD, dn.Pose(), 1.0, 0.1)
    n = len(calls)
    assert n >= 1
    again = certify_k(dn.World(50.0, [dn.Sphere((-20, 0, 0), 8)]), dn.Pose(), 1.0, 0.1)
    assert again is first and len(calls) == n
    assert certify_k.cache_info() == (1, 1, 1)
    # A scenario of the same world uses the same certificate.
    s = dn.Scenario(SPEC_WORLD, dn.Pose((-35, -12, -8)), k="auto")
    assert s.k_certificate() is first and len(calls) == n
    for changed in (dn.World(50.0, [dn.Sphere((-20, 0, 0), 8.5)]),
                    dn.World(50.0, [dn.Sphere((-20, 0, 0.5), 8)]),
                    dn.World(51.0, [dn.Sphere((-20, 0, 0), 8)])):
        other = certify_k(changed, dn.Pose(), 1.0, 0.1)
        assert other is not first
    assert len(calls) > n
    m = len(calls)
    for args in ((dn.Pose((1, 0, 0)), 1.0, 0.1), (dn.Pose(attitude=(0, 0, 0.3)), 1.0, 0.1),
                 (dn.Pose(), 1.5, 0.1), (dn.Pose(), 1.0, 0.2)):
        certify_k(SPEC_WORLD, *args)
    assert len(calls) >= m + 4
    certify_k.cache_clear()
    assert certify_k(SPEC_WORLD, dn.Pose(), 1.0, 0.1) is not first


def test_auto_through_scenario_file_and_set(tmp_path):
    text = EXAMPLE.read_text().replace("\nk = 1.5", '\nk = "auto"')
    path = tmp_path / "auto.toml"
    path.write_text(text)
    s = dn.load_scenario(path)
    assert s.k == "auto" and s.k_source == "auto" and s.resolved_k == 2.0
    assert s.field().k == 2.0 and s.controller().field.k == 2.0
    back = tmp_path / "back.toml"
    back.write_text(dn.scenario_to_toml(s))
    assert 'k = "auto"' in back.read_text() and dn.load_scenario(back) == s
    data = read_scenario_data(EXAMPLE)
    assert parse_with_settings(data, ["field.k=auto"]).k == "auto"
    assert parse_with_settings(data, ['field.k="auto"']).k == "auto"
    traj = dn.simulate(s, duration=2.0, record_every=100)
    assert traj.metrics["k"] == 2.0 and traj.metrics["k_source"] == "auto"
    assert "not a proof" in traj.metrics["k_certificate"]
    given = dn.simulate(s.replace(k=2.0), duration=2.0, record_every=100)
    assert given.metrics["k"] == 2.0 and given.metrics["k_source"] == "given"
    assert given.metrics["k_certificate"] is None
    np.testing.assert_array_equal(traj.states, given.states)


@pytest.mark.parametrize("value", ["automatic", "Auto", -1, math.nan, True, [2, 3]])
def test_invalid_k_refused_in_one_line(value, tmp_path):
    data = read_scenario_data(EXAMPLE)
    data["field"]["k"] = value
    with pytest.raises(dn.ScenarioError) as err:
        dn.scenarios._file.parse_scenario(data, source="f.toml")
    assert len(err.value.problems) == 1 and err.value.problems[0].startswith("f.toml: field.k: ")
    if not isinstance(value, list):
        with pytest.raises(dn.ScenarioError) as err:
            dn.load_scenario(EXAMPLE).replace(k=value)
        assert len(err.value.problems) == 1 and err.value.problems[0].startswith("k: ")


@pytest.mark.parametrize("text", ["automatic", "-1", "nan", "true"])
def test_invalid_k_refused_by_set(text):
    with pytest.raises(dn.ScenarioError) as err:
        parse_with_settings(read_scenario_data(EXAMPLE), [f"field.k={text}"])
    assert len(err.value.problems) == 1
    assert err.value.problems[0].startswith("--set field.k: ")


def test_auto_in_a_sweep_and_a_fleet(tmp_path):
    from dipolarnav.experiments._sweep import chunk_table, uncertified_k_note

    path = tmp_path / "sm.toml"
    path.write_text(EXAMPLE.read_text())
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'name = "k"\nscenario = "{path}"\n[set]\n"simulation.duration" = 2.0\n'
                     f'[grid]\n"field.k" = ["auto", 1.5, 4]\n')
    design = dn.SweepDesign.from_file(sweep)
    assert [design.scenario_for(design.run_info(i)).k for i in range(3)] == ["auto", 1.5, 4.0]
    table = chunk_table(design, 0).to_pydict()
    assert table["field.k"] == ["auto", "1.5", "4.0"]
    assert table["k"] == [2.0, 1.5, 4.0] and table["k_source"] == ["auto", "given", "given"]
    notes = [uncertified_k_note(design.scenario_for(design.run_info(i))) for i in range(3)]
    assert notes[0] is None and notes[2] is None and "would use k = 2" in notes[1]
    bad = tmp_path / "bad.toml"
    bad.write_text(sweep.read_text().replace('"auto", 1.5', '"automatic", 1.5'))
    with pytest.raises(dn.ScenarioError, match=r'field\.k.*"auto"'):
        dn.SweepDesign.from_file(bad)

    world = dn.World(60.0, [dn.Sphere((-20, 1.5, 1), 8), dn.Sphere((25, 20, 0), 6)])
    vehicles = (dn.Vehicle(dn.Pose((-40, -10, 0)), dn.Pose()),
                dn.Vehicle(dn.Pose((40, -10, 0), (0, 0, math.pi)),
                                dn.Pose((10, -30, 0), (0, 0, math.pi)), radius=2.0))
    fleet = dn.Scenario(world, vehicles, k="auto", duration=1.0)
    ks = fleet.resolved_ks
    alone = fleet.replace(coordination="none").resolved_ks  # the certificate as it is
    for i, v in enumerate(vehicles):
        assert alone[i] == certify_k(world, v.goal, v.radius, 0.1).k
        # coordinated: at least FLEET_AUTO_K (the others are obstacles it does not see)
        assert ks[i] == max(alone[i], FLEET_AUTO_K)
    assert fleet.replace(vehicles=vehicles[:1]).resolved_ks[0] == alone[0]  # a fleet of one
    assert fleet.k_certificate(1) is certify_k(world, vehicles[1].goal, 2.0, 0.1)
    from dipolarnav.engines._fleet_engine import pack_fleet

    P, *_ = pack_fleet(fleet)
    np.testing.assert_array_equal(P[:, 7], ks)
    text = dn.scenario_to_toml(fleet)
    assert 'k = "auto"' in text
    flown = dn.simulate_fleet(fleet.replace(duration=0.05))
    assert flown.metrics["k_source"] == "auto"
    assert flown.metrics["k"] == (ks[0] if ks[0] == ks[1] else list(ks))
    given = dn.simulate_fleet(fleet.replace(k=4.0, duration=0.05))
    assert given.metrics["k"] == 4.0 and given.metrics["k_source"] == "given"
    with pytest.raises(dn.ScenarioError, match='k: must be a positive number or "auto"'):
        fleet.replace(k="automatic")


def test_cli_warns_for_an_uncertified_k_and_prints_the_certificate(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "dipolarnav", *args], capture_output=True,
                              text=True, timeout=300)

    proc = cli("validate", str(EXAMPLE))
    assert proc.returncode == 0
    warning = [line for line in proc.stderr.splitlines() if "not certified" in line]
    assert len(warning) == 1, proc.stderr
    assert warning[0].startswith("dipolarnav: warning: ")
    assert "field.k = 1.5 is not certified" in warning[0]
    assert "1 spurious minimum" in warning[0] and 'field.k = "auto" would use k = 2' in warning[0]
    proc = cli("validate", str(EXAMPLE), "--set", "field.k=2")
    assert "not certified" not in proc.stderr
    proc = cli("validate", str(EXAMPLE), "--set", "field.k=auto")
    assert proc.returncode == 0 and "k = auto (2)" in proc.stdout
    assert "k = 2 certified" in proc.stdout and "not a proof" in proc.stdout
    out = tmp_path / "run"
    proc = cli("run", str(EXAMPLE), "--set", "simulation.duration=1", "--no-figures",
               "--out", str(out))
    assert sum("not certified" in line for line in proc.stderr.splitlines()) == 1
    proc = cli("run", str(EXAMPLE), "--set", "field.k=auto", "--set", "simulation.duration=1",
               "--no-figures", "--out", str(out), "--force")
    assert 'field.k = "auto": k = 2 certified' in proc.stdout
    assert "not certified" not in proc.stderr
    proc = cli("check", str(EXAMPLE), "--set", "field.k=auto", "--starts", "100")
    assert proc.returncode == 0 and "k = 2 certified" in proc.stdout


def test_one_criterion_for_a_given_k_of_one_vehicle_a_fleet_and_a_sweep(monkeypatch, caplog):
    """``run``/``validate`` (one vehicle, a fleet) and ``sweep`` warn about a given ``k`` on
    one criterion (:func:`uncertified_goals`): the search at that ``k`` finds spurious
    minima. ``k = 1.6`` lies below the grid's certified 2 but the search finds it clean: no
    warning from any (the sweep's note used to say "below k = 2, the smallest k of the
    grid certified"); ``1.5`` has the minimum behind the obstacle: the same line from all."""
    from dipolarnav.experiments import _sweep
    from dipolarnav.model._certify import uncertified_goals
    from dipolarnav.scenarios._k_warning import uncertified_k_warning

    s = dn.load_scenario(EXAMPLE)
    assert s.k_certificate().k == 2.0 and 1.6 not in s.k_certificate().grid
    for k, found in ((1.5, [(0, 1)]), (1.6, []), (2.5, [])):
        one = s.replace(k=k)
        assert uncertified_goals(s.world, [(s.goal, s.vehicle_radius)], s.eps, k) == found
        warning = uncertified_k_warning(one)
        pair = dn.Scenario(one.world, vehicles=[dn.Vehicle(one.start, one.goal),
                                                dn.Vehicle(one.goal, one.start)], k=k)
        fleet_warning = uncertified_k_warning(pair.replace(vehicles=pair.vehicles[:1]))
        assert fleet_warning == warning  # a fleet of one is the scenario of one vehicle
        # A fleet's line names the vehicles whose goals the search finds minima for.
        bad = [i for i, _ in uncertified_goals(one.world, [(v.goal, v.radius)
                                                            for v in pair.vehicles], one.eps, k)]
        fleet_warning = uncertified_k_warning(pair)
        assert (fleet_warning is None) == (not bad) and (0 in bad) == bool(found)
        if bad:
            assert fleet_warning.startswith(f"field.k = {k:g} is not certified for the goals "
                                            f"of vehicles {', '.join(map(str, bad))} (")
        note = _sweep.uncertified_k_note(one)
        assert (warning is None) == (note is None) == (not found), k
        if found:
            assert note == f"{s.name}: {warning}"
            assert warning.startswith("field.k = 1.5 is not certified for this world (the "
                                      "search found 1 spurious minimum")
    # What the sweep logs, once per world: only the k the search finds minima for.
    monkeypatch.setattr(_sweep, "_warned_worlds", set())
    with caplog.at_level("WARNING", logger="dipolarnav.sweep"):
        _sweep._warn_uncertified([s.replace(k=1.6), s.replace(k=1.5), s.replace(k=1.5)])
    assert [r.getMessage() for r in caplog.records] == [_sweep.uncertified_k_note(s.replace(k=1.5))]


def test_a_fleet_sweep_warns_about_an_uncertified_k_as_run_does(monkeypatch, caplog, tmp_path):
    """``dipolarnav run FLEET.toml`` warns about a given ``k`` for which the search finds
    spurious minima of a vehicle's goal; a sweep of that fleet said nothing (only a sweep
    of one vehicle warned). Now the same line, once per fleet world, goals and ``k``. Fails
    without the fleet sweep's _warn_uncertified call (_fleet_sweep.fleet_columns)."""
    from dipolarnav.experiments import _sweep
    from dipolarnav.scenarios._k_warning import uncertified_k_warning

    s = dn.load_scenario(EXAMPLE).replace(duration=0.5)
    for k, warned in ((1.5, True), (2.5, False)):
        fleet = s.replace(k=k)
        (tmp_path / "fleet.toml").write_text(dn.fleet.fleet_to_toml(fleet))  # vehicle listed
        design = dn.SweepDesign.from_text(
            f'name = "f{k:g}"\nscenario = "fleet.toml"\nreplicates = 2\nchunk_size = 2\n',
            source="sweep.toml", base_dir=tmp_path)
        assert design.is_fleet
        monkeypatch.setattr(_sweep, "_warned_worlds", set())
        caplog.clear()
        with caplog.at_level("WARNING", logger="dipolarnav.sweep"):
            dn.run_sweep(design, tmp_path / f"out{k:g}", progress=False)
        lines = [r.getMessage() for r in caplog.records if "not certified" in r.getMessage()]
        warning = uncertified_k_warning(fleet)
        assert (warning is not None) is warned, k
        assert lines == ([f"{design.scenario_for(design.run_info(0)).name}: {warning}"]
                         if warned else []), k
