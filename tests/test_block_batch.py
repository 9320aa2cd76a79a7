"""The block batch engine (dipolarnav.engines._block) against the per-run kernel: same statuses, states
to round-off, the same checks and metrics; the vectorised derivative against the kernel's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav import Pose, ScenarioError, Sphere, Status, World
from dipolarnav.engines import _block, _kernel
from dipolarnav.laws._dispatch import law_tag

#: Metrics that count things: equal. The others: equal to round-off (below).
COUNTS = ("status", "field", "law", "min_clearance_to", "u_sign_changes", "switching_events",
          "refined_steps", "steps", "time_step")
SKIP = ("wall_time", "message", "lyapunov_check")


def starts_in(sc: dn.Scenario, n: int, seed: int, clearance: float = 0.5) -> np.ndarray:
    """``n`` start states in ``sc``'s free space, attitudes anywhere in (-3, 3)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = rng.uniform(-1, 1, 3) * sc.world.radius * 0.8
        if sc.world.distances(p, sc.vehicle_radius).min() > clearance:
            out.append(np.r_[p, rng.uniform(-3, 3, 3)])
    return np.array(out)


#: Metrics that a flight which amplifies round-off can change, as between the kernel's own
#: runs from starts 1e-13 apart: event counts, the sliding time, peaks and RMS of the rates.
AMPLIFIED = {"u_sign_changes", "switching_events", "refined_steps", "sliding_time",
             "peak_speed", "peak_w1", "peak_w2", "peak_w3", "peak_p", "peak_q", "peak_yaw_rate",
             "rms_w1", "rms_w2", "rms_w3", "rms_yaw_rate"}

#: Metrics of the bank rate, ill-conditioned while the heading is aligned (see below).
BANK_RATES = {"rms_w1", "peak_w1", "peak_p"}


def assert_same_runs(block: dn.BatchResult, runs: dn.BatchResult, atol: float = 1e-8,
                     spread: dn.BatchResult | None = None) -> None:
    """Statuses and counts equal, states and the other metrics equal to round-off.

    ``spread``: the per-run kernel's runs from starts moved by 1e-13; where a flight
    amplifies round-off (sliding, chattering, the paper law's bank near alignment), states
    and distances may differ by 100 times what that does to the kernel's own, and the
    metrics of events and rates (:data:`AMPLIFIED`) are not compared. (Without this, 14 of
    800 random examples failed, each such a flight or a bank a turn apart.)"""
    assert len(block) == len(runs)
    for i, (a, b) in enumerate(zip(block, runs, strict=True)):
        assert a.status == b.status, (i, a.message, b.message)
        assert a.states.shape == b.states.shape, i
        scale = max(1.0, float(np.abs(b.states).max()))
        tol = atol * scale
        if spread is not None:
            tol = max(tol, 100 * float(np.abs(spread[i].states[-1] - b.states[-1]).max()))
        chaotic = spread is not None and tol > atol * scale  # the flight amplifies round-off
        # The attitude's angles are not wrapped, and the law is 2 pi periodic in them: a bank
        # error within round-off of pi turns one way in one engine and the other way in the
        # other (the paper law's bank spins at the goal), the same attitude a turn apart.
        diff = a.states - b.states
        diff[:, 3:] = np.remainder(diff[:, 3:] + np.pi, 2 * np.pi) - np.pi
        bank = np.abs(diff[:, 3]) > tol
        if bank.any() and spread is not None:
            # With the heading aligned the bank command is ill-conditioned (BANK_RATES below),
            # so the bank itself may differ from there on; nothing else depends on it (the
            # position and heading rates do not), and every other state is checked as before.
            first = int(np.argmax(bank)) + 1
            aligned = np.maximum(np.abs(a.commands[:first, 2:4]).max(axis=1),
                                 np.abs(b.commands[:first, 2:4]).max(axis=1)) <= 1e-9
            assert aligned.any(), (i, "the bank differs where the heading was never aligned")
            diff[:, 3] = 0.0
        else:
            # Goal bank minus final bank, wrapped: within round-off of pi either side of it.
            bank_error = a.metrics["final_bank_error"] - b.metrics["final_bank_error"]
            assert abs(np.remainder(bank_error + np.pi, 2 * np.pi) - np.pi) <= tol, i
        assert abs(a.metrics["final_bank_error"]) <= math.pi, i
        skip = {"final_bank_error"}
        if chaotic:
            # A flight that amplifies round-off (the spread run moved by more than round-off):
            # each event is a decision within round-off of its threshold there, so the event
            # counts, the sliding time and the peaks of the rates may differ, as they do
            # between the kernel's own runs from starts 1e-13 apart; the distances to the goal
            # and the obstacles (1-Lipschitz in the state) by no more than the states.
            skip |= AMPLIFIED
            for key in ("final_position_error", "min_clearance"):
                assert abs(a.metrics[key] - b.metrics[key]) <= tol, (i, key)
                skip.add(key)
            for key in ("final_heading_error", "final_elevation_error", "final_azimuth_error"):
                angle = np.remainder(a.metrics[key] - b.metrics[key] + np.pi, 2 * np.pi) - np.pi
                assert abs(angle) <= 2 * tol, (i, key)  # the heading's angles moved <= tol
                skip.add(key)
        np.testing.assert_allclose(diff, 0.0, rtol=0, atol=tol, err_msg=str(i))
        np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
        assert skip <= set(b.metrics), skip - set(b.metrics)
        for key, value in b.metrics.items():
            if key in SKIP or key in skip:
                continue
            if key == "u_sign_changes" and b.metrics["sliding_time"] > 0:
                # A run that slid is on h . grad V = 0 at samples: the sign of h . grad V
                # there, hence of u, is round-off, and so is the count of its changes.
                continue
            got = a.metrics[key]
            if key in BANK_RATES and spread is not None:
                # The bank command is the angle of (w2, cos(phi2) w3); with the heading aligned
                # both are round-off, and the block's atan2 (within 2 ulp of libm's) picks
                # another angle: on random worlds where every state agreed, the bank rates'
                # RMS moved by 0.8% and their peak by 6%. Both stay within the law's bound
                # (|w1| <= k_phi1 pi, and p = w1 - sin(phi2) w3).
                k_phi = b.scenario.k_phi
                bound = math.pi * (k_phi[0] + k_phi[2]) * 1.000001
                assert 0.0 <= got <= bound and 0.0 <= value <= bound, (i, key, got, value)
                continue
            if key in COUNTS or value is None or isinstance(value, str):
                assert got == value, (i, key, got, value)
            elif math.isfinite(value):
                wide = 0.0
                if spread is not None and isinstance(spread[i].metrics[key], float):
                    wide = 100 * abs(spread[i].metrics[key] - value)
                assert got == pytest.approx(value, rel=1e-6, abs=max(1e-9, wide)), (i, key, got,
                                                                                   value)
            else:
                assert got == value, (i, key)
        assert a.metrics["lyapunov_check"].split(":")[0] == b.metrics["lyapunov_check"].split(":")[0]


