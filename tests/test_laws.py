"""The control laws (dipolarnav.laws): each compiled law against its NumPy reference, the body-rate
law's zero yaw rate, bounds that hold, V non-increasing under bounds, what each variant is for
(a bank that settles, an exponential approach), and the validation of every new key."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from _worlds import HYPOTHESIS, assert_matches_the_numpy_reference, controllers, pack, random_states
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import dipolarnav as dn
from dipolarnav import DipolarController, DipolarNavError, ScenarioError
from dipolarnav.cli import main
from dipolarnav.engines import _kernel
from dipolarnav.kinematics import body_rates
from dipolarnav.laws import LAWS, LawGains, law_code
from dipolarnav.laws import _body_rate as body_rate_law
from dipolarnav.laws._dispatch import tag_for

LAW_NAMES = sorted(LAWS)


def with_law(ctrl: DipolarController, law: str, rng: np.random.Generator | None = None,
             level_angle: float = 0.1, k_l: float = 0.0,
             approach_rate: float | None = None) -> DipolarController:
    """``ctrl``'s field and gains under ``law``; random bounds when ``rng`` is given."""
    bounds = {}
    if rng is not None:
        bounds = dict(max_speed=float(rng.uniform(0.05, 20.0)), max_rates=rng.uniform(0.05, 3.0, 3))
    return DipolarController(ctrl.field, k_u=ctrl.k_u, k_z=ctrl.k_z, k_phi=ctrl.k_phi, law=law,
                             level_angle=level_angle, k_l=k_l, approach_rate=approach_rate,
                             **bounds)


def reference_jumps_near(ctrl: DipolarController, x: np.ndarray, c: np.ndarray) -> bool:
    """True if the reference command changes abruptly within 1e-7 of ``x``: a branch of the law
    (the sign of u, a wrap at pi, a fold) where two correct implementations may pick either side."""
    rng = np.random.default_rng(0)
    scale = max(1.0, float(np.linalg.norm(x[:3])))
    for _ in range(12):
        dx = rng.normal(size=6)
        dx[:3] *= 1e-7 * scale
        dx[3:] *= 1e-7
        try:
            other = ctrl.command(x + dx)
        except dn.FreeSpaceError:
            continue
        if np.any(np.abs(other - c) > 1e-4 * (1.0 + np.abs(c))):
            return True
    return False


@HYPOTHESIS
@given(controllers(general_goal=True), st.sampled_from(LAW_NAMES),
       st.sampled_from(["free", "bounded", "bounded with the linear term",
                        "bounded with the approach rate", "the approach rate alone"]),
       st.floats(0.01, 1.0))
def test_compiled_law_matches_its_numpy_reference(case, law, inputs, level_angle):
    """At random states; the linear speed term and the approach rate with the bounds (their
    whole trajectories, for the paper's law: test_whole_trajectories_match_the_numpy_reference)."""
    base, rng = case
    k_l = float(rng.uniform(0.01, 1.0)) if inputs.endswith("term") else 0.0
    approach = float(rng.uniform(0.01, 5.0)) if "approach" in inputs else None
    bounded = inputs.startswith("bounded")
    ctrl = with_law(base, law, rng if bounded else None, level_angle, k_l, approach)
    params, obstacles = pack(ctrl)
    X = random_states(rng, ctrl.field, 20)
    ref = ctrl.command(X)
    for x, c in zip(X, ref, strict=True):
        got = np.array(_kernel.control(*x, params, obstacles, 0.0, 0.0, tag_for(params))[:4])
        # Rounding only: the field's gradient is computed in two ways to ~1e-12 relative; the
        # angles and rates follow to a few ulps times the gains.
        tol = 1e-8 * (1.0 + np.abs(c)) * (1.0 + float(np.max(ctrl.k_phi)))
        if np.any(np.abs(got - c) > tol):
            assert reference_jumps_near(ctrl, x, c), (law, x.tolist(), got.tolist(), c.tolist())


