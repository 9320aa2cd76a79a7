"""The block batch engine: many vehicles of one world stepped together through the vector units.

:func:`simulate_block` integrates the runs of one world held in *lanes* of a block, one row
per state variable (``(6, lanes)``), so that each stage of an RK4 step is a few loops over
the lanes that LLVM compiles to SIMD code (with :mod:`dipolarnav._vector_math` for atan2,
sin, cos, log and exp). Each step is taken with the law's modes held (the sign of ``u`` and
the dipole side of every lane, as the default integrator holds them within a step), and then
every vehicle-step is checked. A step is *quiet* when nothing happened in it: the vehicle was
not sliding, neither mode switched by its end, it is not too long for its clearance or its
distance to the goal (the guard of :func:`dipolarnav._kernel.step_too_long`), it ends in free
space, and nothing in it left the ranges where the vector code is exact to round-off (a
product of the obstacle factors outside the normal range, an angle beyond ``2**28``, a
non-finite value). For a quiet step, the default integrator (:func:`dipolarnav._kernel.run`)
computes the same held-mode RK4 step and the same law at its end, so the vector results are
taken. Every other vehicle-step is redone by the scalar kernel itself
(:func:`~dipolarnav._kernel.switching_step`, :func:`~dipolarnav._kernel.refined_step`,
:func:`~dipolarnav._kernel._stage_exit`) from the state at its start, so that switch
location, sliding, guarded steps and the ends of runs are the kernel's own. The bookkeeping
of every step (the checks that end a run, the stall test, the metrics, the recording) is
:func:`dipolarnav._kernel.run`'s, transcribed here one step at a time.

A lane whose run ends takes the next run of its chunk, so the lanes stay full until the
chunk runs out.

Differences from the per-run kernel: the vector atan2, sin, cos, log and exp are within
1-2 ulps of the C library's (the field's sums and products are the same operations, so its
direct form is the same to the bit), so states agree to round-off, and a decision that falls
within round-off of its threshold (a mode switching exactly at a step's end, a step exactly at
the guard's length) can fall the other way; see docs/speed.md.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import overload

from . import _kernel as K
from ._jit import allocating as _allocating
from ._jit import clip, tag_flags
from ._jit import compiled as _compiled
from ._layout import P_GOAL_BANK, P_K_PHI, P_LEVEL_ANGLE, P_MAX_RATES
from ._vector_math import _bits, _float, vatan2, vexp, vlog, vlog1p, vsincos, vwrap
from .laws._speed import speed_bound

#: Lanes of a block: the vehicles stepped together (a multiple of every vector width).
LANES = 64
#: Law codes the vector path has (the paper's, the settling bank); others run per vehicle.
VECTOR_LAWS = (0, 1)
#: Values of ``k`` the vector path has: those whose root the kernel takes by square roots.
VECTOR_K = (1.0, 2.0, 4.0, 8.0)

_RESCALE = 1e100
_BIG = 1e300
_TINY = 1e-300
_LN2 = math.log(2.0)
_NORMAL_MIN = 2.2250738585072014e-308
_EXP_MASK = 0x7FF << 52
_HALF_EXP = 1022 << 52
_MAGIC_INT = 0x4330000000000000
_TWO52 = 4503599627370496.0
_HYPOT_LO = 1e-150  # |gx|, |gy| in [_HYPOT_LO, _HYPOT_HI]: sqrt(gx^2 + gy^2) = hypot to 1 ulp
_HYPOT_HI = 1e150

# Rows of the per-lane work array W (shape (N_ROWS, lanes)).
R_SX, R_SY, R_SZ, R_G, R_GE, R_FLAG, R_V, R_SCALE, R_LOG = range(9)
R_HG, R_XN, R_U, R_W1, R_W2, R_W3, R_C2, R_S2 = range(9, 17)
N_ROWS = 17


def vector_rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
    """``(w1, w2, w3)`` of the law tagged ``law``, branch-free (compiled only: see below)."""
    raise NotImplementedError("vector_rates is compiled code only")


@overload(vector_rates)
def _vector_rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
    code = tag_flags(law.count)[0]
    if code not in VECTOR_LAWS:
        return None

    def paper(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
        # dipolarnav.laws._paper.rates with the vector atan2 and wrap.
        phi3d = vatan2(side * gy + 0.0, side * gx + 0.0)
        phi2d = vatan2(-side * gz + 0.0, math.sqrt(gx * gx + gy * gy))
        e2 = vwrap(phi2d - a2)
        e3 = vwrap(phi3d - a3)
        w2 = clip(params[P_K_PHI + 1] * e2, params[P_MAX_RATES + 1], law)
        w3 = clip(params[P_K_PHI + 2] * e3, params[P_MAX_RATES + 2], law)
        phi1d = vatan2(side * c2 * w3 + 0.0, side * w2 + 0.0)
        return clip(params[P_K_PHI] * vwrap(phi1d - a1), params[P_MAX_RATES], law), w2, w3

    def settling_bank(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
        # dipolarnav.laws._settling_bank.rates with the vector atan2 and wrap.
        phi3d = vatan2(side * gy + 0.0, side * gx + 0.0)
        phi2d = vatan2(-side * gz + 0.0, math.sqrt(gx * gx + gy * gy))
        e2 = vwrap(phi2d - a2)
        e3 = vwrap(phi3d - a3)
        w2 = clip(params[P_K_PHI + 1] * e2, params[P_MAX_RATES + 1], law)
        w3 = clip(params[P_K_PHI + 2] * e3, params[P_MAX_RATES + 2], law)
        turn_bank = vatan2(side * c2 * w3 + 0.0, side * w2 + 0.0)
        d2 = e2 * e2 + (c2 * e3) * (c2 * e3)
        level = params[P_LEVEL_ANGLE]
        lam = d2 / (d2 + level * level)
        lam = lam if d2 > 0.0 else 0.0
        goal_bank = params[P_GOAL_BANK]
        phi1d = goal_bank + lam * vwrap(turn_bank - goal_bank)
        return clip(params[P_K_PHI] * vwrap(phi1d - a1), params[P_MAX_RATES], law), w2, w3

    return paper if code == 0 else settling_bank


@_compiled
def _field_start(n, T, params, W):
    """The dipole term of ``S = grad B / B`` and the empty product, per lane."""
    for v in range(n):
        dx = T[0, v] - params[0]
        dy = T[1, v] - params[1]
        dz = T[2, v] - params[2]
        xn = params[3] * dx + params[4] * dy + params[5] * dz
        H = params[8] + params[17] * xn * xn
        f = 2.0 * params[17] * xn / H
        W[R_SX, v] = f * params[3]
        W[R_SY, v] = f * params[4]
        W[R_SZ, v] = f * params[5]
        W[R_G, v] = 1.0
        W[R_GE, v] = 0.0


@_compiled
def _field_obstacle(n, T, ox, oy, oz, rr, W):
    """One obstacle's factor and its term of ``S``, per lane, renormalising the product as
    :func:`dipolarnav._kernel.potential_gradient` does (a branch-free ``frexp``)."""
    r2 = rr * rr
    for v in range(n):
        ex = T[0, v] - ox
        ey = T[1, v] - oy
        ez = T[2, v] - oz
        g = ex * ex + ey * ey + ez * ez - r2
        G = W[R_G, v] * g
        # The bit frexp is frexp for normal numbers; anything else (a factor <= 0: outside
        # free space; a product that left the normal range) sends the step to the kernel.
        aG = abs(G)
        odd = (g <= 0.0) | (aG < _NORMAL_MIN) | (aG == math.inf) | (G != G)
        out = (G > _RESCALE) | (G < 1.0 / _RESCALE)
        b = _bits(G)
        e = _float(((b >> 52) & 0x7FF) | _MAGIC_INT) - _TWO52 - 1022.0
        mant = _float((b & ~_EXP_MASK) | _HALF_EXP)
        W[R_G, v] = mant if out else G
        W[R_GE, v] = W[R_GE, v] + e if out else W[R_GE, v]
        W[R_FLAG, v] = 1.0 if odd else W[R_FLAG, v]
        f = 2.0 / g
        W[R_SX, v] += f * ex
        W[R_SY, v] += f * ey
        W[R_SZ, v] += f * ez


@_compiled
def _field_direct_k4(n, T, params, W):
    """``V`` and the gradient's scale in the direct form for ``k = 4``; ``R_LOG`` marks the
    lanes that need the log form (the kernel's own test)."""
    for v in range(n):
        x = T[0, v]
        y = T[1, v]
        z = T[2, v]
        dx = x - params[0]
        dy = y - params[1]
        dz = z - params[2]
        gamma = dx * dx + dy * dy + dz * dz
        xn = params[3] * dx + params[4] * dy + params[5] * dz
        H = params[8] + params[17] * xn * xn
        ri = params[6]
        b0 = ri * ri - (x * x + y * y + z * z)
        HG = H * W[R_G, v]
        B = HG * b0
        g2 = gamma * gamma
        D = g2 * g2 + B
        Dk = math.sqrt(math.sqrt(D))
        den = Dk * D
        direct = ((W[R_GE, v] == 0.0) & (gamma < params[14]) & (HG > _TINY) & (B > _TINY)
                  & (B < _BIG) & (den > _TINY) & (den < _BIG))
        q = gamma / Dk
        W[R_V, v] = min(q, 1.0)
        W[R_SCALE, v] = B / den
        W[R_LOG, v] = 0.0 if direct else 1.0


@_compiled
def _power_root(x, ik):
    """``(x**k, root)`` as :func:`dipolarnav._kernel._power` and ``_root`` compute them for
    ``k = ik`` in 1, 2, 8 (the same operations); ``root`` is the function ``D -> D**(1/k)``
    applied by the caller through :func:`_root_of`."""
    p = x
    if ik >= 2.0:
        p = x * x
    if ik == 8.0:
        p = x * x * x * x * x * x * x * x
    return p


@_compiled
def _root_of(D, ik):
    r = math.sqrt(D) if ik >= 2.0 else D
    if ik == 8.0:
        r = math.sqrt(math.sqrt(math.sqrt(D)))
    return r


@_compiled
def _field_direct_any(n, T, params, W):
    """:func:`_field_direct_k4` for ``k`` = 1, 2 or 8."""
    ik = params[16]
    for v in range(n):
        x = T[0, v]
        y = T[1, v]
        z = T[2, v]
        dx = x - params[0]
        dy = y - params[1]
        dz = z - params[2]
        gamma = dx * dx + dy * dy + dz * dz
        xn = params[3] * dx + params[4] * dy + params[5] * dz
        H = params[8] + params[17] * xn * xn
        ri = params[6]
        b0 = ri * ri - (x * x + y * y + z * z)
        HG = H * W[R_G, v]
        B = HG * b0
        D = _power_root(gamma, ik) + B
        Dk = _root_of(D, ik)
        den = Dk * D
        direct = ((W[R_GE, v] == 0.0) & (gamma < params[14]) & (HG > _TINY) & (B > _TINY)
                  & (B < _BIG) & (den > _TINY) & (den < _BIG))
        W[R_V, v] = min(gamma / Dk, 1.0)
        W[R_SCALE, v] = B / den
        W[R_LOG, v] = 0.0 if direct else 1.0


@_compiled
def _field_log(n, T, params, W):
    """The log form (:func:`dipolarnav._kernel._log_form`) in the lanes marked ``R_LOG``,
    branch-free with the vector log and exp: linear in the number of obstacles, whatever
    the size of the product."""
    k = params[7]
    for v in range(n):
        x = T[0, v]
        y = T[1, v]
        z = T[2, v]
        dx = x - params[0]
        dy = y - params[1]
        dz = z - params[2]
        gamma = dx * dx + dy * dy + dz * dz
        xn = params[3] * dx + params[4] * dy + params[5] * dz
        H = params[8] + params[17] * xn * xn
        ri = params[6]
        b0 = ri * ri - (x * x + y * y + z * z)
        G = W[R_G, v]
        log_B = vlog(H) + vlog(G) + W[R_GE, v] * _LN2 + vlog(b0)
        log_B = log_B if ((G > 0.0) & (b0 > 0.0)) else math.nan
        log_gk = k * vlog(gamma)
        delta = log_B - log_gk
        sp = max(delta, 0.0) + vlog1p(vexp(-abs(delta)))
        log_D = log_gk + sp
        V = vexp(-sp / k)
        scale = vexp(log_B - (1.0 + 1.0 / k) * log_D)
        at_goal = gamma == 0.0
        V = 0.0 if at_goal else V
        scale = vexp(-log_B / k) if at_goal else scale
        use = W[R_LOG, v] != 0.0
        W[R_V, v] = V if use else W[R_V, v]
        W[R_SCALE, v] = scale if use else W[R_SCALE, v]


@_compiled
def _law_block(n, T, HOLD, SIDE, params, W, Kout, law):
    """The gradient, the law with the held modes and the model's derivative, per lane."""
    k = params[7]
    for v in range(n):
        x = T[0, v]
        y = T[1, v]
        z = T[2, v]
        dx = x - params[0]
        dy = y - params[1]
        dz = z - params[2]
        gamma = dx * dx + dy * dy + dz * dz
        ri = params[6]
        b0 = ri * ri - (x * x + y * y + z * z)
        f = 2.0 / b0
        sx = W[R_SX, v] - f * x
        sy = W[R_SY, v] - f * y
        sz = W[R_SZ, v] - f * z
        scale = W[R_SCALE, v]
        c = gamma / k
        gx = scale * (2.0 * dx - c * sx)
        gy = scale * (2.0 * dy - c * sy)
        gz = scale * (2.0 * dz - c * sz)
        a1 = T[3, v]
        a2 = T[4, v]
        a3 = T[5, v]
        s2, c2 = vsincos(a2)
        s3, c3 = vsincos(a3)
        side = SIDE[v]
        w1, w2, w3 = vector_rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law)
        F1 = speed_bound(gamma, gx * gx + gy * gy + gz * gz, params, law)
        u = -HOLD[v] * F1
        Kout[0, v] = c3 * c2 * u
        Kout[1, v] = s3 * c2 * u
        Kout[2, v] = -s2 * u
        Kout[3, v] = w1
        Kout[4, v] = w2
        Kout[5, v] = w3
        W[R_HG, v] = c3 * c2 * gx + s3 * c2 * gy - s2 * gz
        W[R_XN, v] = params[3] * dx + params[4] * dy + params[5] * dz
        W[R_U, v] = u
        W[R_W1, v] = w1
        W[R_W2, v] = w2
        W[R_W3, v] = w3
        W[R_C2, v] = c2
        W[R_S2, v] = s2
        m = max(abs(gx), abs(gy))
        odd = (m > _HYPOT_HI) | ((m < _HYPOT_LO) & (m > 0.0))
        W[R_FLAG, v] = 1.0 if odd else W[R_FLAG, v]