def both(sc: dn.Scenario, starts: np.ndarray, **kwargs) -> tuple[dn.BatchResult, dn.BatchResult]:
    kwargs.setdefault("progress", False)
    return (dn.simulate_batch(sc, starts=starts, engine="block", **kwargs),
            dn.simulate_batch(sc, starts=starts, engine="runs", **kwargs))


# --------------------------------------------------------------------------------------------
# Whole runs
# --------------------------------------------------------------------------------------------
def test_paper_world_an_odd_number_of_vehicles():
    """67 vehicles: a full block of 64 and 3 more; the lanes refill as runs end."""
    paper = dn.scenarios.paper().replace(duration=30.0)
    rng = np.random.default_rng(0)
    starts = np.tile(paper.start.state, (67, 1))
    starts[:, :3] += rng.uniform(-4, 4, (67, 3))
    starts[:, 3:] += rng.uniform(-0.5, 0.5, (67, 3))
    block, runs = both(paper, starts)
    assert_same_runs(block, runs)
    assert sum(r.metrics["switching_events"] for r in runs) > 0  # steps that switched


def test_no_vehicles():
    paper = dn.scenarios.paper()
    batch = dn.simulate_batch(paper, starts=np.empty((0, 6)), engine="block")
    assert len(batch) == 0 and batch.runs == []


def test_one_vehicle():
    paper = dn.scenarios.paper().replace(duration=20.0)
    block, runs = both(paper, paper.start.state[None, :])
    assert_same_runs(block, runs)
    single = dn.simulate(paper)
    assert block[0].status == single.status
    np.testing.assert_allclose(block[0].states[-1], single.states[-1], rtol=0, atol=1e-9)