@HYPOTHESIS
@given(controllers(general_goal=True), st.booleans())
def test_body_rate_law_has_zero_body_yaw_rate(case, bounded):
    base, rng = case
    ctrl = with_law(base, "body_rate", rng if bounded else None)
    params, obstacles = pack(ctrl)
    X = random_states(rng, ctrl.field, 30)
    # Keep clear of the Euler angles' gimbal lock, where J2 itself is singular.
    X = X[np.abs(np.cos(X[:, 4])) > 1e-3]
    for x in X:
        u, w1, w2, w3 = _kernel.control(*x, params, obstacles, 0.0, 0.0, tag_for(params))[:4]
        p, q, r = body_rates(x[3:], [w1, w2, w3])
        assert abs(r) <= 1e-13 * (1.0 + abs(q)), (x.tolist(), p, q, r)
        if bounded:
            assert abs(p) <= ctrl.max_rates[0] * (1 + 1e-12)
            assert abs(q) <= ctrl.max_rates[1] * (1 + 1e-12)


def test_body_rate_reference_against_scipy_rotation():
    """The reference's body-frame direction J1^T d and the rates it gives, rebuilt with SciPy."""
    rng = np.random.default_rng(7)
    gains = LawGains(np.array([2.0, 3.0, 4.0]), np.full(3, np.inf), 0.3, 0.2)
    for _ in range(200):
        phi = rng.uniform(-np.pi, np.pi, 3)
        phi[1] = rng.uniform(-1.4, 1.4)
        grad = rng.normal(size=3)
        side = rng.choice([-1.0, 1.0])
        w, _ = body_rate_law.reference(phi, grad, side, gains)
        rot = Rotation.from_euler("ZYX", [phi[2], phi[1], phi[0]])  # body to earth, Rz Ry Rx
        bx, by, bz = rot.inv().apply(side * grad / np.linalg.norm(grad))
        delta = math.atan2(math.hypot(by, bz), bx)
        lam = delta**2 / (delta**2 + gains.level_angle**2)
        # Of the banks that put d overhead or underfoot, the one nearer goal and current bank.
        up = phi[0] + math.atan2(by, -bz)
        off = min((up, up - np.pi),
                  key=lambda b: abs(wrapped(b - gains.goal_bank)) + abs(wrapped(b - phi[0])))
        off = wrapped(off - gains.goal_bank)
        roll = wrapped(gains.goal_bank + lam * off - phi[0])
        p, q = 2.0 * roll, 3.0 * math.atan2(-bz, bx)
        # Euler rates of the body rates (p, q, 0): the rotation's own angular velocity.
        expected = np.linalg.solve(_euler_to_body(phi), [p, q, 0.0])
        np.testing.assert_allclose(w, expected, rtol=1e-7, atol=1e-7)  # finite differences


