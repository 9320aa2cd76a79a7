"""simulate_batch: the same runs as simulate, in parallel, each failing on its own."""

from __future__ import annotations

import numpy as np
import pytest
from _worlds import PAPER_LAW

import dipolarnav as dn
from dipolarnav import Pose, Scenario, ScenarioError, Sphere, Status, World


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return dn.scenarios.paper().replace(duration=30.0)


def _starts(paper: Scenario, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    starts = np.tile(paper.start.state, (n, 1))
    starts[:, :3] += rng.uniform(-4, 4, (n, 3))
    starts[:, 3:] += rng.uniform(-0.5, 0.5, (n, 3))
    return starts


def _same_run(a: dn.Trajectory, b: dn.Trajectory) -> None:
    assert a.status == b.status
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.potential, b.potential)
    for key, value in a.metrics.items():
        if key != "wall_time":
            assert b.metrics[key] == value, key


def test_batch_runs_equal_single_runs(paper):
    starts = _starts(paper, 6)
    # Per run (the block engine's runs equal these to round-off: tests/test_block_batch.py).
    batch = dn.simulate_batch(paper, starts=starts, record_every=50, workers=2, engine="runs")
    assert len(batch) == 6 and batch.workers == 2
    for start, run in zip(starts, batch, strict=True):
        single = dn.simulate(paper.replace(start=Pose(start[:3], start[3:])), record_every=50)
        _same_run(single, run)
        np.testing.assert_array_equal(run.states[0], start)
        np.testing.assert_array_equal(run.scenario.start.state, start)


def test_threads_do_not_change_results(paper):
    starts = _starts(paper, 8, seed=1)
    one = dn.simulate_batch(paper, starts=starts, workers=1)
    two = dn.simulate_batch(paper, starts=starts, workers=2)
    for a, b in zip(one, two, strict=True):
        _same_run(a, b)


def test_without_recording_only_start_and_end_are_kept(paper):
    starts = _starts(paper, 3, seed=2)
    batch = dn.simulate_batch(paper, starts=starts)
    full = dn.simulate_batch(paper, starts=starts, record_every=1)
    for lean, rich in zip(batch, full, strict=True):
        assert lean.states.shape == (2, 6)
        np.testing.assert_array_equal(lean.states[-1], rich.states[-1])
        assert lean.t[-1] == rich.t[-1]
        for key in ("status", "min_clearance", "path_length", "max_potential_increase", "steps"):
            assert lean.metrics[key] == rich.metrics[key]


def test_a_failing_run_does_not_stop_the_others(paper):
    # Unrelated scenarios: a speed and time step so coarse that the vehicle jumps out of free
    # space (k_u |p - p_d|^2 * dt ~ 340 units in the first step), a run that reaches the goal, a
    # short timeout.
    world = World(50.0, [Sphere([10.0, 0.0, 0.0], 4.0)])
    crash = Scenario(world=world, start=Pose([4.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
                     goal=Pose([30.0, 0.0, 0.0]), k_u=1.0, k_z=2e6, time_step=0.5, duration=50.0,
                     **PAPER_LAW)
    reach = dn.scenarios.paper()
    short = dn.scenarios.paper().replace(duration=1.0)
    # Plain steps: guarded steps (the default) would refine the crash into a flight.
    batch = dn.simulate_batch([crash, reach, short], workers=2, refine_steps=False)
    alone = dn.simulate(crash, refine_steps=False)
    assert alone.status in (Status.COLLIDED, Status.LEFT_WORKSPACE)
    assert batch.status == [alone.status, Status.REACHED, Status.TIMEOUT]
    assert batch[0].metrics["lyapunov_check"].startswith("FAILED")
    counts = {"reached": 1, "collided": 0, "left_workspace": 0, "stalled": 0, "timeout": 1,
              "diverged": 0, "step_limit": 0, "left_goal": 0}
    counts[alone.status.value] = 1
    assert batch.counts() == counts
    assert batch.success_rate == pytest.approx(1 / 3)
    _same_run(dn.simulate(reach, record_every=reach.n_steps + 1), batch[1])
    assert "3 runs" in batch.table() and "success rate 33.3%" in batch.table()
    # A text metric null where there is none (what a run touched): objects, None kept.
    # Fails with the values taken as numbers (float("obstacle 0")).
    contact = batch.metric("contact")
    assert contact.dtype == object and list(contact) == [alone.metrics["contact"], None, None]
    assert alone.metrics["contact"] in ("obstacle 0", "boundary")
    ends = batch.metric("end_time")
    assert ends[0] == alone.metrics["final_time"] and np.isnan(ends[1:]).all()
    # A text metric is objects where no run has one too (as a sweep's column is text in
    # every part). Fails with the nulls of a batch that touched nothing as NaN floats.
    calm = dn.simulate_batch([short, short], workers=1)
    for name in ("contact", "k_certificate"):
        values = calm.metric(name)
        assert values.dtype == object and list(values) == [None, None], name


def test_metric_columns_and_csv(paper, tmp_path):
    batch = dn.simulate_batch(paper, starts=_starts(paper, 4, seed=3))
    clear = batch.metric("min_clearance")
    assert clear.shape == (4,) and np.all(clear > 0)
    assert list(batch.metric("status")) == [s.value for s in batch.status]
    with pytest.raises(KeyError, match="no metric 'speed'"):
        batch.metric("speed")
    path = batch.to_csv(tmp_path / "runs.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("run,x0,y0,z0,phi1_0,phi2_0,phi3_0,status,")
    assert len(lines) == 5


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"starts": None}, "starts: required with a single scenario"),
        ({"starts": np.zeros((3, 5))}, r"starts: must have shape \(n, 6\), got \(3, 5\)"),
        ({"starts": [["a"] * 6]}, "starts: must be an array of numbers"),
        ({"starts": [[np.nan, 0, 0, 0, 0, 0]]}, r"starts\[0\]: must be finite"),
        ({"starts": [[0, 0, 0, 0, 0, 0], [-26.0, 8.0, 7.0, 0, 0, 0]]},
         r"starts\[1\]: not in free space \(the vehicle touches obstacle 1"),
        ({"starts": [[149.5, 0, 0, 0, 0, 0]]}, r"starts\[0\]: not in free space \(the vehicle "
                                               r"touches the workspace boundary"),
        ({"starts": [[0, 0, 0, 0, 0, 0], [1e308, 0, 0, 0, 0, 0]]},
         r"starts\[1\]: pose position\[0\]: 1e\+308 is beyond the largest length"),
        ({"starts": np.zeros((1, 6)), "workers": 0}, "workers: must be a positive integer"),
        ({"starts": np.zeros((1, 6)), "record_every": 0}, "record_every: must be a positive"),
        ({"starts": np.zeros((1, 6)), "time_step": -1.0}, "time_step: must be positive"),
    ],
)
def test_bad_arguments_raise_one_clear_error(paper, kwargs, message):
    with pytest.raises(ScenarioError, match=message):
        dn.simulate_batch(paper, **kwargs)


def test_bad_scenario_lists_raise(paper):
    with pytest.raises(ScenarioError, match=r"scenarios\[1\]: must be a Scenario, got str"):
        dn.simulate_batch([paper, "paper"])
    with pytest.raises(ScenarioError, match="starts: 1 start states for 2 scenarios"):
        dn.simulate_batch([paper, paper], starts=np.zeros((1, 6)))
    empty = dn.simulate_batch([])
    assert len(empty) == 0 and empty.table() == "0 runs" and np.isnan(empty.success_rate)