def test_sliding_runs():
    """SPEC's check gains: the law chatters on h . grad V = 0 and the runs slide (the sliding
    steps are the kernel's)."""
    sc = dn.scenarios.paper().replace(k_phi=2.0, k_u=2e-3, duration=5.0)
    starts = np.tile(sc.start.state, (9, 1))
    starts[:, 2] += np.linspace(0.0, 2.0, 9)
    block, runs = both(sc, starts)
    assert_same_runs(block, runs)
    assert all(r.metrics["sliding_time"] > 0.2 for r in runs)


def test_a_heading_tolerance_holds_the_arrival_until_the_heading_is_within_it():
    """The paper's run enters the goal's sphere at 175.28 s with its heading 0.578 rad off
    the goal's; with ``heading_tolerance = 0.55`` both engines (one arrival test,
    ``_kernel.heading_alignment``) hold the arrival until the heading is within it."""
    sc = dn.scenarios.paper().replace(heading_tolerance=0.55, duration=220.0)
    starts = np.tile(sc.start.state, (3, 1))
    starts[1:, :3] += [[0.5, 0.0, 0.0], [0.0, -0.5, 0.2]]
    block, runs = both(sc, starts, record_every=100)
    assert_same_runs(block, runs)
    for run in runs:
        assert run.status == Status.REACHED
        assert run.metrics["time_to_goal"] > 180.0  # within 1 m of the goal at 175 s
        assert run.metrics["arrival_heading_error"] <= 0.55
    assert runs[0].metrics["time_to_goal"] == dn.simulate(sc).metrics["time_to_goal"]


def test_guarded_steps_stalls_and_switches_in_a_random_world():
    sc = dn.worlds.random_scenario(3, dn.scenarios.paper().replace(k=4.0, duration=40.0),
                                   n_obstacles=8)
    block, runs = both(sc, starts_in(sc, 67, 3))
    assert_same_runs(block, runs)
    m = [r.metrics for r in runs]
    assert sum(x["refined_steps"] for x in m) > 0
    assert sum(x["sliding_time"] > 0 for x in m) > 0
    assert any(r.status is Status.STALLED for r in runs)


def test_collisions_without_guarded_steps():
    """Without the guard, steps of 0.1 s jump into the obstacle or out of the workspace: the
    contacts and their diagnosis (the stage that left free space) are the kernel's."""
    sc = dn.scenarios.paper().replace(
        world=World(60.0, [Sphere((0.0, 20.0, 0.0), 6.0)]), goal=Pose(), k_u=0.005,
        duration=20.0, time_step=0.1, start=Pose((0.0, 40.0, 0.0), (0.0, 0.0, -1.5)))
    starts = np.array([[x, 40.0, z, 0.0, 0.0, -1.5] for x in np.linspace(-3, 3, 5)
                       for z in np.linspace(-3, 3, 5)])
    block, runs = both(sc, starts, refine_steps=False)
    assert_same_runs(block, runs)
    statuses = {r.status for r in runs}
    assert {Status.COLLIDED, Status.LEFT_WORKSPACE, Status.REACHED} <= statuses
    guarded_block, guarded_runs = both(sc, starts)
    assert_same_runs(guarded_block, guarded_runs)
    assert sum(r.metrics["refined_steps"] for r in guarded_runs) > 0


def test_many_obstacles_take_the_log_form():
    """60 obstacles: the product of their factors leaves [1e-100, 1e100], so the field is
    computed through logarithms (vector log and exp in the block engine). Over the first
    3 s, before these flights start chattering (which amplifies a 1e-13 change of the start
    to 1e-3 by 10 s, in the per-run kernel as much)."""
    paper = dn.scenarios.paper().replace(duration=3.0)
    i = np.arange(57) + 0.5
    polar = np.arccos(1 - 2 * i / 57)
    azim = np.pi * (1 + 5**0.5) * i
    centres = 135 * np.c_[np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar),
                          np.cos(polar)]
    world = World(paper.world.radius, [*paper.world.obstacles,
                                       *(Sphere(c, 2.0) for c in centres)])
    sc = paper.replace(world=world)
    starts = np.tile(sc.start.state, (9, 1))
    starts[:, 1] += np.linspace(0.0, 4.0, 9)
    block, runs = both(sc, starts)
    assert_same_runs(block, runs)


def test_laws_with_bounds_and_the_linear_speed_term():
    # The settling bank's whole runs in the block engine, with the bounds and the linear term
    # (run-time inputs, the same code for every law; each law compiles for about 40 s in
    # both engines).
    sc = dn.scenarios.paper().replace(law="settling_bank", duration=20.0, max_speed=3.0,
                                      max_rates=(0.5, 0.3, 0.3), k_l=0.05)
    starts = np.tile(sc.start.state, (11, 1))
    starts[:, 0] += np.linspace(-3.0, 3.0, 11)
    block, runs = both(sc, starts)
    assert_same_runs(block, runs)