@_compiled
def _derivative_block(n, T, HOLD, SIDE, params, obstacles, W, Kout, law):
    """The closed loop's derivative at the lanes' states ``T`` with the modes held."""
    _field_start(n, T, params, W)
    for i in range(obstacles.shape[0]):
        _field_obstacle(n, T, obstacles[i, 0], obstacles[i, 1], obstacles[i, 2],
                        obstacles[i, 3], W)
    if params[16] == 4.0:
        _field_direct_k4(n, T, params, W)
    else:
        _field_direct_any(n, T, params, W)
    need = 0.0
    for v in range(n):
        need += W[R_LOG, v]
    if need != 0.0:
        _field_log(n, T, params, W)
    _law_block(n, T, HOLD, SIDE, params, W, Kout, law)


@_compiled
def _rk4_block(n, dt, S, K1, HOLD, SIDE, params, obstacles, W, K2, K3, K4, T, OUT, KN, law):
    """One held-mode RK4 step of every lane (``K1`` holds the derivative at ``S``), and the
    derivative ``KN`` at its end, as :func:`dipolarnav._kernel.rk4_step` computes them."""
    h = 0.5 * dt
    for j in range(6):
        for v in range(n):
            T[j, v] = S[j, v] + h * K1[j, v]
    for v in range(n):
        W[R_FLAG, v] = 0.0
    _derivative_block(n, T, HOLD, SIDE, params, obstacles, W, K2, law)
    for j in range(6):
        for v in range(n):
            T[j, v] = S[j, v] + h * K2[j, v]
    _derivative_block(n, T, HOLD, SIDE, params, obstacles, W, K3, law)
    for j in range(6):
        for v in range(n):
            T[j, v] = S[j, v] + dt * K3[j, v]
    _derivative_block(n, T, HOLD, SIDE, params, obstacles, W, K4, law)
    c = dt / 6.0
    for j in range(6):
        for v in range(n):
            OUT[j, v] = S[j, v] + c * (K1[j, v] + 2.0 * K2[j, v] + 2.0 * K3[j, v] + K4[j, v])
    _derivative_block(n, OUT, HOLD, SIDE, params, obstacles, W, KN, law)


