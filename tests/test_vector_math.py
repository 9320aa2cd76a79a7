"""The branch-free vector maths (dipolarnav.model._vector_math) against mpmath and NumPy, in ulps."""

from __future__ import annotations

import json
import math
import os
import platform
import re
import subprocess
import sys

import mpmath
import numpy as np
import pytest
from llvmlite import binding as llvm
from numba import njit

from dipolarnav._jit import wrap
from dipolarnav.model._vector_math import to_unit, vatan2, vatan2_normal, vexp, vlog, vlog1p, vsincos, vwrap

mpmath.mp.dps = 50
RNG = np.random.default_rng(20261218)


@njit(error_model="numpy")
def _atan2(y, x, out):
    for i in range(y.size):
        out[i] = vatan2(y[i], x[i])


@njit(error_model="numpy")
def _atan2_normal(y, x, out):
    for i in range(y.size):
        out[i] = vatan2_normal(y[i], x[i])


@njit(error_model="numpy")
def _sincos(x, s, c):
    for i in range(x.size):
        s[i], c[i] = vsincos(x[i])


@njit(error_model="numpy")
def _log(x, out):
    for i in range(x.size):
        out[i] = vlog(x[i])


@njit(error_model="numpy")
def _log1p(x, out):
    for i in range(x.size):
        out[i] = vlog1p(x[i])


@njit(error_model="numpy")
def _exp(x, out):
    for i in range(x.size):
        out[i] = vexp(x[i])


@njit(error_model="numpy")
def _wrap(a, out, ref):
    for i in range(a.size):
        out[i] = vwrap(a[i])
        ref[i] = wrap(a[i])


def ulps(got: np.ndarray, exact: list) -> np.ndarray:
    """|got - exact| in units of the last place of the correctly rounded result."""
    rounded = np.array([float(e) for e in exact])
    err = np.array([float(abs(mpmath.mpf(float(g)) - e)) for g, e in zip(got, exact, strict=True)])
    return err / np.spacing(np.abs(rounded))


def log_uniform(n: int, lo: float, hi: float, signed: bool = True) -> np.ndarray:
    """``n`` doubles with exponents uniform in ``[lo, hi]`` (powers of ten), random signs."""
    x = 10.0 ** RNG.uniform(lo, hi, n)
    return x * RNG.choice([-1.0, 1.0], n) if signed else x


def test_atan2_within_2_ulp_over_the_whole_range():
    y = log_uniform(4000, -300, 300)
    x = log_uniform(4000, -300, 300)
    # And the hard part: ratios near 1 and near the reduction's switch at 0.66.
    y[:1000] = x[:1000] * RNG.uniform(0.6, 1.5, 1000)
    out = np.empty_like(y)
    _atan2(y, x, out)
    exact = [mpmath.atan2(mpmath.mpf(float(a)), mpmath.mpf(float(b))) for a, b in zip(y, x,
                                                                                    strict=True)]
    assert ulps(out, exact).max() <= 2.0


def test_atan2_special_values_are_those_of_c():
    values = [0.0, -0.0, 1.0, -1.0, 5e-324, -5e-324, 1e308, -1e308, math.inf, -math.inf,
              math.nan]
    y, x = (np.array(v) for v in zip(*[(a, b) for a in values for b in values], strict=True))
    out = np.empty_like(y)
    _atan2(y, x, out)
    ref = np.arctan2(y, x)
    assert np.all((out == ref) & (np.signbit(out) == np.signbit(ref)) | np.isnan(ref) & np.isnan(out))
    assert np.array_equal(np.isnan(out), np.isnan(ref))


def test_atan2_axes_are_exact():
    y = np.array([0.0, 1.0, 0.0, -1.0, 2.0, 0.0])
    x = np.array([1.0, 0.0, -1.0, 0.0, 2.0, -3.0])
    out = np.empty_like(y)
    _atan2(y, x, out)
    assert out.tolist() == [0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4, math.pi]