def test_recorded_samples_are_the_kernels():
    paper = dn.scenarios.paper().replace(duration=10.0)
    starts = np.tile(paper.start.state, (9, 1))
    starts[:, 2] += np.linspace(0.0, 3.0, 9)
    block, runs = both(paper, starts, record_every=25)
    assert_same_runs(block, runs)
    for a, b in zip(block, runs, strict=True):
        np.testing.assert_allclose(a.commands, b.commands, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(a.potential, b.potential, rtol=1e-9, atol=1e-15)
        np.testing.assert_array_equal(a.nearest, b.nearest)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), k=st.sampled_from([1.0, 2.0, 4.0, 8.0]),
       m=st.integers(0, 10), n=st.integers(1, 20), refine=st.booleans())
def test_random_worlds_and_starts(seed, k, m, n, refine):
    sc = dn.worlds.random_scenario(seed, dn.scenarios.paper().replace(k=k, duration=15.0),
                                   n_obstacles=m)
    starts = starts_in(sc, n, seed)
    block, runs = both(sc, starts, refine_steps=refine)
    spread = dn.simulate_batch(sc, starts=starts + 1e-13, engine="runs", refine_steps=refine,
                               progress=False)
    assert_same_runs(block, runs, spread=spread)


def test_threads_do_not_change_the_block_engines_results():
    paper = dn.scenarios.paper().replace(duration=10.0)
    starts = starts_in(paper, 150, 9, clearance=2.0)
    one = dn.simulate_batch(paper, starts=starts, engine="block", workers=1, progress=False)
    two = dn.simulate_batch(paper, starts=starts, engine="block", workers=2, progress=False)
    assert two.workers == 2
    for a, b in zip(one, two, strict=True):
        assert a.status == b.status
        np.testing.assert_array_equal(a.states, b.states)