# Rows of the per-lane end-of-step array E (shape (N_END, lanes)).
E_DIST, E_NEAREST, E_GOAL, E_LENGTH, E_P, E_Q, E_R, E_QUIET = range(8)
N_END = 8


@_compiled
def _end_block(n, S, OUT, HOLD, SIDE, SLIDE, DIST, GOAL, guard, params, obstacles, W, E):
    """Per lane at the step's end: clearance, distance to the goal, step length, body rates,
    and whether the step is quiet (see the module's docstring)."""
    for v in range(n):
        x = OUT[0, v]
        y = OUT[1, v]
        z = OUT[2, v]
        E[E_DIST, v] = params[6] - math.sqrt(x * x + y * y + z * z)
        E[E_NEAREST, v] = -1.0
    for i in range(obstacles.shape[0]):
        ox = obstacles[i, 0]
        oy = obstacles[i, 1]
        oz = obstacles[i, 2]
        rr = obstacles[i, 3]
        fi = float(i)
        for v in range(n):
            ex = OUT[0, v] - ox
            ey = OUT[1, v] - oy
            ez = OUT[2, v] - oz
            d = math.sqrt(ex * ex + ey * ey + ez * ez) - rr
            closer = d < E[E_DIST, v]
            E[E_DIST, v] = d if closer else E[E_DIST, v]
            E[E_NEAREST, v] = fi if closer else E[E_NEAREST, v]
    for v in range(n):
        ex = OUT[0, v] - params[0]
        ey = OUT[1, v] - params[1]
        ez = OUT[2, v] - params[2]
        E[E_GOAL, v] = math.sqrt(ex * ex + ey * ey + ez * ez)
        ex = OUT[0, v] - S[0, v]
        ey = OUT[1, v] - S[1, v]
        ez = OUT[2, v] - S[2, v]
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
        E[E_LENGTH, v] = length
        s1, c1 = vsincos(OUT[3, v])
        c2 = W[R_C2, v]
        s2 = W[R_S2, v]
        w1 = W[R_W1, v]
        w2 = W[R_W2, v]
        w3 = W[R_W3, v]
        E[E_P, v] = w1 - s2 * w3
        E[E_Q, v] = c1 * w2 + c2 * s1 * w3
        E[E_R, v] = -s1 * w2 + c2 * c1 * w3
        hg = W[R_HG, v]
        xn = W[R_XN, v]
        sig_end = 1.0 if hg >= 0.0 else -1.0
        side_end = 1.0 if xn >= 0.0 else -1.0
        total = (OUT[0, v] + OUT[1, v] + OUT[2, v] + OUT[3, v] + OUT[4, v] + OUT[5, v]
                 + W[R_V, v] + W[R_U, v] + w1 + w2 + w3 + hg + xn + length)
        too_long = (length > K.GUARD_CLEARANCE * DIST[v]) | (
            (GOAL[v] > 0.0) & (length > K.GUARD_GOAL * GOAL[v]))
        cut = 1.0 if (guard & too_long) else 0.0
        quiet = ((W[R_FLAG, v] == 0.0) & (SLIDE[v] == 0.0) & (sig_end == HOLD[v])
                 & (side_end == SIDE[v]) & (abs(total) < math.inf) & (E[E_DIST, v] > 0.0)
                 & (cut == 0.0))
        E[E_QUIET, v] = 1.0 if quiet else 0.0


