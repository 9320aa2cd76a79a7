"""Branch-free elementary functions that LLVM can vectorise: atan2, sincos, log, log1p, exp, wrap.

Numba compiles ``math.atan2``, ``math.sin`` and friends to calls into the C library, one value
at a time: a loop over a block of vehicles that calls them is not vectorised. The functions
here are polynomial (or rational) approximations written with arithmetic, ``min``/``max``,
``copysign``, ``floor`` and bit casts only, every branch a select, so that a loop over a block
of vehicles that calls them becomes SIMD code (4 doubles per instruction with AVX2; 8 with
AVX-512 where the CPU has it). Nothing is compiled with ``fastmath``: each operation is the
IEEE operation written, and the polynomials' steps ``a * b + c`` are ``llvm.fma.f64``
(:func:`_fma`): one fused multiply-add, a single rounding, on every CPU (the instruction
where the CPU has it, every x86-64 CPU with AVX2 and every 64-bit ARM; the C library's
correctly rounded ``fma()`` on the others). So the results are the same bits on every CPU,
whatever the vector width (``tests/test_vector_math.py`` compiles them for x86-64's
baseline without FMA and compares the bits with this host's). The fused steps made
``atan2`` and ``sincos`` 17-19% faster here (4.06 -> 3.37 and 3.86 -> 3.12 ns a value in a
loop of their own); on a CPU without FMA a loop calling the library's ``fma()`` stays scalar.

Accuracy (measured by ``tests/test_vector_math.py`` against mpmath at 50 digits, errors in
units in the last place of the correctly rounded result):

=================  ==========================================  ==========
function           range                                       max error
=================  ==========================================  ==========
``atan2(y, x)``    all doubles (signed zeros, infinities, NaN  2 ulp
                   as C's ``atan2``)
``sincos(x)``      ``|x| <= 2**28`` (absolute error below      2 ulp
                   ``2**-60`` near the zeros of sin and cos)
``log(x)``         all doubles (0, subnormals, inf, NaN,       1 ulp
                   negatives as C's ``log``)
``log1p(x)``       ``x > -1``                                  2 ulp
``exp(x)``         all doubles (results subnormal below        1 ulp
                   ``x = -708.4``: 2 ulp of the subnormal)
=================  ==========================================  ==========

The coefficients are Cephes' (atan, sin, cos: S. L. Moshier, *Methods and Programs for
Mathematical Functions*, 1989) and fdlibm's (log, exp: Sun Microsystems, 1993), both public.
Each function is small enough that LLVM inlines it into the loop that calls it. Write each
select on a line of its own: a nested conditional expression (``a if c else (b if d else e)``)
compiles to branches, and the loop is no longer vectorised (tests/test_vector_math.py checks
that every function's loop is).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from .._jit import TWO_PI
from .._jit import inlined as _compiled

__all__ = ["to_unit", "vatan2", "vatan2_normal", "vexp", "vfrexp", "vlog", "vlog1p", "vsincos", "vwrap"]


@intrinsic
def _bits(typingctx, x):
    """The IEEE bits of a float64 as an int64 (a bit cast: one instruction, vectorisable)."""
    if not (isinstance(x, types.Float) and x.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _float(typingctx, i):
    """The float64 whose IEEE bits are the int64 ``i``."""
    if not (isinstance(i, types.Integer) and i.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(i), codegen


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` with one rounding, as LLVM's ``llvm.fma.f64``: the ``vfmadd``
    instruction where the CPU has it, else the C library's correctly rounded ``fma()``. The
    same bits on every CPU (``llvm.fmuladd``, used before 2026-12-24, let LLVM fuse or not by
    the CPU compiled for: a CPU without FMA rounded twice; tests/test_vector_math.py compares
    a build for a CPU without FMA with this one)."""

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(double, [double, double, double]), "llvm.fma.f64")
        return builder.call(fn, args)

    return types.float64(types.float64, types.float64, types.float64), codegen