def wrapped(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _euler_to_body(phi: np.ndarray) -> np.ndarray:
    """The matrix taking Euler rates to body rates, by differentiating SciPy's rotation."""
    h = 1e-6
    R = Rotation.from_euler("ZYX", phi[::-1]).as_matrix()
    cols = []
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        Rp = Rotation.from_euler("ZYX", (phi + e)[::-1]).as_matrix()
        Rm = Rotation.from_euler("ZYX", (phi - e)[::-1]).as_matrix()
        omega = R.T @ (Rp - Rm) / (2 * h)  # skew matrix of the body rates
        cols.append([omega[2, 1], omega[0, 2], omega[1, 0]])
    return np.array(cols).T


@HYPOTHESIS
@given(controllers(general_goal=True), st.sampled_from(LAW_NAMES))
def test_bounded_speed_keeps_u_sign_so_V_cannot_rise(case, law):
    """dV/dt = (h . grad V) u <= 0 at every state: the bounds (the speed's and the approach
    rate's, a |p - p_d|) change |u|, never its sign."""
    base, rng = case
    approach = float(rng.uniform(0.01, 5.0))
    ctrl = with_law(base, law, rng, approach_rate=approach)
    params, obstacles = pack(ctrl)
    X = random_states(rng, ctrl.field, 25)
    free = pack(with_law(base, law))
    for x in X:
        u, w1, w2, w3, V, hg, xn = _kernel.control(*x, params, obstacles, 0.0, 0.0,
                                                   tag_for(params))
        assert hg * u <= 0.0
        distance = float(np.linalg.norm(x[:3] - ctrl.field.goal.position))
        bound = min(ctrl.max_speed, approach * distance)
        assert abs(u) <= bound * (1 + 1e-15)
        unbounded = _kernel.control(*x, *free, 0.0, 0.0, tag_for(free[0]))[0]
        assert u == pytest.approx(math.copysign(min(abs(unbounded), bound), unbounded))


def _reference_scenarios():
    paper = dn.scenarios.paper()
    for law in ("settling_bank", "body_rate"):
        yield pytest.param(paper.replace(law=law), id=law)
    for law in LAW_NAMES:
        yield pytest.param(paper.replace(law=law, max_speed=10.0, max_rates=(1.0, 0.8, 0.6)),
                           id=f"{law}-bounded")
    yield pytest.param(paper.replace(k_l=0.05), id="paper-linear")
    # Started 5 from the goal, where a |p - p_d| binds at once.
    near = paper.replace(start=dn.Pose([-5.0, 1.0, -0.5], [0.0, 0.3, 0.4]))
    yield pytest.param(near.replace(approach_rate=0.5, k_l=0.05), id="paper-approach")


@pytest.mark.parametrize("scenario", list(_reference_scenarios()))
def test_whole_trajectories_match_the_numpy_reference(scenario):
    """Each law, bounded and not, and the linear speed term: the compiled trajectory against
    the NumPy composition (the same kernel variants as this file's other runs)."""
    assert_matches_the_numpy_reference(scenario)


@pytest.mark.parametrize("law", LAW_NAMES)
@pytest.mark.parametrize("seed", range(6))
def test_bounds_hold_and_V_never_rises_on_random_worlds(law, seed):
    base = dn.worlds.random_scenario(seed, n_obstacles=6)
    max_rates = (0.8, 0.6, 0.5)
    sc = base.replace(law=law, max_speed=4.0, max_rates=max_rates, duration=40.0)
    traj = dn.simulate(sc)
    assert traj.status.value in ("reached", "timeout", "stalled")
    u = traj.commands[:, 0]
    w = traj.commands[:, 1:]
    ok = np.isfinite(u)
    assert np.all(np.abs(u[ok]) <= 4.0 * (1 + 1e-12))
    if law == "body_rate":
        pqr = body_rates(traj.states[ok, 3:], w[ok])
        assert np.all(np.abs(pqr[:, :2]) <= np.array(max_rates[:2]) * (1 + 1e-9))
        assert np.all(np.abs(pqr[:, 2]) <= 1e-12)
    else:
        assert np.all(np.abs(w[ok]) <= np.array(max_rates) * (1 + 1e-12))
    assert traj.metrics["peak_speed"] <= 4.0 * (1 + 1e-12)
    # V along the samples (the law's dV/dt <= 0 is checked exactly, state by state, above;
    # here only integration error, and Filippov sliding where dV/dt = 0, remain).
    assert np.max(np.diff(traj.potential[ok])) <= 1e-7
    assert traj.metrics["lyapunov_check"] == "passed"


def test_paper_law_is_the_default_and_unchanged():
    sc = dn.scenarios.paper()
    assert sc.law == "paper" and sc.max_speed is None and sc.max_rates is None and sc.k_l == 0.0
    a = dn.simulate(sc)
    b = dn.simulate(sc.replace(law="paper", max_speed=1e300, max_rates=1e300))
    # Bounds that never bind change nothing, bit for bit.
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.commands, b.commands)
    assert a.metrics["time_to_goal"] == pytest.approx(175.28)
    assert a.metrics["final_bank_error"] == pytest.approx(0.914, abs=1e-3)


def test_settling_bank_converges_where_the_paper_bank_does_not():
    sc = dn.scenarios.paper()
    paper = dn.simulate(sc).metrics
    settled = dn.simulate(sc.replace(law="settling_bank")).metrics
    assert abs(paper["final_bank_error"]) > 0.5
    assert abs(settled["final_bank_error"]) < 0.01
    assert settled["status"] == "reached"
    # The price: a body yaw rate where the bank no longer follows the turn.
    assert settled["rms_yaw_rate"] >= paper["rms_yaw_rate"]


def test_settling_bank_far_from_alignment_is_the_paper_law():
    """With a level angle far below the heading errors, the command is the paper's."""
    rng = np.random.default_rng(3)
    sc = dn.scenarios.paper()
    X = np.concatenate([rng.uniform(-60, 60, (50, 3)), rng.uniform(-np.pi, np.pi, (50, 3))], axis=1)
    X = X[sc.world.distances(X[:, :3], sc.vehicle_radius).min(axis=1) > 1]
    paper = sc.controller().command(X)
    settling = sc.replace(law="settling_bank", level_angle=1e-9).controller().command(X)
    np.testing.assert_allclose(settling, paper, rtol=1e-9, atol=1e-12)