# Rows of the per-lane state array LS (shape (N_LANE, lanes)): what dipolarnav._kernel.run
# keeps in local variables between its steps, one column per lane.
(L_HOLD, L_SIDE, L_SLIDE, L_DIST, L_NEAREST, L_GOAL, L_HG, L_XN, L_U, L_W1, L_W2, L_W3, L_V,
 L_BP, L_BQ, L_BR, L_HLAST, L_VEH, L_STEP, L_ROWS) = range(20)
N_LANE = 20


@_compiled
def _sign(a):
    return 1.0 if a >= 0.0 else -1.0


@_compiled
def _move_lane(src, dst, S, K1, PREV, LS):
    for j in range(6):
        S[j, dst] = S[j, src]
        K1[j, dst] = K1[j, src]
        PREV[j, dst] = PREV[j, src]
    for j in range(N_LANE):
        LS[j, dst] = LS[j, src]


@_compiled
def _set_law(ln, s, u, w1, w2, w3, V, hg, xn, k1, S, K1, LS):
    """Lane ``ln`` at state ``s`` with the law's values there (its next step holds its modes);
    the body rates by the C library's sin and cos, as :func:`dipolarnav._kernel.run`."""
    for j in range(6):
        S[j, ln] = s[j]
        K1[j, ln] = k1[j]
    LS[L_U, ln] = u
    LS[L_W1, ln] = w1
    LS[L_W2, ln] = w2
    LS[L_W3, ln] = w3
    LS[L_V, ln] = V
    LS[L_HG, ln] = hg
    LS[L_XN, ln] = xn
    LS[L_HOLD, ln] = _sign(hg)
    LS[L_SIDE, ln] = _sign(xn)
    s1 = math.sin(s[3])
    c1 = math.cos(s[3])
    c2 = math.cos(s[4])
    LS[L_BP, ln] = w1 - math.sin(s[4]) * w3
    LS[L_BQ, ln] = c1 * w2 + c2 * s1 * w3
    LS[L_BR, ln] = -s1 * w2 + c2 * c1 * w3