def test_atan2_of_normal_arguments_is_atan2_bit_for_bit():
    """vatan2_normal's range: finite, the larger magnitude 0 or in [2**-900, 2**900] (the
    smaller one anything, subnormal and zero included, either sign)."""
    big = np.ldexp(RNG.uniform(1.0, 2.0, 6000), RNG.integers(-900, 900, 6000))
    small = big * np.concatenate([10.0 ** RNG.uniform(-330, 0, 3000),
                                  RNG.uniform(0.5, 1.0, 2000), np.zeros(1000)])
    pick = RNG.random(6000) < 0.5
    y = np.where(pick, big, small) * RNG.choice([-1.0, 1.0], 6000)
    x = np.where(pick, small, big) * RNG.choice([-1.0, 1.0], 6000)
    y[:4] = [0.0, -0.0, 0.0, -0.0]  # the zero vector, with its signs
    x[:4] = [0.0, 0.0, -0.0, -0.0]
    y[4:8] = [1.0, 2.0**-900, -(2.0**900), 3.0]  # the range's ends, and ratio 1
    x[4:8] = [1.0, -5e-324, 1.0, -3.0]
    out = np.empty_like(y)
    ref = np.empty_like(y)
    _atan2_normal(y, x, out)
    _atan2(y, x, ref)
    assert np.array_equal(out.view(np.int64), ref.view(np.int64))
    assert np.isnan(vatan2_normal(math.nan, 1.0)) and np.isnan(vatan2_normal(1.0, math.nan))


def test_to_unit_is_the_power_of_two_into_the_unit_octave():
    bits = RNG.integers(0, 0x7FF0000000000000, 4000, dtype=np.int64)  # subnormals included
    a = np.r_[bits.view(np.float64), 0.0, 5e-324, 2.0**-1022, 1.0, 2.0**1023, 1.7e308]
    scale = np.array([to_unit(float(v)) for v in a])
    assert np.all(np.frexp(scale)[0] == 0.5)  # a power of two
    b = a * scale
    normal = (a >= 2.0**-1022) & (a < 2.0**1023)
    assert np.all((b[normal] >= 1.0) & (b[normal] < 2.0))
    assert np.all((b[a >= 2.0**1023] >= 2.0) & (b[a >= 2.0**1023] < 4.0))
    tiny = (a > 0.0) & (a < 2.0**-1022)
    assert np.all((b[tiny] >= 2.0**-51) & (b[tiny] < 2.0))
    assert b[a == 0.0].tolist() == [0.0]


def test_sincos_within_2_ulp_up_to_2_28():
    x = np.concatenate([log_uniform(3000, -10, math.log10(2.0**28)),
                        RNG.uniform(-10, 10, 1000)])
    s = np.empty_like(x)
    c = np.empty_like(x)
    _sincos(x, s, c)
    es = [mpmath.sin(mpmath.mpf(float(v))) for v in x]
    ec = [mpmath.cos(mpmath.mpf(float(v))) for v in x]
    for got, exact in ((s, es), (c, ec)):
        # Relative to the result away from its zeros; absolute (in ulps of 1/2) near them.
        err = np.array([float(abs(mpmath.mpf(float(g)) - e)) for g, e in zip(got, exact,
                                                                            strict=True)])
        ref = np.abs([float(e) for e in exact])
        scale = np.spacing(np.maximum(ref, 2.0**-20))
        assert (err / scale).max() <= 2.0


def test_sincos_near_the_zeros_has_absolute_error_below_2_to_minus_60():
    k = RNG.integers(-(2**20), 2**20, 2000)
    x = k * (math.pi / 2)  # the doubles nearest the zeros of sin or cos
    s = np.empty_like(x)
    c = np.empty_like(x)
    _sincos(x, s, c)
    for got, f in ((s, mpmath.sin), (c, mpmath.cos)):
        err = [abs(mpmath.mpf(float(g)) - f(mpmath.mpf(float(v)))) for g, v in zip(got, x,
                                                                                   strict=True)]
        assert float(max(err)) <= 2.0**-60