# --- atan2 (Cephes atan.c: a rational approximation on [0, 0.66], one division) -------------
_AT_P0 = -8.750608600031904122785e-01
_AT_P1 = -1.615753718733365076637e01
_AT_P2 = -7.500855792314704667340e01
_AT_P3 = -1.228866684490136173410e02
_AT_P4 = -6.485021904942025371773e01
_AT_Q0 = 2.485846490142306297962e01
_AT_Q1 = 1.650270098316988542046e02
_AT_Q2 = 4.328810604912902668951e02
_AT_Q3 = 4.853903996359136964868e02
_AT_Q4 = 1.945506571482613964425e02
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - PIO2 (the rounding of pi/2)
_PIO2 = math.pi / 2.0
_PIO4 = math.pi / 4.0
_TWO600 = 2.0**600
_TWO_M600 = 2.0**-600
_TWO900 = 2.0**900
_TWO_M900 = 2.0**-900


@_compiled
def _atan_ratio(num, den):
    """``atan(num / den)`` in ``[0, pi/4]`` for ``0 <= num <= den`` finite (``den`` 0 or at
    least ``2**-900``: no subnormal digits lost); NaN for two infinities."""
    # Above 0.66, atan(t) = pi/4 + atan((t-1)/(t+1)).
    big = num > 0.66 * den
    tn = num - den if big else num
    td = num + den if big else den
    t = tn / td
    t = 0.0 if den == 0.0 else t  # atan2(+-0, +-0): the angle of the zero vector's sign bits
    z = t * t
    p = _fma(_fma(_fma(_fma(_AT_P0, z, _AT_P1), z, _AT_P2), z, _AT_P3), z, _AT_P4)
    q = _fma(_fma(_fma(_fma(z + _AT_Q0, z, _AT_Q1), z, _AT_Q2), z, _AT_Q3), z, _AT_Q4)
    r = t * (z * p / q) + t
    return (_PIO4 + (r + 0.5 * _MOREBITS)) if big else r


@_compiled
def _quadrant(r, y, x, swap):
    """``atan2(y, x)`` from ``r = atan(min / max)`` of ``|x|, |y|`` (``swap``: ``|y| > |x|``):
    ``base + sign * r`` with base 0, pi/2 or pi (its rounding error added first)."""
    neg = math.copysign(1.0, x) < 0.0
    r = -r if (neg != swap) else r
    lo = 2.0 * _MOREBITS if neg else 0.0
    lo = _MOREBITS if swap else lo
    hi = math.pi if neg else 0.0
    hi = _PIO2 if swap else hi
    r = hi + (r + lo)
    return math.copysign(r, y)


@_compiled
def vatan2(y, x):
    """``atan2(y, x)`` in ``[-pi, pi]``, branch-free (C's special cases included)."""
    ax = abs(x)
    ay = abs(y)
    num = min(ax, ay)
    den = max(ax, ay)
    # Scaled by a power of two (exact) so that 0.66 * den, num - den and num + den neither
    # lose subnormal digits nor overflow.
    scale = _TWO600 if den < _TWO_M900 else 1.0
    scale = _TWO_M600 if den > _TWO900 else scale
    r = _atan_ratio(num * scale, den * scale)
    r = (_PIO4 + 0.5 * _MOREBITS) if num == math.inf else r  # both infinite
    r = _quadrant(r, y, x, ay > ax)
    return x + y if (x != x) | (y != y) else r


@_compiled
def vatan2_normal(y, x):
    """:func:`vatan2` for finite ``x``, ``y`` whose larger magnitude is 0 or in
    ``[2**-900, 2**900]`` (a vector scaled to a largest component in ``[1, 2)``, say):
    the same operations without the scaling and the infinities, so the same bits there
    (NaN in, NaN out), in fewer instructions."""
    ax = abs(x)
    ay = abs(y)
    r = _quadrant(_atan_ratio(min(ax, ay), max(ax, ay)), y, x, ay > ax)
    nan = x + y  # NaN if either is (infinities are outside the range)
    return nan if nan != nan else r


