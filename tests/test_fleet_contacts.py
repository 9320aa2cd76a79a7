"""Contacts between vehicles, whatever the sensing radius and the radii: the compiled fleet
kernel against the plain NumPy reference (issue 30).

The neighbour lists, their cells and skins are the kernel's way of finding the pairs within
the sensing radius; they must not decide what counts as a contact. Here the sensing radius
ranges from just above the sum of two radii (where the vehicles see each other only a
hair's breadth before they touch, and steps come out of free space at once) to 50, the
radii differ, and both engines must name the same contacts, at the same times, with the
same closest approach.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _worlds import PAPER_LAW
from hypothesis import given, settings
from hypothesis import strategies as st
from test_fleet_reference import clustered_fleet

import dipolarnav as dn
from dipolarnav import Pose, Scenario, Status, Vehicle, World, fleet
from dipolarnav.fleet import simulate_fleet

PROPERTY = settings(max_examples=30, deadline=None, derandomize=True)


def same_contacts(a, b) -> None:
    """The compiled run ``a`` and the reference run ``b`` report the same contacts."""
    assert a.status == b.status
    assert [v["contact"] for v in a.vehicles] == [v["contact"] for v in b.vehicles]
    for va, vb in zip(a.vehicles, b.vehicles, strict=True):
        if vb["end_time"] is None:
            assert va["end_time"] is None
        else:
            assert va["end_time"] == pytest.approx(vb["end_time"], rel=1e-12)
    ca, cb = a.metrics["collisions"], b.metrics["collisions"]
    assert [c[:2] for c in ca] == [c[:2] for c in cb]
    assert [c[2] for c in ca] == pytest.approx([c[2] for c in cb], rel=1e-12)
    assert a.metrics["n_collisions"] == b.metrics["n_collisions"]
    gap_a, gap_b = a.metrics["min_separation"], b.metrics["min_separation"]
    if math.isinf(gap_b):
        assert gap_a == gap_b
    else:
        assert gap_a == pytest.approx(gap_b, rel=1e-7, abs=1e-9)
        assert a.metrics["min_separation_pair"] == b.metrics["min_separation_pair"]
        assert a.metrics["min_separation_time"] == pytest.approx(b.metrics["min_separation_time"],
                                                                 rel=1e-12)


def no_overlap_unreported(run) -> None:
    """No two vehicles in the world overlap at a recorded state: a contact is reported in
    the step it happens, and both vehicles leave the world."""
    p = run.positions
    r = run.scenario.radii
    gap = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) - r[:, None] - r[None, :]
    both = run.active[:, :, None] & run.active[:, None, :] & ~np.eye(run.n, dtype=bool)
    assert not np.any(both & (gap <= 0)), "two vehicles in the world overlap"


@PROPERTY
@given(st.integers(0, 2**32 - 1), st.integers(2, 5),
       st.one_of(st.just(1e-7), st.floats(1e-3, 1.0), st.floats(1.0, 50.0)),
       st.sampled_from(["decentralized", "none"]))
def test_contacts_are_those_of_the_reference_whatever_the_sensing_radius(seed, n, above,
                                                                        coordination):
    """Random clustered fleets of unequal radii (0.3 to 1.5), the sensing radius from 1e-7
    above the largest sum of two radii up to 50: plain RK4 steps of the compiled kernel
    against the reference, the same contacts (who touched whom or what, when), the same
    closest approach (its gap, pair and time), and no overlap left unreported."""
    rng = np.random.default_rng(seed)
    f, _ = clustered_fleet(rng, n, duration=1.0, k_u=0.2, spread=6.0)
    two = np.sort(f.radii)[-2:].sum()
    ds = min(two * (1.0 + above) if above < 1.0 else two + above, 50.0)
    f = f.replace(sensing_radius=float(ds), coordination=coordination)
    a = simulate_fleet(f, refine_steps=False, until_all_arrived=False, progress=False)
    b = simulate_fleet(f, engine="reference", until_all_arrived=False)
    same_contacts(a, b)
    no_overlap_unreported(a)
    guarded = simulate_fleet(f, until_all_arrived=False, progress=False)
    no_overlap_unreported(guarded)


@pytest.mark.parametrize("coordination", ["none", "decentralized"])
@pytest.mark.parametrize("radii", [(0.5, 4.0), (4.0, 0.5), (1.0, 2.5)])
def test_unequal_radii_head_on_the_gap_time_and_closest_approach(radii, coordination):
    """Two vehicles of unequal radii head on (``sensing_radius`` just above the sum of the
    radii, so that the coordinated ones see each other too late): the contact's gap
    ``|p_i - p_j| - r_i - r_j`` on the straight lines of the step, its time and pair, as the
    reference finds them; and the gap is measured with both radii (-3.5 for the two radii
    0.5 and 4 with ``r_i + r_i``)."""
    x, back = fleet.chord_attitude([1.0, 0, 0]), fleet.chord_attitude([-1.0, 0, 0])
    vehicles = (Vehicle(Pose((-30.0, 0, 0), x), Pose((30.0, 0, 0), x), radius=radii[0]),
                Vehicle(Pose((30.0, 0, 0), back), Pose((-30.0, 0, 0), back),
                             radius=radii[1]))
    f = Scenario(World(150.0), vehicles, sensing_radius=sum(radii) * (1 + 1e-7),
                      coordination=coordination, duration=6.0, **PAPER_LAW)
    a = simulate_fleet(f, refine_steps=False, progress=False)
    b = simulate_fleet(f, engine="reference")
    same_contacts(a, b)
    assert a.status == (Status.COLLIDED, Status.COLLIDED)
    gap = a.metrics["min_separation"]
    assert -1.0 < gap <= 0.0
    # The collision's gap is that of the states at its step (both vehicles at the start of
    # that step are apart, at its end they overlap by less than one step's travel).
    t = a.metrics["collisions"][0][2]
    k = int(np.searchsorted(a.t, t))
    ends = b.scenario.radii
    assert np.linalg.norm(a.states[k - 1, 0, :3] - a.states[k - 1, 1, :3]) > ends.sum()
    guarded = simulate_fleet(f, progress=False)  # (the guard may keep them apart)
    no_overlap_unreported(guarded)
    assert (guarded.metrics["min_separation"] <= 0.0) == (Status.COLLIDED in guarded.status)


def test_the_antipodal_swap_with_a_sensing_radius_just_above_two_radii_collides():
    """``dipolarnav run examples/fleet_antipodal.toml --set sensing_radius=2.0000001
    --duration 5``: the 8 vehicles meet at the centre, seeing each other only 1e-7 before
    they touch. Until 2026-12-24 the compiled kernel reported every vehicle ``diverged`` and
    no collision (two vehicles whose steps both left free space were each looked for
    against the other's start, where nothing touched), while its recorded states showed two
    vehicles overlapping; the reference reported collisions. Now: contacts, in both."""
    f = dn.load_scenario("examples/fleet_antipodal.toml").replace(sensing_radius=2.0000001,
                                                                 duration=5.0)
    run = simulate_fleet(f, progress=False)
    assert run.metrics["n_collisions"] > 0 and run.metrics["min_separation"] <= 0.0
    assert Status.DIVERGED not in run.status
    no_overlap_unreported(run)
    plain = simulate_fleet(f, refine_steps=False, until_all_arrived=False, progress=False)
    ref = simulate_fleet(f, engine="reference", until_all_arrived=False)
    same_contacts(plain, ref)
    no_overlap_unreported(plain)


@pytest.mark.parametrize("engine", ["fleet", "reference"])
def test_a_vehicle_that_touched_another_has_the_contacts_gap_as_its_own(engine):
    """Two vehicles head on, each blind to the other: their contact is found inside a step,
    at a negative gap the fleet's min_separation records; each vehicle's own
    min_separation is that gap too (it was the last recorded state's, 0.11, as if they had
    never touched)."""
    west = fleet.chord_attitude(np.array([-1.0, 0, 0]))
    east = fleet.chord_attitude(np.array([1.0, 0, 0]))
    vehicles = (Vehicle(Pose([15.0, 0, 0], west), Pose([-15.0, 0, 0], west), radius=3.0),
                Vehicle(Pose([-15.0, 0, 0], east), Pose([15.0, 0, 0], east), radius=3.0))
    sc = Scenario(World(100.0, []), vehicles, k_u=5.0, sensing_radius=6.5, coordination="none",
                  duration=20.0)
    run = dn.simulate(sc, engine=engine, refine_steps=False, progress=False)
    assert run.outcome.value == "collision" and run.metrics["min_separation"] < 0
    assert [v["min_separation"] for v in run.vehicles] == [run.metrics["min_separation"]] * 2