def test_sincos_of_non_finite_is_nan():
    x = np.array([math.inf, -math.inf, math.nan])
    s = np.empty_like(x)
    c = np.empty_like(x)
    _sincos(x, s, c)
    assert np.isnan(s).all() and np.isnan(c).all()


def test_log_within_1_ulp_over_all_positive_doubles():
    # Random bit patterns: every exponent equally likely, the subnormals included.
    bits = RNG.integers(1, 0x7FF0000000000000, 4000, dtype=np.int64)
    x = np.concatenate([bits.view(np.float64), RNG.uniform(0.5, 2.0, 1000)])
    out = np.empty_like(x)
    _log(x, out)
    exact = [mpmath.log(mpmath.mpf(float(v))) for v in x]
    keep = np.array([float(e) != 0.0 for e in exact])  # log(1) = 0 exactly: checked below
    assert ulps(out[keep], [e for e, k in zip(exact, keep, strict=True) if k]).max() <= 1.0


def test_log_special_values_are_those_of_c():
    x = np.array([0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan, 5e-324])
    out = np.empty_like(x)
    _log(x, out)
    with np.errstate(divide="ignore", invalid="ignore"):
        ref = np.log(x)
    assert np.array_equal(out, ref, equal_nan=True)


def test_log1p_within_2_ulp():
    x = np.concatenate([log_uniform(2000, -300, 300, signed=False),
                        -(10.0 ** RNG.uniform(-300, -1e-9, 1000)), RNG.uniform(-1, 1, 1000)])
    x = x[x > -1.0]
    out = np.empty_like(x)
    _log1p(x, out)
    exact = [mpmath.log1p(mpmath.mpf(float(v))) for v in x]
    assert ulps(out, exact).max() <= 2.0
    assert vlog1p(0.0) == 0.0 and vlog1p(math.inf) == math.inf and math.isnan(vlog1p(-2.0))


def test_exp_within_1_ulp_and_2_ulp_for_subnormal_results():
    x = np.concatenate([RNG.uniform(-708.3, 709.78, 3000), RNG.uniform(-1e-3, 1e-3, 500),
                        log_uniform(500, -300, -3)])
    out = np.empty_like(x)
    _exp(x, out)
    assert ulps(out, [mpmath.exp(mpmath.mpf(float(v))) for v in x]).max() <= 1.0
    tiny = RNG.uniform(-745.1, -708.4, 500)
    out = np.empty_like(tiny)
    _exp(tiny, out)
    err = [abs(mpmath.mpf(float(g)) - mpmath.exp(mpmath.mpf(float(v)))) for g, v in zip(
        out, tiny, strict=True)]
    assert float(max(err)) <= 2 * 5e-324


def test_exp_special_values_are_those_of_c():
    x = np.array([0.0, -0.0, 710.0, 1e308, math.inf, -746.0, -1e308, -math.inf, math.nan])
    out = np.empty_like(x)
    _exp(x, out)
    with np.errstate(over="ignore"):
        assert np.array_equal(out, np.exp(x), equal_nan=True)


@pytest.mark.parametrize("span", [4.0, 1e4])
def test_wrap_equals_the_kernels_wrap_inside_and_within_ulps_outside(span):
    a = np.concatenate([RNG.uniform(-span, span, 20000),
                        np.array([math.pi, -math.pi, np.nextafter(math.pi, 4.0),
                                  np.nextafter(-math.pi, -4.0), 3 * math.pi, -3 * math.pi])])
    out = np.empty_like(a)
    ref = np.empty_like(a)
    _wrap(a, out, ref)
    inside = (a > -math.pi) & (a <= math.pi)
    assert np.array_equal(out[inside], a[inside])
    assert np.all((out > -math.pi) & (out <= math.pi))
    # Away from the cut at +-pi the two agree to a few ulps of |a|.
    diff = np.abs(out - ref)
    diff = np.minimum(diff, np.abs(diff - 2 * math.pi))
    assert np.all(diff <= 4 * np.spacing(np.abs(a) + math.pi))