def test_body_rate_law_flies_the_paper_scenario_with_zero_yaw_rate():
    traj = dn.simulate(dn.scenarios.paper().replace(law="body_rate"))
    assert traj.status.value == "reached"
    assert np.max(np.abs(traj.yaw_rate[np.isfinite(traj.yaw_rate)])) < 1e-12
    assert traj.metrics["peak_yaw_rate"] < 1e-12
    assert abs(traj.metrics["final_bank_error"]) < 0.05
    assert traj.metrics["lyapunov_check"] == "passed"


def test_linear_speed_term_makes_the_approach_exponential():
    sc = dn.scenarios.paper()
    slow = dn.simulate(sc)
    fast = dn.simulate(sc.replace(k_l=0.05, position_tolerance=0.01, duration=400.0))
    assert fast.status.value == "reached"
    t_fast = fast.metrics["time_to_goal"]
    assert dn.simulate(sc.replace(k_l=0.05)).metrics["time_to_goal"] < 0.5 * slow.metrics["time_to_goal"]
    # Exponential: log-distance falls at a steady rate over the last decades.
    d = np.linalg.norm(fast.states[:, :3] - sc.goal.position, axis=1)
    t = fast.t
    marks = [np.argmax(d < x) for x in (1.0, 0.1, 0.01)]
    r1 = (t[marks[1]] - t[marks[0]])
    r2 = (t[marks[2]] - t[marks[1]])
    assert 0.5 < r2 / r1 < 2.0, (r1, r2, t_fast)


def test_law_code_and_controller_errors():
    assert {law_code(n) for n in LAW_NAMES} == set(range(len(LAW_NAMES)))
    with pytest.raises(ValueError, match="no control law 'nope'"):
        law_code("nope")
    field = dn.scenarios.paper().field()
    with pytest.raises(DipolarNavError, match="law must be one of"):
        DipolarController(field, k_u=1, k_z=1, k_phi=1, law="nope")
    with pytest.raises(DipolarNavError, match="max_speed: must be positive"):
        DipolarController(field, k_u=1, k_z=1, k_phi=1, max_speed=-1)
    with pytest.raises(DipolarNavError, match=r"max_rates\[1\]: must be positive"):
        DipolarController(field, k_u=1, k_z=1, k_phi=1, max_rates=[1, 0, 1])


@pytest.mark.parametrize(("changes", "message"), [
    (dict(law="nope"), "law: must be one of 'paper', 'settling_bank', 'body_rate', got 'nope'"),
    (dict(max_speed=-1.0), "max_speed: must be positive, got -1"),
    (dict(max_speed=float("nan")), "max_speed: must be finite, got nan"),
    (dict(max_rates=(1.0, -2.0, 1.0)), "max_rates[1]: must be positive, got -2"),
    (dict(max_rates=(1.0, 2.0)), "max_rates: must be 1 or 3 positive numbers, got 2"),
    (dict(max_rates=0.0), "max_rates: must be positive, got 0"),
    (dict(level_angle=0.0), "level_angle: must be positive, got 0"),
    (dict(k_l=-0.1), "k_l: must be non-negative, got -0.1"),
    (dict(approach_rate=-0.5), "approach_rate: must be non-negative, got -0.5"),
    (dict(approach_rate=math.nan), "approach_rate: must be finite, got nan"),
    (dict(max_speed="fast"), 'max_speed: must be a positive number, "auto" or none, got the '
     "string 'fast'"),
    (dict(approach_rate="1"), "approach_rate: must be a number, got the string '1'"),
    (dict(stop_at_goal="no"), "stop_at_goal: must be true or false, got the string 'no'"),
])
def test_scenario_rejects_bad_law_settings(changes, message):
    with pytest.raises(ScenarioError) as info:
        dn.scenarios.paper().replace(**changes)
    assert info.value.problems == [message]


@pytest.mark.parametrize(("setting", "line"), [
    ('controller.law="nope"', "controller.law: must be one of 'paper', 'settling_bank', 'body_rate'"),
    ("vehicle.max_speed=-3", "vehicle.max_speed: must be positive, got -3"),
    ("vehicle.max_rates=[1, -1, 1]", "vehicle.max_rates[1]: must be positive, got -1"),
    ('vehicle.max_rates="fast"', "vehicle.max_rates: must be a number or an array of 3 numbers"),
    ("controller.level_angle=0", "controller.level_angle: must be positive, got 0"),
    ("controller.k_l=-1", "controller.k_l: must be non-negative, got -1"),
    ("controller.approach_rate=-1", "controller.approach_rate: must be non-negative, got -1"),
    ('controller.approach_rate="fast"', "controller.approach_rate: must be a number"),
    ("simulation.stop_at_goal=1", "simulation.stop_at_goal: must be true or false, got 1"),
])
def test_cli_refuses_bad_law_settings_in_one_line(capsys, setting, line):
    code = main(["validate", "examples/paper.toml", "--set", setting])
    out, err = capsys.readouterr()
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and line in lines[0], lines