@_compiled
def to_unit(a):
    """A power of two that takes ``a`` (a positive finite double, or 0) into ``[1, 2)``
    (exact): into ``[2**-51, 2)`` for a subnormal ``a`` and ``[2, 4)`` from ``2**1023``
    (whose reciprocal power is not a normal number), both inside :func:`vatan2_normal`'s
    range, which a vector scaled by it is in."""
    return _float((2046 - min((_bits(a) >> 52) & 0x7FF, 2045)) << 52)


# --- sin and cos (Cephes sin.c: Cody-Waite reduction by pi/4 in three parts) ----------------
_FOPI = 4.0 / math.pi
_DP1 = 7.85398125648498535156e-01
_DP2 = 3.77489470793079817668e-08
_DP3 = 2.69515142907905952645e-15
_S0 = 1.58962301576546568060e-10
_S1 = -2.50507477628578072866e-08
_S2 = 2.75573136213857245213e-06
_S3 = -1.98412698295895385996e-04
_S4 = 8.33333333332211858878e-03
_S5 = -1.66666666666666307295e-01
_C0 = -1.13585365213876817300e-11
_C1 = 2.08757008419747316778e-09
_C2 = -2.75573141792967388112e-07
_C3 = 2.48015872888517045348e-05
_C4 = -1.38888888888730564116e-03
_C5 = 4.16666666666665929218e-02


@_compiled
def vsincos(x):
    """``(sin x, cos x)``, branch-free; accurate for ``|x| <= 2**28`` (NaN for inf and NaN)."""
    ax = abs(x)
    n = np.floor(ax * _FOPI)
    j = n + (n - 2.0 * np.floor(0.5 * n))  # n rounded up to even: j pi/4 is the nearest
    z = ((ax - j * _DP1) - j * _DP2) - j * _DP3  # in [-pi/4, pi/4]
    zz = z * z
    sp = _fma(z * zz, _fma(_fma(_fma(_fma(_fma(_S0, zz, _S1), zz, _S2), zz, _S3), zz, _S4), zz,
                           _S5), z)
    cp = _fma(zz * zz, _fma(_fma(_fma(_fma(_fma(_C0, zz, _C1), zz, _C2), zz, _C3), zz, _C4),
                            zz, _C5), 1.0 - 0.5 * zz)
    quadrant = 0.5 * j - 4.0 * np.floor(0.125 * j)  # (j / 2) mod 4
    odd = quadrant == 1.0 or quadrant == 3.0
    s = cp if odd else sp
    c = sp if odd else cp
    s = -s if quadrant >= 2.0 else s
    c = -c if (quadrant == 1.0 or quadrant == 2.0) else c
    s = -s if x < 0.0 else s
    bad = not (ax <= 3.0e8)  # inf, NaN (and far beyond the accurate range)
    return (math.nan if bad else s), (math.nan if bad else c)


# --- log (fdlibm e_log.c: log(1 + f) = f - f^2/2 + s (f^2/2 + R(s^2)), s = f / (2 + f)) ------
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_SQRT2 = math.sqrt(2.0)
_TWO54 = 2.0**54
_MANTISSA = (1 << 52) - 1
_ONE_BITS = 1023 << 52
_MAGIC_INT = 0x4330000000000000  # the bits of 2**52: int -> float without a conversion


@_compiled
def vlog(x):
    """Natural logarithm, branch-free (``log(0) = -inf``, ``log(x < 0) = NaN``)."""
    sub = x < 2.2250738585072014e-308
    xs = x * _TWO54 if sub else x  # subnormals: scaled into the normal range
    b = _bits(xs)
    e_bits = (b >> 52) & 0x7FF
    e = _float(e_bits | _MAGIC_INT) - 4503599627370496.0 - (1077.0 if sub else 1023.0)
    m = _float((b & _MANTISSA) | _ONE_BITS)  # in [1, 2)
    high = m > _SQRT2
    m = 0.5 * m if high else m  # in [sqrt(1/2), sqrt(2))
    e = e + 1.0 if high else e
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * _fma(w, _fma(w, _LG6, _LG4), _LG2)
    t2 = z * _fma(w, _fma(w, _fma(w, _LG7, _LG5), _LG3), _LG1)
    R = t2 + t1
    hfsq = 0.5 * f * f
    r = e * _LN2_HI - ((hfsq - (s * (hfsq + R) + e * _LN2_LO)) - f)
    r = -math.inf if x == 0.0 else r
    r = math.inf if x == math.inf else r
    return math.nan if not (x >= 0.0) else r