_HAS_FMA = llvm.get_host_cpu_features().get("fma", False) and not os.environ.get("NUMBA_CPU_NAME")


@pytest.mark.parametrize("loop", [_atan2, _atan2_normal, _sincos, _log, _log1p, _exp])
def test_each_function_vectorises(loop):
    """The loop over an array calling the function compiles to packed (SIMD) arithmetic,
    where the CPU has fused multiply-adds. Compiled for a CPU without them, a polynomial's
    ``llvm.fma.f64`` is a call to the C library's ``fma()`` (the price of the same bits on
    every CPU), and a loop that makes such calls may stay scalar."""
    asm = "\n".join(loop.inspect_asm().values())
    # Packed multiplies, adds, divisions and fused multiply-adds (vfmadd231pd and kin).
    packed = re.findall(r"\bv?(?:(?:mul|add|sub|div)pd|fn?m(?:add|sub)\d{3}pd)\b", asm)
    if not _HAS_FMA and re.search(r"\$fma\b|\bfma@", asm):
        return  # a CPU without FMA: the library's fma(), scalar
    assert len(packed) >= 20, f"{loop.__name__}: {len(packed)} packed operations"


@pytest.mark.skipif(not _HAS_FMA, reason="this CPU (or NUMBA_CPU_NAME) has no fused multiply-add")
@pytest.mark.parametrize("loop", [_atan2, _sincos, _log, _exp])
def test_the_polynomials_use_fused_multiply_adds_where_the_cpu_has_them(loop):
    asm = "\n".join(loop.inspect_asm().values())
    assert re.search(r"\bvfn?m(?:add|sub)\d{3}pd\b", asm), loop.__name__


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="the baseline without FMA is x86-64's")
@pytest.mark.skipif(bool(os.environ.get("NUMBA_CPU_NAME")), reason="already the other CPU")
def test_the_same_bounds_hold_on_a_cpu_without_fused_multiply_adds(tmp_path):
    """This file again, compiled for a generic x86-64 CPU in a fresh cache: the bounds hold
    there too (``llvm.fma.f64`` is the C library's ``fma()`` where the CPU has no FMA)."""
    env = {**os.environ, "NUMBA_CPU_NAME": "generic", "NUMBA_CACHE_DIR": str(tmp_path)}
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-n0", "-p", "no:cacheprovider", __file__],
        env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "skipped" in done.stdout  # the FMA test above, on a CPU without FMA


# -- the arguments the law and the field give them, against mpmath (issue 28) -----------------
#: The documented bounds (dipolarnav.model._vector_math's table), in ulps of the correctly rounded
#: result: sin and cos away from their zeros (near a zero see below).
BOUNDS = {"atan2": 2.0, "sin": 2.0, "cos": 2.0, "log": 1.0, "log1p": 2.0, "exp": 1.0}
#: sin and cos near a zero: 2 ulps of the result plus 2**-47 ulps of the argument, the
#: reduction's: ``j * DP3`` rounded (half an ulp of ``|x| 2**-48``: 2**-48.05 ulps of ``x``)
#: and pi/4 - (DP1 + DP2 + DP3) = 4.2e-32 times ``j`` (2**-51.6); ``j DP1`` and ``j DP2`` are
#: exact (23 and 21 bits). The argument's own rounding moves the result 2**46 times more.
REDUCTION_ULPS_OF_X = 2.0**-47


def _ulp(value) -> mpmath.mpf:
    """The unit in the last place of the double nearest ``value`` (exact, an mpf): the
    subnormals' spacing at the bottom, a result just below a power of two its own binade's."""
    if value == 0:
        return mpmath.ldexp(1, -1074)
    return mpmath.ldexp(1, max(int(mpmath.frexp(value)[1]) - 53, -1074))