def test_law_settings_round_trip_through_a_scenario_file(tmp_path):
    sc = dn.scenarios.paper().replace(law="body_rate", max_speed=3.0, max_rates=(1.0, 2.0, 3.0),
                                      level_angle=0.2, k_l=0.01, approach_rate=0.5,
                                      stop_at_goal=False)
    path = tmp_path / "s.toml"
    path.write_text(dn.scenario_to_toml(sc))
    assert dn.load_scenario(path) == sc
    # The paper's law writes the keys whose defaults it does not take (no bound, no linear
    # term, no approach: the defaults arrive, the paper's law does not), and none other.
    text = dn.scenario_to_toml(dn.scenarios.paper())
    for key in ("law", "max_rates", "level_angle", "stop_at_goal"):
        assert key not in text
    for line in ("max_speed = inf", "k_l = 0.0", "approach_rate = inf"):
        assert line in text.splitlines()
    (tmp_path / "p.toml").write_text(text)
    assert dn.load_scenario(tmp_path / "p.toml") == dn.scenarios.paper()
    # inf in Python is "no bound" too.
    assert dn.scenarios.paper().replace(max_speed=math.inf, approach_rate=math.inf) \
        == dn.scenarios.paper()


def test_run_with_a_law_from_the_command_line(tmp_path, capsys):
    code = main(["run", "paper", "--out", str(tmp_path / "out"), "--no-figures",
                 "--set", 'controller.law="body_rate"', "--set", "vehicle.max_speed=20"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "body_rate law" in out and "peak |r|" in out


@contextlib.contextmanager
def compiles():
    """Count Numba's compiles inside the ``with`` block: ``with compiles() as count``, then
    ``count[0]``."""
    from numba.core import event

    count = [0]

    class Listener(event.Listener):
        def on_start(self, ev):
            count[0] += 1

        def on_end(self, ev):
            pass

    with event.install_listener("numba:compile", Listener()):
        yield count


@pytest.mark.parametrize("changes", [{}, dict(k_l=0.1), dict(max_speed=5.0), dict(max_rates=1.0),
                                     dict(law="body_rate", max_rates=(1.0, 2.0, 3.0)),
                                     dict(law="settling_bank")])
def test_kernel_variant_is_compiled_once_and_kept_out_of_wall_time(changes):
    """The variant read off a scenario is the one its packed parameters give; after
    compile_kernel, a run of that variant compiles nothing inside its timed loop."""
    from dipolarnav.engines._simulate import _pack, compile_kernel, kernel_tag

    sc = dn.scenarios.paper().replace(**changes)
    assert kernel_tag(sc) == tag_for(_pack(sc)[0])
    compile_kernel(sc, notice=False)
    assert compile_kernel(sc, notice=False) is False

    with compiles() as count:
        dn.simulate(sc, duration=0.5, progress=False)
    assert count[0] == 0


@pytest.mark.parametrize("law", ["paper", "body_rate"])
def test_bounds_and_the_linear_term_compile_nothing_more(law):
    """The bounds and the linear speed term are run-time inputs of the law's one kernel: once
    a law's free run has compiled, a bounded run with the term compiles nothing, and never
    reached bounds (1e300) leave the free run's states as they are, bit for bit. (Against
    the kernels that compiled the bounds in, before 2026-12-23, the states were compared
    once: docs/laws.md.)"""
    from dipolarnav.engines._simulate import compile_kernel, kernel_tag

    free = dn.scenarios.paper().replace(law=law, duration=2.0)
    compile_kernel(free, notice=False)

    bounded = free.replace(max_speed=5.0, max_rates=(1.0, 2.0, 3.0), k_l=0.1)
    assert kernel_tag(bounded) == kernel_tag(free)
    with compiles() as count:
        run = dn.simulate(bounded, progress=False)
        never = dn.simulate(free.replace(max_speed=1e300, max_rates=1e300), progress=False)
    assert count[0] == 0
    assert np.abs(run.commands[:, 0]).max() <= 5.0  # the bound is in force
    np.testing.assert_array_equal(never.states, dn.simulate(free, progress=False).states)