@_compiled
def vlog1p(x):
    """``log(1 + x)``, accurate for small ``x`` (Goldberg: ``x log(u) / (u - 1)``, ``u = 1 + x``)."""
    u = 1.0 + x
    d = u - 1.0
    r = vlog(u) * (x / d)
    r = x if d == 0.0 else r
    return vlog(u) if u == math.inf else r


# --- exp (fdlibm e_exp.c: exp(r) = 1 + 2r / (R(r^2) - r), |r| <= ln2 / 2) ----------------------
_INV_LN2 = 1.44269504088896338700e00
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08
_ROUND = 6755399441055744.0  # 1.5 * 2**52: adding it rounds to an integer in the low bits
_ROUND_BITS = 0x4338000000000000


@_compiled
def _pow2(k):
    """``2**k`` for an integer-valued float ``k`` in ``[-1022, 1023]`` (from its bits)."""
    return _float(((_bits(k + _ROUND) - _ROUND_BITS) + 1023) << 52)


@_compiled
def vexp(x):
    """``e**x``, branch-free (``inf`` above 709.78, 0 below -745.13, NaN for NaN)."""
    xc = min(max(x, -746.0), 710.0)  # NaN becomes -746 here, and NaN again at the end
    k = (xc * _INV_LN2 + _ROUND) - _ROUND  # nearest integer
    hi = xc - k * _LN2_HI  # exact: k has at most 11 bits, LN2_HI 32
    lo = k * _LN2_LO
    r = hi - lo
    t = r * r
    c = r - t * _fma(t, _fma(t, _fma(t, _fma(t, _P5, _P4), _P3), _P2), _P1)
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    # 2**k in two factors, so that k in [-1077, 1025] neither overflows the exponent field
    # nor loses the subnormal results.
    k1 = np.floor(0.5 * k)
    y = (y * _pow2(k1)) * _pow2(k - k1)
    return x if x != x else y


_INV_TWO_PI = 1.0 / TWO_PI


@_compiled
def vwrap(a):
    """The angle ``a`` wrapped to ``(-pi, pi]`` as :func:`dipolarnav._jit.wrap` does, branch-free.

    Inside ``(-pi, pi]`` it is ``a`` itself (as ``wrap``); outside, ``pi - ((pi - a) mod 2 pi)``
    with the quotient rounded, within a few ulps of ``|a|`` of ``wrap``'s exact modulo.
    """
    x = math.pi - a
    r = x - TWO_PI * np.floor(x * _INV_TWO_PI)  # a quotient off by one is corrected below
    r = r + TWO_PI if r < 0.0 else r
    r = r - TWO_PI if r >= TWO_PI else r
    w = math.pi - r
    w = w + TWO_PI if w <= -math.pi else w
    return a if (-math.pi < a and a <= math.pi) else w


# --- frexp for the normal numbers (the field's running products) ------------------------------
_EXP_MASK = 0x7FF << 52
_HALF_EXP = 1022 << 52
_MAGIC_INT = 0x4330000000000000
_TWO52 = 4503599627370496.0


@_compiled
def vfrexp(x):
    """``(m, e)`` with ``x = m 2**e`` and ``|m|`` in ``[0.5, 1)``, ``e`` a float: what
    ``math.frexp`` gives for a normal ``x``, from its bits, branch-free. Not for 0,
    subnormals, inf or NaN (the callers send those elsewhere)."""
    b = _bits(x)
    e = _float(((b >> 52) & 0x7FF) | _MAGIC_INT) - _TWO52 - 1022.0
    return _float((b & ~_EXP_MASK) | _HALF_EXP), e