@_compiled
def _start_lane(ln, veh, starts, params, obstacles, dt, metrics, S, K1, LS, s, k1, law):
    """Put run ``veh`` into lane ``ln`` at its start (as :func:`dipolarnav._kernel.run` starts)."""
    for j in range(6):
        s[j] = starts[veh, j]
    K.start_metrics(s, params, obstacles, metrics[veh])
    dist, nearest = K.clearance(s[0], s[1], s[2], params, obstacles)
    u, w1, w2, w3, V, hg, xn = K.derivative(s, params, obstacles, 0.0, 0.0, k1, law)
    _set_law(ln, s, u, w1, w2, w3, V, hg, xn, k1, S, K1, LS)
    LS[L_SLIDE, ln] = metrics[veh, K.M_SLIDING]
    LS[L_DIST, ln] = dist
    LS[L_NEAREST, ln] = nearest
    LS[L_GOAL, ln] = 0.0
    LS[L_HLAST, ln] = dt
    LS[L_VEH, ln] = veh
    LS[L_STEP, ln] = 0.0
    LS[L_ROWS, ln] = 0.0


@_compiled
def _end_lane(ln, status, S, LS, final, codes, steps, rows, metrics):
    veh = int(LS[L_VEH, ln])
    for j in range(6):
        final[veh, j] = S[j, ln]
    codes[veh] = status
    steps[veh] = int(LS[L_STEP, ln])
    rows[veh] = int(LS[L_ROWS, ln])
    metrics[veh, K.M_SLIDING] = LS[L_SLIDE, ln]


@_compiled
def _record_lane(ln, S, LS, s, u, w1, w2, w3, V, states, commands, samples):
    veh = int(LS[L_VEH, ln])
    for j in range(6):
        s[j] = S[j, ln]
    K._record(int(LS[L_ROWS, ln]), s, u, w1, w2, w3, V, LS[L_DIST, ln], int(LS[L_NEAREST, ln]),
              states[veh], commands[veh], samples[veh])
    LS[L_ROWS, ln] += 1.0