def _errors(got: np.ndarray, exact: list) -> tuple[np.ndarray, np.ndarray]:
    """``(|got - exact| in ulps of the result, |got - exact| in ulps of 1)`` per value."""
    diff = [abs(mpmath.mpf(float(g)) - e) for g, e in zip(got, exact, strict=True)]
    return (np.array([float(d / _ulp(e)) for d, e in zip(diff, exact, strict=True)]),
            np.array([float(mpmath.ldexp(d, 52)) for d in diff]))


def _near(x: np.ndarray, steps: int) -> np.ndarray:
    """``x`` and its neighbours up to ``steps`` doubles either side."""
    out = [x]
    up = down = x
    for _ in range(steps):
        up = np.nextafter(up, math.inf)
        down = np.nextafter(down, -math.inf)
        out += [up, down]
    return np.concatenate(out)


def _law_atan2_arguments(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``(y, x)`` as :func:`dipolarnav.laws._vector.turn_rates` and ``bank_rate`` give
    :func:`vatan2_normal`: the larger magnitude in [0.7, 3.5) (the rotated, scaled gradient),
    [1, 2) (the scaled rates) or down to 2**-51 (a gradient wholly subnormal), the smaller
    one anything below it; with the reduction's switches (ratio 0.66, ratio 1) to the last
    bit, zero ratios (the axes) and every quadrant."""
    n = 2500
    den = np.concatenate([rng.uniform(0.7, 3.5, 4 * n), rng.uniform(1.0, 2.0, 2 * n),
                          np.ldexp(rng.uniform(1.0, 2.0, n), rng.integers(-51, 1, n))])
    m = den.size
    num = den * np.concatenate([rng.uniform(0.0, 1.0, m // 2),
                                10.0 ** rng.uniform(-320, 0, m - m // 2)])  # to subnormal
    switch = _near(0.66 * den[:300], 3)  # num > 0.66 * den picks the reduction
    edge = np.concatenate([switch, _near(den[:300], 3), np.zeros(100)])
    big = np.concatenate([den, np.tile(den[:300], 7), np.tile(den[:300], 7), den[:100]])
    num = np.concatenate([num, edge])
    swap = rng.random(big.size) < 0.5
    y = np.where(swap, big, num) * rng.choice([-1.0, 1.0], big.size) + 0.0  # no -0.0 (the law)
    x = np.where(swap, num, big) * rng.choice([-1.0, 1.0], big.size)
    return y, x


def _law_angles(rng: np.random.Generator, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(away, zeros)``: attitude angles as the engines give :func:`vsincos` (not wrapped:
    a run's angles wind; the per-run kernel's up to 2**28): dense in [-64, 64], tiny ones
    down to the subnormals, huge ones to 2**28, the switches of the reduction (odd
    multiples of pi/4) and the other multiples of pi/2 (results +-1), each to the last bit;
    ``zeros``: the doubles at and beside the zeros of ``name`` (multiples of pi for sin,
    odd multiples of pi/2 for cos), to 200 pi and beyond."""
    k = np.concatenate([np.arange(-400, 401, 2) + 1, rng.integers(-(2**27), 2**27, 200) * 2 + 1])
    k2 = np.concatenate([np.arange(-200, 201), rng.integers(-(2**28), 2**28, 200)])
    at_zero = (k2 % 2 == 0) if name == "sin" else (k2 % 2 == 1)
    away = np.concatenate([rng.uniform(-64.0, 64.0, 6000),
                           log_uniform(1000, -323, -2), log_uniform(1000, 0, math.log10(2.0**28)),
                           _near(k * (math.pi / 4), 2), _near(k2[~at_zero] * (math.pi / 2), 2),
                           [2.0**28, -(2.0**28), 5e-324]])
    zeros = _near(k2[at_zero] * (math.pi / 2), 8)
    return away[np.abs(away) <= 2.0**28], zeros[np.abs(zeros) <= 2.0**28]


def _law_range_errors(name: str) -> dict[str, np.ndarray]:
    """The errors of one function over its arguments in the law and the field (see above):
    ``"ulps"``, in ulps of the result, and for sin and cos near their zeros ``"zero_ulps"``
    and ``"zero_ulps_of_x"`` (in ulps of the argument)."""
    rng = np.random.default_rng(20270101)
    if name == "atan2":
        y, x = _law_atan2_arguments(rng)
        out = np.empty_like(y)
        _atan2_normal(y, x, out)
        exact = [mpmath.atan2(mpmath.mpf(float(a)), mpmath.mpf(float(b))) for a, b in zip(
            y, x, strict=True)]
        return {"ulps": _errors(out, exact)[0]}
    if name in ("sin", "cos"):
        f = getattr(mpmath, name)
        result = {}
        for key, x in zip(("", "zero_"), _law_angles(rng, name), strict=True):
            s = np.empty_like(x)
            c = np.empty_like(x)
            _sincos(x, s, c)
            exact = [f(mpmath.mpf(float(v))) for v in x]
            ulps, abs_ulps = _errors(s if name == "sin" else c, exact)
            result[key + "ulps"] = ulps
            if key:
                result["zero_ulps_of_x"] = abs_ulps / (np.spacing(np.abs(x)) * 2.0**52)
        return result
    # The field's log form: log of squared distances, of the obstacles' product's mantissa
    # (normal numbers, near 1 to the last bit), log1p(exp(-|delta|)), exp of what it gives.
    if name == "log":
        x = np.concatenate([log_uniform(3000, -300, 300, signed=False),
                            _near(np.ones(1), 300), rng.uniform(0.5, 2.0, 1000)])
        x = x[x != 1.0]  # log(1) = 0 exactly: test_log_special_values_are_those_of_c
        loop, f = _log, mpmath.log
    elif name == "log1p":
        x = np.concatenate([log_uniform(2000, -320, 0, signed=False), rng.uniform(0.0, 1.0, 2000)])
        loop, f = _log1p, mpmath.log1p
    else:  # exp; results subnormal below -708.4: test_exp_within_1_ulp_and_2_ulp_for_...
        x = np.concatenate([rng.uniform(-708.3, 0.0, 2000), rng.uniform(-50.0, 50.0, 1000),
                            log_uniform(1000, -320, -3), _near(np.zeros(1), 50)[1:]])
        loop, f = _exp, mpmath.exp
    out = np.empty_like(x)
    loop(x, out)
    return {"ulps": _errors(out, [f(mpmath.mpf(float(v))) for v in x])[0]}


@pytest.mark.parametrize("name", list(BOUNDS))
def test_within_the_documented_ulps_over_the_laws_arguments(name):
    """Each function against mpmath at 50 digits over the arguments the block engine's law
    (atan2, sin, cos) and field (log, log1p, exp) give it, the reductions' switches and
    special points included: the documented bound holds for the fused polynomials. The
    measured maxima (``pytest -s -k laws_arguments``) are in docs/speed.md."""
    err = _law_range_errors(name)
    print(f"\n{name}: max {err['ulps'].max():.3f} ulp on {err['ulps'].size} arguments", end="")
    assert err["ulps"].max() <= BOUNDS[name]
    if name in ("sin", "cos"):
        # Near a zero the result is the reduction's difference, 2**-47 ulps of x at most.
        zero, of_x = err["zero_ulps"], err["zero_ulps_of_x"]
        print(f"; at the {zero.size} doubles within 8 of its zeros: max {zero.max():.1f}"
              f" ulp of the result, 2**{math.log2(of_x.max()):.1f} ulp of the argument", end="")
        # |error| <= 2 ulp(f(x)) + 2**-47 ulp(x), divided by |error| (0 where it is 0).
        with np.errstate(divide="ignore"):
            assert np.all(BOUNDS[name] / zero + REDUCTION_ULPS_OF_X / of_x >= 1.0)


# -- the same bits on every CPU: one explicit fused multiply-add -----------------------------
_BITS_SCRIPT = """
import hashlib, json, re, sys
import numpy as np
from numba import njit
from dipolarnav.model import _vector_math as vm

# One loop per function, as the test's own (a loop calling several stays scalar).
@njit(error_model="numpy")
def atan2(y, x, a, out):
    for i in range(x.size):
        out[i] = vm.vatan2(y[i], x[i])

@njit(error_model="numpy")
def atan2_normal(y, x, a, out):
    for i in range(x.size):
        out[i] = vm.vatan2_normal(y[i], x[i])

@njit(error_model="numpy")
def sin_cos(y, x, a, out):
    for i in range(a.size):
        s, c = vm.vsincos(a[i])
        out[i] = s
        out[a.size + i] = c

@njit(error_model="numpy")
def log(y, x, a, out):
    for i in range(x.size):
        out[i] = vm.vlog(abs(y[i]) + 1e-3)

@njit(error_model="numpy")
def log1p(y, x, a, out):
    for i in range(x.size):
        out[i] = vm.vlog1p(abs(x[i]))

@njit(error_model="numpy")
def exp(y, x, a, out):
    for i in range(x.size):
        out[i] = vm.vexp(y[i] * 5.0)

@njit(error_model="numpy")
def wrap(y, x, a, out):
    for i in range(a.size):
        out[i] = vm.vwrap(a[i])

@njit(error_model="numpy")
def fma(y, x, a, out):
    for i in range(x.size):
        out[i] = vm._fma(x[i], y[i], -x[i] * y[i])  # the rounding error of x * y

rng = np.random.default_rng(5)
n = 20000
# The law's arguments: atan2's larger component in [0.7, 3.5) and the smaller one down to
# the subnormals (and uniform in [-10, 10]); attitude angles in [-64, 64] and wound to 2**28.
big = rng.uniform(0.7, 3.5, n) * rng.choice([-1.0, 1.0], n)
small = big * 10.0 ** rng.uniform(-320, 0, n) * rng.choice([-1.0, 1.0], n)
swap = rng.random(n) < 0.5
y = np.r_[np.where(swap, big, small), rng.uniform(-10, 10, n)]
x = np.r_[np.where(swap, small, big), rng.uniform(-10, 10, n)]
a = np.r_[rng.uniform(-64, 64, n), 10.0 ** rng.uniform(-10, np.log10(2.0**28), n)]
result, registers = {}, {}
for loop in (atan2, atan2_normal, sin_cos, log, log1p, exp, wrap, fma):
    out = np.zeros(2 * a.size)
    loop(y, x, a, out)
    result[loop.__name__] = hashlib.sha256(out.tobytes()).hexdigest()
    asm = "\\n".join(loop.inspect_asm().values())
    registers[loop.__name__] = {r: len(re.findall("%" + r + "[0-9]", asm)) for r in ("ymm", "zmm")}
if "batch" in sys.argv:  # a short block-engine run of the paper's scenario, 8 vehicles
    import dipolarnav as dn
    sc = dn.scenarios.paper()
    s0 = np.r_[sc.start.position, sc.start.attitude]
    rng = np.random.default_rng(3)
    starts = s0 + np.c_[rng.uniform(-2, 2, (8, 3)), rng.uniform(-0.5, 0.5, (8, 3))]
    batch = dn.simulate_batch(sc, starts=starts, duration=20.0, record_every=10, engine="block",
                              workers=1)
    h = hashlib.sha256()
    for run in batch:
        h.update(np.ascontiguousarray(run.states).tobytes())
        h.update(np.ascontiguousarray(run.commands).tobytes())
    result["simulate_batch (paper, block engine)"] = h.hexdigest()
print(json.dumps({"bits": result, "registers": registers}))
"""


def _bits_on(env_changes: dict[str, str], tmp_path, *args: str, fresh: bool = True) -> dict:
    """The script's hashes of the results (``"bits"``) and its loops' register counts
    (``"registers"``), compiled in a subprocess for the CPU of ``env_changes`` (in a fresh
    Numba cache, or with ``fresh=False`` this process's)."""
    env = {**os.environ, **env_changes}
    if fresh:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    proc = subprocess.run([sys.executable, "-c", _BITS_SCRIPT, *args], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 CPU names")
@pytest.mark.skipif(bool(os.environ.get("NUMBA_CPU_NAME")), reason="already the other CPU")
def test_the_same_bits_on_a_cpu_without_fma(tmp_path):
    """The polynomials' multiply-adds are ``llvm.fma.f64``: one rounding whatever the CPU.
    Compiled for the x86-64 baseline without FMA (``NUMBA_CPU_FEATURES=""``: the C library's
    ``fma()``), atan2, sin, cos, log, log1p and exp give the bits of this host's build (its
    ``vfmadd``). With ``llvm.fmuladd`` (before 2026-12-24) the baseline rounded twice and
    atan2, sin and cos differed."""
    native = _bits_on({}, tmp_path / "native")
    baseline = _bits_on({"NUMBA_CPU_NAME": "x86-64", "NUMBA_CPU_FEATURES": ""},
                        tmp_path / "baseline")
    assert baseline["bits"] == native["bits"]


#: Haswell's features (LLVM's names): AVX2 and FMA, no AVX-512. Numba takes the host's
#: features when only ``NUMBA_CPU_NAME`` is set, so they are given, and AVX-512 turned off.
HASWELL = {"NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": (
    "+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+cx8,+f16c,+fma,+fsgsbase,+fxsr,+invpcid,+lzcnt,"
    "+mmx,+movbe,+pclmul,+popcnt,+rdrnd,+sahf,+sse,+sse2,+sse3,+sse4.1,+sse4.2,+ssse3,+xsave,"
    "+xsaveopt,-avx512f")}


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 CPU names")
@pytest.mark.skipif(bool(os.environ.get("NUMBA_CPU_NAME")), reason="already the other CPU")
def test_the_same_bits_on_an_avx2_cpu_as_on_this_one(tmp_path):
    """Compiled for Haswell (AVX2: 4 doubles an instruction) in a fresh cache, the vector
    maths over the law's arguments and a 20 s block-engine run of 8 vehicles in the paper's
    world give this host's bits (on an AVX-512 host its loops are 8 doubles wide: the
    lanes are split differently, each lane's operations are the same). About 50 s: the
    block engine compiles afresh."""
    host = sorted(f for f, on in llvm.get_host_cpu_features().items() if on and f.startswith("avx"))
    print(f"\nthis host: {llvm.get_host_cpu_name()}, {' '.join(host)}")
    native = _bits_on({}, tmp_path / "native", "batch", fresh=False)
    avx2 = _bits_on(HASWELL, tmp_path / "haswell", "batch")
    for name, regs in native["registers"].items():  # the loops' widths: ymm 4, zmm 8 doubles
        print(f"{name}: this host's loop {regs}, Haswell's {avx2['registers'][name]}")
    assert all(r["zmm"] == 0 for r in avx2["registers"].values())  # AVX2 only
    assert sum(r["ymm"] for r in avx2["registers"].values()) > 0
    assert avx2["bits"] == native["bits"]


def test_fma_is_correctly_rounded():
    """``_fma(a, b, c)`` is ``a b + c`` rounded once: against exact rational arithmetic, on
    random triples and on ones where the product's rounding error is all that is left."""
    from fractions import Fraction

    from dipolarnav.model._vector_math import _fma

    fused = njit(lambda a, b, c: _fma(a, b, c))
    rng = np.random.default_rng(11)
    a, b = rng.uniform(-1e3, 1e3, (2, 300))
    triples = [(x, y, z) for x, y, z in zip(a, b, rng.uniform(-1e3, 1e3, 300), strict=True)]
    triples += [(x, y, -(x * y)) for x, y in zip(a, b, strict=True)]  # the product's error
    triples += [(1.0 + 2.0**-30, 1.0 - 2.0**-30, -1.0)]  # -2**-60 fused, 0.0 unfused
    for x, y, z in triples:
        exact = float(Fraction(x) * Fraction(y) + Fraction(z))  # correctly rounded
        assert fused(x, y, z) == exact, (x, y, z)
