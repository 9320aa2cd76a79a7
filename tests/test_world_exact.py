"""World.validate decides every gap exactly: at coordinates around 1e17 a float comparison
accepted obstacles that overlap by a few units (and refused ones that are clear)."""

from __future__ import annotations

import time
from decimal import Decimal, getcontext
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dipolarnav import Sphere, World

getcontext().prec = 60
R = 1e18
VEHICLE = 1.0


def exact_gap(c1, c2, r1, r2) -> Decimal:
    """|c1 - c2| - r1 - r2 to 60 digits, from the floats as given."""
    d2 = sum((Fraction(a) - Fraction(b)) ** 2 for a, b in zip(c1, c2, strict=True))
    return (Decimal(d2.numerator) / Decimal(d2.denominator)).sqrt() - Decimal(r1) - Decimal(r2)


def pairs(n: int, lo: float, hi: float, seed: int) -> list:
    """``n`` pairs of obstacles with coordinates and radii around 1e17 whose exact surface gap
    lies in (lo, hi]."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        c1 = rng.uniform(-1e17, 1e17, 3)
        u = rng.normal(size=3)
        c2 = c1 + u / np.linalg.norm(u) * rng.uniform(5e16, 2e17)
        d = float(np.linalg.norm(c2 - c1))
        r1 = float(rng.uniform(0.2, 0.8) * d)
        r2 = d - r1 - rng.uniform(lo, hi)
        for r in (r2, np.nextafter(r2, 0), np.nextafter(r2, np.inf)):
            if Decimal(lo) < exact_gap(c1, c2, r1, r) <= Decimal(hi):
                out.append((c1, c2, r1, float(r)))
                break
    return out


def test_overlapping_pairs_at_1e17_are_refused():
    """The issue's construction: 300 pairs that really overlap by up to 6 units."""
    overlapping = pairs(300, -6.0, 0.0, seed=0)
    accepted = [p for p in overlapping
                if not World(R, [Sphere(p[0], p[2]), Sphere(p[1], p[3])]).validate(VEHICLE)]
    assert not accepted  # a float comparison accepts about 38 of them
    problems = World(R, [Sphere(overlapping[0][0], overlapping[0][2]),
                         Sphere(overlapping[0][1], overlapping[0][3])]).validate(VEHICLE)
    gap = float(exact_gap(*overlapping[0][:2], *overlapping[0][2:]))
    assert len(problems) == 1 and f"(gap {gap:.6g} between surfaces" in problems[0]


def test_clear_pairs_at_1e17_are_accepted():
    """Pairs whose gap exceeds the vehicle's diameter (2) by up to 6 units pass."""
    clear = pairs(300, 2.0, 8.0, seed=1)
    refused = [p for p in clear
               if World(R, [Sphere(p[0], p[2]), Sphere(p[1], p[3])]).validate(VEHICLE)]
    assert not refused  # a float comparison refuses about 119 of them


@pytest.mark.parametrize("lo, hi, valid", [(-6.0, 2.0, False), (2.0, 8.0, True)])
def test_obstacles_at_the_boundary_are_decided_exactly(lo, hi, valid):
    rng = np.random.default_rng(2)
    wrong = 0
    for _ in range(200):
        c = rng.normal(size=3)
        c *= rng.uniform(1e17, 5e17) / np.linalg.norm(c)
        norm = Decimal(sum(Fraction(x) ** 2 for x in c.tolist()).numerator) / Decimal(
            sum(Fraction(x) ** 2 for x in c.tolist()).denominator)
        r = float(Decimal(R) - norm.sqrt() - Decimal(rng.uniform(lo, hi)))
        gap = Decimal(R) - norm.sqrt() - Decimal(r)  # exact for the float r
        expect = gap > 2
        ok = not World(R, [Sphere(c, r)]).validate(VEHICLE)
        wrong += ok != expect
    assert wrong == 0


finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(scale=st.sampled_from([1.0, 1e8, 1e17, 1e100]), seed=st.integers(0, 2**32 - 1),
       vehicle=st.sampled_from([0.0, 0.5, 1.0]))
def test_validate_agrees_with_exact_arithmetic(scale, seed, vehicle):
    """Random near-touching pairs at any scale: validate says exactly what Fractions say."""
    rng = np.random.default_rng(seed)
    c1 = rng.uniform(-scale, scale, 3)
    u = rng.normal(size=3)
    c2 = c1 + u / np.linalg.norm(u) * scale
    d = float(np.linalg.norm(c2 - c1))
    r1 = float(rng.uniform(0.1, 0.9) * d)
    r2 = max(d - r1 - 2 * vehicle - rng.normal() * 8 * scale * 1e-16, 1e-3)
    d2 = sum((Fraction(a) - Fraction(b)) ** 2 for a, b in zip(c1, c2, strict=True))
    clear = d2 > (Fraction(r1) + Fraction(r2) + 2 * Fraction(vehicle)) ** 2
    world = World(1e3 * scale, [Sphere(c1, r1), Sphere(c2, r2)])
    pair_problems = [p for p in world.validate(vehicle) if "overlaps" in p]
    assert (not pair_problems) == clear


def test_normal_worlds_keep_the_vectorised_speed():
    rng = np.random.default_rng(0)
    world = World(1e5, [Sphere(c, 1.0) for c in rng.uniform(-1e4, 1e4, (1000, 3))])
    start = time.perf_counter()
    assert world.validate(1.0) == []
    elapsed = time.perf_counter() - start
    # Not a timing assertion: the exact path must not run for a world with clear gaps.
    calls = []
    import dipolarnav.model._world as w

    original = w._pair_margin_exactly
    try:
        w._pair_margin_exactly = lambda *a: calls.append(a) or original(*a)
        world.validate(1.0)
    finally:
        w._pair_margin_exactly = original
    assert calls == [], elapsed