@_compiled
def _check_lane(ln, S, LS, n_steps, dt, position_tolerance, cos_tol, stall_steps,
                stall_tolerance, stall_checks, stall_every, record_every, params, obstacles,
                metrics, ring, states, commands, samples, s):
    """The check at the top of :func:`dipolarnav._kernel.run`'s loop for lane ``ln``'s state:
    metrics, stall test, goal, time-out, recording. Returns the status."""
    veh = int(LS[L_VEH, ln])
    m = metrics
    u = LS[L_U, ln]
    w1 = LS[L_W1, ln]
    w2 = LS[L_W2, ln]
    w3 = LS[L_W3, ln]
    V = LS[L_V, ln]
    step = int(LS[L_STEP, ln])
    status = K.RUNNING
    if not (math.isfinite(V) and math.isfinite(u) and math.isfinite(w1)
            and math.isfinite(w2) and math.isfinite(w3)):
        status = K.DIVERGED
    if status == K.RUNNING:
        r = LS[L_BR, ln]
        m[veh, K.M_PEAK_SPEED] = max(m[veh, K.M_PEAK_SPEED], abs(u))
        m[veh, K.M_PEAK_W] = max(m[veh, K.M_PEAK_W], abs(w1))
        m[veh, K.M_PEAK_W + 1] = max(m[veh, K.M_PEAK_W + 1], abs(w2))
        m[veh, K.M_PEAK_W + 2] = max(m[veh, K.M_PEAK_W + 2], abs(w3))
        m[veh, K.M_PEAK_BODY] = max(m[veh, K.M_PEAK_BODY], abs(LS[L_BP, ln]))
        m[veh, K.M_PEAK_BODY + 1] = max(m[veh, K.M_PEAK_BODY + 1], abs(LS[L_BQ, ln]))
        m[veh, K.M_PEAK_BODY + 2] = max(m[veh, K.M_PEAK_BODY + 2], abs(r))
        m[veh, K.M_SAMPLES] += 1.0
        m[veh, K.M_SUM_R2] += r * r
        m[veh, K.M_SUM_W1_2] += w1 * w1
        m[veh, K.M_SUM_W2_2] += w2 * w2
        m[veh, K.M_SUM_W3_2] += w3 * w3
        if step > 0:
            if V - m[veh, K.M_PREV_V] > m[veh, K.M_MAX_V_INCREASE]:
                m[veh, K.M_MAX_V_INCREASE] = V - m[veh, K.M_PREV_V]
            if (u >= 0.0) != (m[veh, K.M_PREV_U] >= 0.0):
                m[veh, K.M_U_SIGN_CHANGES] += 1.0
        m[veh, K.M_PREV_U] = u
        m[veh, K.M_PREV_V] = V
        ex = S[0, ln] - params[0]
        ey = S[1, ln] - params[1]
        ez = S[2, ln] - params[2]
        goal_distance = math.sqrt(ex * ex + ey * ey + ez * ez)
        LS[L_GOAL, ln] = goal_distance
        if stall_steps > 0 and step % stall_every == 0:
            c = step // stall_every
            logit = K.potential_logit(S[0, ln], S[1, ln], S[2, ln], params, obstacles)
            slot = c % (stall_checks + 1)
            path = m[veh, K.M_PATH_LENGTH]
            sliding_time = m[veh, K.M_SLIDING_TIME]
            ring[veh, 0, slot] = logit
            ring[veh, 1, slot] = goal_distance
            ring[veh, 2, slot] = path
            ring[veh, 3, slot] = sliding_time
            if c >= stall_checks:
                old = (c - stall_checks) % (stall_checks + 1)
                if ring[veh, 0, old] - logit <= stall_tolerance:
                    status = K.STALLED
                else:
                    gained = ring[veh, 1, old] - goal_distance
                    travelled = path - ring[veh, 2, old]
                    slid = sliding_time - ring[veh, 3, old]
                    if (gained <= K.NO_PROGRESS_FRACTION * travelled
                            and slid >= K.NO_PROGRESS_SLIDING * stall_checks * stall_every * dt):
                        status = K.NO_PROGRESS
                        m[veh, K.M_WINDOW_PROGRESS] = gained
                        m[veh, K.M_WINDOW_PATH] = travelled
                        m[veh, K.M_WINDOW_SLIDING] = slid
        if goal_distance <= position_tolerance:
            c2 = math.cos(S[4, ln])
            cos_err = (math.cos(S[5, ln]) * c2 * params[3] + math.sin(S[5, ln]) * c2 * params[4]
                       - math.sin(S[4, ln]) * params[5])
            if cos_err >= cos_tol:
                status = K.REACHED
                m[veh, K.M_REACHED_TIME] = step * dt
        if status == K.RUNNING and step >= n_steps:
            status = K.TIMEOUT
    if status != K.RUNNING or step % record_every == 0:
        _record_lane(ln, S, LS, s, u, w1, w2, w3, V, states, commands, samples)
    return status