@pytest.mark.parametrize("workers", [1, 2])
def test_chunks_report_progress_and_threads_take_one_block_each(monkeypatch, workers):
    """One thread runs chunks of CHUNK_BLOCKS blocks (here 2), each thread one block at a
    time (600 runs: more than 8 blocks, where chunks of n / 8 runs would be larger):
    progress is reported after each chunk, up to every run."""
    monkeypatch.setattr(_block, "CHUNK_BLOCKS", 2)
    paper = dn.scenarios.paper().replace(duration=0.05)
    starts = starts_in(paper, 600, 4, clearance=2.0)
    runs = [paper.replace(start=Pose(s[:3], s[3:])) for s in starts]
    sizes = []
    original = _block._Batch.run
    monkeypatch.setattr(_block._Batch, "run",
                        lambda self, lo, hi: (sizes.append(hi - lo), original(self, lo, hi)))
    done: list[int] = []
    result = _block.simulate_block(paper, runs, None, True, workers, done.append)
    chunk = 2 * _block.LANES if workers == 1 else _block.LANES
    assert sorted(sizes, reverse=True) == [chunk] * (600 // chunk) + [600 % chunk]
    assert done == sorted(done) and done[-1] == 600 and len(done) == len(sizes)
    assert all(traj.metrics["steps"] == 5 for traj in result)


# --------------------------------------------------------------------------------------------
# Routing
# --------------------------------------------------------------------------------------------
def test_the_runs_engine_is_the_per_run_kernel_to_the_bit():
    paper = dn.scenarios.paper().replace(duration=10.0)
    starts = starts_in(paper, 9, 5, clearance=2.0)
    batch = dn.simulate_batch(paper, starts=starts, engine="runs", progress=False)
    for start, run in zip(starts, batch, strict=True):
        single = dn.simulate(paper.replace(start=Pose(start[:3], start[3:])))
        assert run.status == single.status
        np.testing.assert_array_equal(run.states[-1], single.states[-1])


def test_auto_takes_the_block_engine_from_its_threshold(monkeypatch):
    calls = []
    original = _block.simulate_block
    monkeypatch.setattr(_block, "simulate_block",
                        lambda *a, **k: calls.append(len(a[1])) or original(*a, **k))
    paper = dn.scenarios.paper().replace(duration=1.0)
    for n in (_block.BLOCK_MIN_RUNS - 1, _block.BLOCK_MIN_RUNS):
        dn.simulate_batch(paper, starts=np.tile(paper.start.state, (n, 1)), progress=False)
    assert calls == [_block.BLOCK_MIN_RUNS]
    # No vector form (k = 3: its root is not a square root): per run, whatever n. Not another
    # law, whose per-run kernel this file would compile for this alone (tests/test_laws.py
    # compiles that variant on its worker).
    cube = paper.replace(k=3.0)
    assert _block.unsupported(cube, True) is not None
    batch = dn.simulate_batch(cube, starts=np.tile(cube.start.state, (_block.BLOCK_MIN_RUNS, 1)),
                              progress=False)
    assert calls == [_block.BLOCK_MIN_RUNS] and len(batch) == _block.BLOCK_MIN_RUNS


@pytest.mark.parametrize(("kwargs", "reason"), [
    ({"engine": "fast"}, "engine: must be 'auto', 'block' or 'kernel'"),
    ({"engine": "block", "locate_switches": False}, "engine: 'block' does not apply to "
                                                    "locate_switches=False"),
])
def test_engine_errors(kwargs, reason):
    paper = dn.scenarios.paper()
    with pytest.raises(ScenarioError, match=reason):
        dn.simulate_batch(paper, starts=paper.start.state[None, :], **kwargs)


def test_block_engine_refuses_what_it_has_no_vector_form_of():
    paper = dn.scenarios.paper()
    for sc, what in ((paper.replace(law="body_rate"), "the law 'body_rate'"),
                     (paper.replace(k=3.0), "k = 3")):
        with pytest.raises(ScenarioError, match=f"engine: 'block' does not apply to {what}"):
            dn.simulate_batch(sc, starts=sc.start.state[None, :], engine="block")
    with pytest.raises(ScenarioError, match="engine: 'block' does not apply to a list"):
        dn.simulate_batch([paper, paper], engine="block")
    # The engine it names is one dn.simulate takes (it named 'runs', which dn.simulate
    # refuses); 'kernel' is the per-run kernel in both, 'runs' its old name here.
    with pytest.raises(ScenarioError, match="; use 'auto' or 'kernel'$") as err:
        dn.simulate([paper, paper], engine="block", duration=0.1)
    with pytest.raises(ScenarioError, match="^engine: must be one of"):
        dn.simulate([paper, paper], engine="runs", duration=0.1)
    kernel = dn.simulate([paper, paper], engine="kernel", duration=0.1, progress=False)
    for name in ("kernel", "runs"):
        again = dn.simulate_batch([paper, paper], engine=name, duration=0.1, progress=False)
        assert [r.metrics["steps"] for r in again.runs] == [r.metrics["steps"] for r in kernel.runs]
        assert np.array_equal(again.runs[1].states, kernel.runs[1].states)
    assert err.value.problems[0].count(":") == 1


# --------------------------------------------------------------------------------------------
# The vectorised derivative against the kernel's, state by state
# --------------------------------------------------------------------------------------------
def _lanes(states: np.ndarray, hold: np.ndarray, side: np.ndarray) -> np.ndarray:
    Z = np.zeros(_block.N_Z * _block.LANES).reshape(_block.N_Z, _block.LANES)
    n = len(states)
    Z[_block.Z_T:_block.Z_T + 6, :n] = states.T
    Z[_block.Z_LS + _block.L_HOLD, :n] = hold
    Z[_block.Z_LS + _block.L_SIDE, :n] = side
    return Z


@pytest.mark.parametrize("m", [0, 3, 60])
@pytest.mark.parametrize("k", [1.0, 2.0, 4.0, 8.0])
@pytest.mark.parametrize("code", [0, 1])
def test_vector_derivative_equals_the_kernels(m, k, code):
    rng = np.random.default_rng(int(10 * k) + m + 100 * code)
    centres = rng.uniform(-60, 60, (m, 3))
    obstacles = np.c_[centres, rng.uniform(1.0, 3.0, m)]
    for bounded in (False, True):
        params, _ = _kernel.pack(rng.uniform(-5, 5, 3), (0.0, 0.6, 0.8), 145.0, k, 0.1, 0.01,
                                 1e3, (1.0, 1.5, 2.0), centres, obstacles[:, 3],
                                 law=code, max_speed=4.0 if bounded else math.inf,
                                 max_rates=0.7 if bounded else math.inf, k_l=0.1 * bounded)
        law = law_tag(code)
        n = _block.LANES - 3  # a remainder after the vector loop
        states = []
        while len(states) < n:
            p = rng.uniform(-100, 100, 3)
            g = np.linalg.norm(p - centres, axis=1) - obstacles[:, 3] if m else np.array([1.0])
            if g.min() > 0.5 and np.linalg.norm(p) < 140:
                states.append(np.r_[p, rng.uniform(-7, 7, 3)])
        states = np.array(states)
        hold = rng.choice([-1.0, 1.0], n)
        side = rng.choice([-1.0, 1.0], n)
        Z = _lanes(states, hold, side)
        flat = Z.reshape(-1)
        flat[_block._FLAG:_block._FLAG + _block.LANES] = 0.0
        _block._lay_constants(flat, params)  # as run_block does, once per block
        _block._derivative_block(n, flat, params, obstacles, law)
        got = Z[_block.Z_KD:_block.Z_KD + 6, :n].T
        out = np.empty(6)
        for i in range(n):
            r = _kernel.derivative(states[i], params, obstacles, hold[i], side[i], out, law)
            np.testing.assert_allclose(got[i], out, rtol=1e-11, atol=1e-13 * np.abs(out).max())
            w = Z[_block.Z_W:_block.Z_W + _block.N_ROWS, i]
            assert w[_block.R_V] == pytest.approx(r[4], rel=1e-12, abs=1e-300)
            assert w[_block.R_HG] == pytest.approx(r[5], rel=1e-9, abs=1e-15)
            assert w[_block.R_XN] == r[6]
            assert w[_block.R_FLAG] == 0.0
        if m == 60:
            assert Z[_block.Z_W + _block.R_LOG, :n].max() == 1.0  # the log form was taken


@pytest.mark.parametrize("n", [1, 37, _block.LANES])
def test_finishing_the_quiet_lanes_leaves_the_others_as_they_were(n):
    """_finish_quiet_block takes every lane as quiet and puts the others' rows back: a lane
    that is not quiet keeps every row of the block bit for bit, and a quiet lane's rows are
    the same whichever other lanes are quiet."""
    rng = np.random.default_rng(n)
    Z = rng.uniform(-3.0, 3.0, _block.N_Z * _block.LANES)
    quiet = Z[_block._QUIET:_block._QUIET + _block.LANES]
    everyone = Z.copy()
    everyone[_block._QUIET:_block._QUIET + n] = 1.0
    _block._finish_quiet_block(n, everyone, 0.01)
    rows = _block.Z_KEEP * _block.LANES  # the rows a lane has (KEEP: the block's scratch)
    for mask in (rng.random(n) < 0.3, np.zeros(n, dtype=bool)):
        quiet[:n] = mask
        before = Z.copy()
        after = Z.copy()
        _block._finish_quiet_block(n, after, 0.01)
        b = before[:rows].reshape(_block.Z_KEEP, _block.LANES)
        a = after[:rows].reshape(_block.Z_KEEP, _block.LANES)
        e = everyone[:rows].reshape(_block.Z_KEEP, _block.LANES)
        loud = np.r_[~mask, np.ones(_block.LANES - n, dtype=bool)]
        np.testing.assert_array_equal(a[:, loud], b[:, loud])
        rows_of = np.ones(_block.Z_KEEP, dtype=bool)
        rows_of[_block.Z_E + _block.E_QUIET] = False  # the mask itself
        np.testing.assert_array_equal(a[rows_of][:, ~loud], e[rows_of][:, ~loud])
        changed = (a != b).any(axis=0)
        assert changed[:n][mask].all()


def test_the_benchmark_runs(tmp_path):
    """benchmarks/batch_simd.py --smoke: every row measured (or says why not), positive."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "batch.json"
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "batch_simd.py"
    proc = subprocess.run([sys.executable, str(script), "--smoke", "--json", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(out.read_text())
    rows = result["rows"]
    assert rows["simulate_batch, per run, 1 thread"] > 0
    assert all(isinstance(v, str) or v > 0 for v in rows.values())
    assert any(name.startswith("C ") for name in rows) or "C" in rows
    assert set(result["ns_per_obstacle_per_vehicle_step"]) == {"runs", "block"}
    assert 0 < result["block_law_ns_per_lane_evaluation"] < result[
        "block_held_rk4_step_ns_per_vehicle"]
    assert "| simulate_batch, block engine, 1 thread |" in proc.stdout
    factors = result["two_threads_against_one"]
    assert factors["block engine"] == (rows["simulate_batch, block engine, 2 threads"]
                                       / rows["simulate_batch, block engine, 1 thread"])
    assert "two threads against one: block engine" in proc.stdout