@_compiled
def _finish_step(ln, quiet, dt, max_halvings, params, obstacles, S, K1, PREV, LS, OUT, KN, W, E,
                 metrics, states, commands, samples, s, nxt, k1, k2, k3, k4, tmp, mid, kmid,
                 prev, cur, trial, k1s, stats, slide, law):
    """The rest of :func:`dipolarnav._kernel.run`'s loop for lane ``ln``: the step (the vector
    one if ``quiet``, else the kernel's own from the state at its start) and the checks of
    where it lands. Returns the status."""
    veh = int(LS[L_VEH, ln])
    m = metrics
    was_sliding = LS[L_SLIDE, ln]
    dist = LS[L_DIST, ln]
    goal_distance = LS[L_GOAL, ln]
    for j in range(6):
        s[j] = S[j, ln]
    cut = False
    if quiet:
        for j in range(6):
            nxt[j] = OUT[j, ln]
            k1[j] = KN[j, ln]
        ev = 0
        u = W[R_U, ln]
        w1 = W[R_W1, ln]
        w2 = W[R_W2, ln]
        w3 = W[R_W3, ln]
        V = W[R_V, ln]
        hg = W[R_HG, ln]
        xn = W[R_XN, ln]
        length = E[E_LENGTH, ln]
    else:
        for j in range(6):
            k1[j] = K1[j, ln]
            prev[j] = PREV[j, ln]
        slide[0] = was_sliding
        if max_halvings > 0:
            for j in range(6):
                k1s[j] = k1[j]
        hg0 = LS[L_HG, ln]
        xn0 = LS[L_XN, ln]
        ev, u, w1, w2, w3, V, hg, xn = K.switching_step(s, dt, params, obstacles, True, slide, 4,
                                                        hg0, xn0, k1, k2, k3, k4, tmp, mid, kmid,
                                                        nxt, law)
        cut = max_halvings > 0 and K.step_too_long(s, nxt, dist, goal_distance)
        if cut:
            for j in range(6):
                k1[j] = k1s[j]
            slide[0] = was_sliding
            ev, u, w1, w2, w3, V, hg, xn = K.refined_step(
                s, dt, dist, goal_distance, max_halvings, params, obstacles, True, slide, hg0,
                xn0, k1, k2, k3, k4, tmp, mid, kmid, cur, trial, k1s, prev, stats, nxt, law)
        LS[L_SLIDE, ln] = slide[0]
        ex = nxt[0] - s[0]
        ey = nxt[1] - s[1]
        ez = nxt[2] - s[2]
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
    m[veh, K.M_EVENTS] += ev
    floor = cut and stats[12] != 0.0
    step = int(LS[L_STEP, ln])
    if not floor:
        if LS[L_SLIDE, ln] != 0.0 or was_sliding != 0.0:
            m[veh, K.M_SLIDING_TIME] += dt
        step += 1
    LS[L_STEP, ln] = step
    if cut:
        m[veh, K.M_PATH_LENGTH] += stats[0]
        if stats[1] > m[veh, K.M_MAX_STEP]:
            m[veh, K.M_MAX_STEP] = stats[1]
        if stats[2] > m[veh, K.M_MAX_STEP_RATIO]:
            m[veh, K.M_MAX_STEP_RATIO] = stats[2]
            m[veh, K.M_RATIO_STEP] = stats[3]
            m[veh, K.M_RATIO_CLEARANCE] = stats[4]
        if stats[5] > m[veh, K.M_MAX_GOAL_RATIO]:
            m[veh, K.M_MAX_GOAL_RATIO] = stats[5]
            m[veh, K.M_GOAL_RATIO_STEP] = stats[6]
            m[veh, K.M_GOAL_RATIO_DISTANCE] = stats[7]
        if stats[8] < m[veh, K.M_MIN_CLEARANCE]:
            m[veh, K.M_MIN_CLEARANCE] = stats[8]
            m[veh, K.M_MIN_CLEARANCE_TO] = int(stats[9])
        m[veh, K.M_REFINED_STEPS] += 1.0
        if stats[10] < m[veh, K.M_MIN_SUBSTEP]:
            m[veh, K.M_MIN_SUBSTEP] = stats[10]
        LS[L_HLAST, ln] = stats[11]
    else:
        LS[L_HLAST, ln] = dt
    if not cut and math.isfinite(length):
        m[veh, K.M_PATH_LENGTH] += length
        if length > m[veh, K.M_MAX_STEP]:
            m[veh, K.M_MAX_STEP] = length
        if dist > 0.0 and length > m[veh, K.M_MAX_STEP_RATIO] * dist:
            m[veh, K.M_MAX_STEP_RATIO] = length / dist
            m[veh, K.M_RATIO_STEP] = length
            m[veh, K.M_RATIO_CLEARANCE] = dist
        if goal_distance > 0.0 and length > m[veh, K.M_MAX_GOAL_RATIO] * goal_distance:
            m[veh, K.M_MAX_GOAL_RATIO] = length / goal_distance
            m[veh, K.M_GOAL_RATIO_STEP] = length
            m[veh, K.M_GOAL_RATIO_DISTANCE] = goal_distance
    m[veh, K.M_LAST_STEP] = length
    m[veh, K.M_LAST_CLEARANCE] = dist
    for j in range(6):
        if not cut:
            prev[j] = s[j]  # else refined_step has set prev: where its last sub-step started
        PREV[j, ln] = prev[j]
        s[j] = nxt[j]
    if quiet:
        dist = E[E_DIST, ln]
        nearest = int(E[E_NEAREST, ln])
    else:
        dist, nearest = K.clearance(s[0], s[1], s[2], params, obstacles)
    if dist < m[veh, K.M_MIN_CLEARANCE]:
        m[veh, K.M_MIN_CLEARANCE] = dist
        m[veh, K.M_MIN_CLEARANCE_TO] = nearest
    status = K.RUNNING
    if not (math.isfinite(s[0]) and math.isfinite(s[1]) and math.isfinite(s[2])
            and math.isfinite(s[3]) and math.isfinite(s[4]) and math.isfinite(s[5])):
        status = K.DIVERGED
        code, d2, n2, length = K._stage_exit(prev, LS[L_HLAST, ln], params, obstacles, k1, k2,
                                             tmp, law)
        m[veh, K.M_LAST_STEP] = length
        if length > m[veh, K.M_MAX_STEP]:
            m[veh, K.M_MAX_STEP] = length
        if code != K.DIVERGED:
            status = code
            nearest = n2
            m[veh, K.M_MIN_CLEARANCE_TO] = n2
            if d2 < m[veh, K.M_MIN_CLEARANCE]:
                m[veh, K.M_MIN_CLEARANCE] = d2
            for j in range(6):
                s[j] = prev[j]
            dist = d2
    elif dist <= 0.0:
        status = K.COLLIDED if nearest >= 0 else K.LEFT_WORKSPACE
    elif floor:
        status = K.STEP_LIMIT
        u, w1, w2, w3, V, hg, xn = K.derivative(s, params, obstacles, 0.0, 0.0, k1, law)
    for j in range(6):
        S[j, ln] = s[j]
    LS[L_DIST, ln] = dist
    LS[L_NEAREST, ln] = nearest
    if status == K.STEP_LIMIT:
        _record_lane(ln, S, LS, s, u, w1, w2, w3, V, states, commands, samples)
    elif status != K.RUNNING:
        nan = math.nan
        _record_lane(ln, S, LS, s, nan, nan, nan, nan, nan, states, commands, samples)
    elif quiet:
        for j in range(6):
            K1[j, ln] = k1[j]
        LS[L_U, ln] = u
        LS[L_W1, ln] = w1
        LS[L_W2, ln] = w2
        LS[L_W3, ln] = w3
        LS[L_V, ln] = V
        LS[L_HG, ln] = hg
        LS[L_XN, ln] = xn
        LS[L_HOLD, ln] = _sign(hg)
        LS[L_SIDE, ln] = _sign(xn)
        LS[L_BP, ln] = E[E_P, ln]
        LS[L_BQ, ln] = E[E_Q, ln]
        LS[L_BR, ln] = E[E_R, ln]
    else:
        _set_law(ln, s, u, w1, w2, w3, V, hg, xn, k1, S, K1, LS)
    return status


@_allocating
def run_block(first, last, lanes, starts, dt, n_steps, position_tolerance, heading_tolerance,
              stall_steps, stall_tolerance, max_halvings, params, obstacles, record_every,
              final, codes, steps, rows, metrics, ring, states, commands, samples, law):
    """Integrate runs ``first .. last - 1`` (rows of ``starts``) in lanes of ``lanes``
    vehicles, each as :func:`dipolarnav._kernel.run` with ``locate`` true would from its
    start to its end; outputs by run: ``final`` state, status ``codes``, ``steps``,
    recorded ``rows``, and ``metrics``, ``ring``, ``states``, ``commands``, ``samples`` as
    that function fills them. Returns the number of vehicle-steps redone by the kernel."""
    L = lanes
    S = np.empty((6, L))
    K1 = np.empty((6, L))
    PREV = np.zeros((6, L))
    LS = np.zeros((N_LANE, L))
    OUT = np.empty((6, L))
    KN = np.empty((6, L))
    K2 = np.empty((6, L))
    K3 = np.empty((6, L))
    K4 = np.empty((6, L))
    T = np.empty((6, L))
    W = np.zeros((N_ROWS, L))
    E = np.zeros((N_END, L))
    s = np.empty(6)
    nxt = np.empty(6)
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    tmp = np.empty(6)
    mid = np.empty(6)
    kmid = np.empty(6)
    prev = np.empty(6)
    cur = np.empty(6)
    trial = np.empty(6)
    k1s = np.empty(6)
    stats = np.zeros(13)
    slide = np.zeros(1)
    cos_tol = math.cos(heading_tolerance) if heading_tolerance >= 0.0 else -2.0
    stall_checks, stall_every = K.stall_checkpoints(stall_steps)
    guard = max_halvings > 0
    redone = 0
    nxt_run = first
    n = 0
    while n < L and nxt_run < last:
        _start_lane(n, nxt_run, starts, params, obstacles, dt, metrics, S, K1, LS, s, k1, law)
        nxt_run += 1
        n += 1
    while n > 0:
        # The check of every lane's current state; a lane whose run ends takes the next run
        # (checked in turn), or the last lane.
        lane = 0
        while lane < n:
            status = _check_lane(lane, S, LS, n_steps, dt, position_tolerance, cos_tol,
                                 stall_steps, stall_tolerance, stall_checks, stall_every,
                                 record_every, params, obstacles, metrics, ring, states,
                                 commands, samples, s)
            if status == K.RUNNING:
                lane += 1
                continue
            _end_lane(lane, status, S, LS, final, codes, steps, rows, metrics)
            if nxt_run < last:
                _start_lane(lane, nxt_run, starts, params, obstacles, dt, metrics, S, K1, LS,
                            s, k1, law)
                nxt_run += 1
            else:
                n -= 1
                if lane < n:
                    _move_lane(n, lane, S, K1, PREV, LS)
        if n == 0:
            break
        # One held-mode RK4 step of every lane, and what is needed to check it.
        _rk4_block(n, dt, S, K1, LS[L_HOLD], LS[L_SIDE], params, obstacles, W, K2, K3, K4, T,
                   OUT, KN, law)
        _end_block(n, S, OUT, LS[L_HOLD], LS[L_SIDE], LS[L_SLIDE], LS[L_DIST], LS[L_GOAL],
                   guard, params, obstacles, W, E)
        ended = 0
        for lane in range(n):
            quiet = E[E_QUIET, lane] != 0.0
            if not quiet:
                redone += 1
            status = _finish_step(lane, quiet, dt, max_halvings, params, obstacles, S, K1, PREV,
                                  LS, OUT, KN, W, E, metrics, states, commands, samples, s, nxt,
                                  k1, k2, k3, k4, tmp, mid, kmid, prev, cur, trial, k1s, stats,
                                  slide, law)
            if status != K.RUNNING:
                _end_lane(lane, status, S, LS, final, codes, steps, rows, metrics)
                LS[L_VEH, lane] = -1.0
                ended += 1
        if ended:
            # Ended lanes take the next runs, or are filled from the end.
            lane = 0
            while lane < n:
                if LS[L_VEH, lane] >= 0.0:
                    lane += 1
                elif nxt_run < last:
                    _start_lane(lane, nxt_run, starts, params, obstacles, dt, metrics, S, K1,
                                LS, s, k1, law)
                    nxt_run += 1
                    lane += 1
                else:
                    n -= 1
                    if lane < n:
                        _move_lane(n, lane, S, K1, PREV, LS)
    return redone
