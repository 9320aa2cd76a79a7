"""The block batch engine: many vehicles of one world stepped together through the vector units.

:func:`simulate_block` integrates the runs of one world held in *lanes* of a block, one row
per state variable (``(6, lanes)``), so that each stage of an RK4 step is a few loops over
the lanes that LLVM compiles to SIMD code (with :mod:`dipolarnav.model._vector_math` for atan2,
sin, cos, log and exp). Each step is taken with the law's modes held (the sign of ``u`` and
the dipole side of every lane, as the default integrator holds them within a step), and then
every vehicle-step is checked. A step is *quiet* when nothing happened in it: the vehicle was
not sliding, neither mode switched by its end, it is not too long for its clearance or its
distance to the goal (the guard of :func:`dipolarnav.engines._kernel.step_too_long`), it ends in free
space, and nothing in it left the ranges where the vector code is exact to round-off (a
product of the obstacle factors outside the normal range, an angle beyond ``2**28``, a
non-finite value). For a quiet step, the default integrator (:func:`dipolarnav.engines._kernel.run`)
computes the same held-mode RK4 step and the same law at its end, so the vector results are
taken. Every other vehicle-step is redone by the scalar kernel itself
(:func:`~dipolarnav.engines._kernel.switching_step`, :func:`~dipolarnav.engines._kernel.refined_step`,
:func:`~dipolarnav.engines._kernel._stage_exit`) from the state at its start, so that switch
location, sliding, guarded steps and the ends of runs are the kernel's own. The bookkeeping
of every step (the checks that end a run, the stall test, the metrics, the recording) is
:func:`dipolarnav.engines._kernel.run`'s, transcribed here one step at a time.

A lane whose run ends takes the next run of its chunk, so the lanes stay full until the
chunk runs out.

Differences from the per-run kernel: the vector atan2, sin, cos, log and exp are within
1-2 ulps of the C library's (the field's sums and products are the same operations, so its
direct form is the same to the bit), and the law takes the heading's errors as angles in the
attitude's frame (:func:`dipolarnav.laws._vector.turn_rates`, the same angles within a few
ulps), so states agree to round-off, and a decision that falls
within round-off of its threshold (a mode switching exactly at a step's end, a step exactly at
the guard's length) can fall the other way; see docs/speed.md.
"""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
from numba.core import event

from .._jit import allocating as _allocating
from .._jit import compile_lock
from .._jit import compiled as _compiled
from ..laws import law_code
from ..laws._layout import (
    P_APPROACH_RATE,
    P_K_L,
    P_K_U,
    P_K_Z,
    P_MAX_SPEED,
)
from ..laws._speed import speed
from ..laws._vector import VECTOR_LAWS, lay_gains, rates_in_lanes
from ..model._vector_math import vexp, vlog, vlog1p, vsincos
from ..results._trajectory import Trajectory
from ..scenarios._scenario import Scenario
from . import _kernel as K
from ._lanes import (
    LANES,
    N_F,
    S_FLAG,
    S_G,
    S_GE,
    S_SY,
    S_SZ,
    dipole_lanes,
    lay_field,
    obstacle_lanes,
    point_in_lane,
)
from ._simulate import _CompileNotice, _Loop, kernel_tag
from ._threads import take_in_turn

# LANES (dipolarnav.engines._lanes): the vehicles of a block, stepped together.

#: Values of ``k`` the vector path has: those whose root the kernel takes by square roots.
VECTOR_K = K.VECTOR_K

_LN2 = math.log(2.0)

# The block's memory: ONE flat array Z of rows of LANES doubles, every row at a constant
# offset. The vector loops index Z[row * LANES + lane] with compile-time rows, so that LLVM
# sees a constant distance between every load and store and vectorises without runtime
# alias checks (separate arrays, or rows of a 2-d array with a run-time stride, need one
# check per pair of arrays, and past a few pairs LLVM gives up and leaves the loop scalar).
Z_S = 0  # 6 rows: the lanes' states
Z_K1 = 6  # the derivative at S (the modes held)
Z_T = 12  # a stage's state
Z_KD = 18  # a stage's derivative; after the step, the derivative at OUT (KN)
Z_ACC = 24  # k1 + 2 k2 + 2 k3 + k4
Z_OUT = 30  # the step's end
Z_PREV = 36  # dipolarnav.engines._kernel.run's prev
Z_W = 42  # N_ROWS rows of work values (R_*)
# Rows of W.
R_SX, R_SY, R_SZ, R_G, R_GE, R_FLAG, R_V, R_SCALE, R_LOG = range(9)
R_HG, R_XN, R_U, R_W1, R_W2, R_W3, R_C2, R_S2 = range(9, 17)
R_GX, R_GY, R_GZ, R_E2, R_E3, R_S3, R_C3 = range(17, 24)  # passed between the law's loops
# The law's gains and bounds, the scenario's in every lane (laid in once: _lay_constants), so
# that the law's rate loops are the fleet's (dipolarnav.laws._vector.rates_in_lanes).
# R_SX .. R_FLAG are the field's lane loops' sums (dipolarnav.engines._lanes' S_* rows).
R_KP1, R_KP2, R_KP3, R_MR1, R_MR2, R_MR3, R_LEVEL, R_GOAL_BANK = range(24, 32)
N_ROWS = 32
Z_E = Z_W + N_ROWS  # N_END rows: the end-of-step values (E_*)
E_DIST, E_NEAREST, E_GOAL, E_LENGTH, E_P, E_Q, E_R, E_QUIET, E_SPECIAL = range(9)
N_END = 9
Z_LS = Z_E + N_END  # N_LANE rows: what dipolarnav.engines._kernel.run keeps between steps (L_*)
(L_HOLD, L_SIDE, L_SLIDE, L_DIST, L_NEAREST, L_GOAL, L_HG, L_XN, L_U, L_W1, L_W2, L_W3, L_V,
 L_BP, L_BQ, L_BR, L_HLAST, L_VEH, L_STEP, L_ROWS) = range(20)
N_LANE = 20
Z_M = Z_LS + N_LANE  # N_METRICS rows: each lane's run's metrics (dipolarnav.engines._kernel's M_*)
Z_KEEP = Z_M + K.N_METRICS  # N_KEEP rows: what _finish_quiet_block keeps of the loud lanes
N_KEEP = 46
# N_F rows: the field's constants (dipolarnav.engines._lanes' F_* rows), the scenario's in
# every lane (laid in once: _lay_constants), so that the field's lane loops are the fleet's.
# Last, so that the rows before sit where they sat before them (with them after the work
# rows, a batch on one thread was 7% slower, median of 8 pairs, its held-mode step not) and
# a lane that moves (_move_lane) leaves them: they are every lane's.
Z_F = Z_KEEP + N_KEEP
N_Z = Z_F + N_F


def _at(row: int) -> int:
    """The offset of row ``row`` of Z."""
    return row * LANES


# Offsets of the rows the vector loops use.
_S, _K1, _T, _KD, _ACC, _OUT = _at(Z_S), _at(Z_K1), _at(Z_T), _at(Z_KD), _at(Z_ACC), _at(Z_OUT)
_SX, _SY, _SZ, _G, _GE, _FLAG = (_at(Z_W + r) for r in (R_SX, R_SY, R_SZ, R_G, R_GE, R_FLAG))
_V, _SCALE, _LOG, _HG, _XN = (_at(Z_W + r) for r in (R_V, R_SCALE, R_LOG, R_HG, R_XN))
_U, _W1, _W2, _W3, _C2, _S2 = (_at(Z_W + r) for r in (R_U, R_W1, R_W2, R_W3, R_C2, R_S2))
_GX, _GY, _GZ, _E2, _E3, _S3, _C3 = (_at(Z_W + r) for r in (R_GX, R_GY, R_GZ, R_E2, R_E3,
                                                               R_S3, R_C3))
_KP1, _KP2, _KP3, _MR1, _MR2, _MR3, _LEVEL, _GOAL_BANK = (
    _at(Z_W + r) for r in (R_KP1, R_KP2, R_KP3, R_MR1, R_MR2, R_MR3, R_LEVEL, R_GOAL_BANK))
_DIST, _NEAREST, _GOAL, _LENGTH, _P, _Q, _R, _QUIET, _SPECIAL = (_at(Z_E + r)
                                                                 for r in range(N_END))
_HOLD, _SIDE, _SLIDE = _at(Z_LS + L_HOLD), _at(Z_LS + L_SIDE), _at(Z_LS + L_SLIDE)
_LDIST, _LGOAL = _at(Z_LS + L_DIST), _at(Z_LS + L_GOAL)
_STRIDE = LANES
_F = _at(Z_F)
assert (_SY, _SZ, _G, _GE, _FLAG) == tuple(_SX + r * LANES for r in (S_SY, S_SZ, S_G, S_GE,
                                                                      S_FLAG))


@_compiled
def _field_start(n, Z):
    """The dipole term of ``S = grad B / B`` and the empty product, per lane."""
    dipole_lanes(n, Z, _T, _F, _SX)


@_compiled
def _field_obstacles(n, Z, obstacles):
    """The obstacles' factors and terms of ``S``, per lane (flagged where odd: the kernel's)."""
    obstacle_lanes(n, Z, obstacles, _T, _F, _SX, False)


@_compiled
def _field_direct(n, Z, params, ik):
    """``V`` and the gradient's scale in the direct form (``k = ik``: 1, 2, 4 or 8);
    ``R_LOG`` marks the lanes that need the log form (the kernel's own test)."""
    big_root = params[14]
    for v in range(n):
        _, _, _, _, _, _, gamma, _, H, b0, _, _, _ = point_in_lane(Z, v, _T, _F, _SX)
        HG = H * Z[_G + v]
        V, scale, direct = K.direct_form(gamma, HG, HG * b0, Z[_GE + v], big_root, ik)
        Z[_V + v] = V
        Z[_SCALE + v] = scale
        Z[_LOG + v] = 0.0 if direct else 1.0


@_compiled
def _field_direct_k4(n, Z, params):
    _field_direct(n, Z, params, 4.0)


@_compiled
def _field_log(n, Z, params):
    """The log form (:func:`dipolarnav.engines._kernel._log_form`) in the lanes marked ``R_LOG``,
    branch-free with the vector log and exp: linear in the number of obstacles, whatever
    the size of the product."""
    k = params[7]
    for v in range(n):
        _, _, _, _, _, _, gamma, _, H, b0, _, _, _ = point_in_lane(Z, v, _T, _F, _SX)
        G = Z[_G + v]
        log_B = vlog(H) + vlog(G) + Z[_GE + v] * _LN2 + vlog(b0)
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
        use = Z[_LOG + v] != 0.0
        Z[_V + v] = V if use else Z[_V + v]
        Z[_SCALE + v] = scale if use else Z[_SCALE + v]


@_compiled
def _law_block(n, Z, params, law):
    """The gradient, the law with the held modes and the model's derivative (into KD),
    per lane.

    Three loops over the lanes (the gradient and the model, then the heading's errors and
    rates, then the bank rate), their values passed in rows: the same operations as one
    loop, so the same bits, and the law 17% faster (34 -> 28 ns a lane, measured alone).
    One loop's body is too long for the CPU to overlap two vehicles' chains of atan2, wrap,
    atan2; the three short ones it overlaps.
    """
    inv_k = 1.0 / params[7]
    k_u, k_z, k_l, max_speed = params[P_K_U], params[P_K_Z], params[P_K_L], params[P_MAX_SPEED]
    approach_rate = params[P_APPROACH_RATE]
    for v in range(n):
        _, _, _, dx, dy, dz, gamma, xn, _, _, sx, sy, sz = point_in_lane(Z, v, _T, _F, _SX)
        # gamma * inv_k = gamma / k exactly: k is a power of two (VECTOR_K)
        gx, gy, gz = K.gradient_of(Z[_SCALE + v], 2.0 * dx, 2.0 * dy, 2.0 * dz, gamma * inv_k,
                                   sx, sy, sz)
        s2, c2 = vsincos(Z[_T + 4 * _STRIDE + v])
        s3, c3 = vsincos(Z[_T + 5 * _STRIDE + v])
        F1 = speed(gamma, gx * gx + gy * gy + gz * gz, k_u, k_z, k_l, max_speed, approach_rate)
        u = -Z[_HOLD + v] * F1
        hx, hy, hz = K.heading_vector(c2, s2, c3, s3)
        Z[_KD + v] = hx * u
        Z[_KD + _STRIDE + v] = hy * u
        Z[_KD + 2 * _STRIDE + v] = hz * u
        Z[_HG + v] = hx * gx + hy * gy + hz * gz
        Z[_XN + v] = xn
        Z[_U + v] = u
        Z[_C2 + v] = c2
        Z[_S2 + v] = s2
        Z[_C3 + v] = c3
        Z[_S3 + v] = s3
        Z[_GX + v] = gx
        Z[_GY + v] = gy
        Z[_GZ + v] = gz
    rates_in_lanes(n, Z, _T + 3 * _STRIDE, _S2, _C2, _S3, _C3, _GX, _GY, _GZ, _SIDE, _KP1,
                   _KP2, _KP3, _MR1, _MR2, _MR3, _LEVEL, _GOAL_BANK, _E2, _E3, _W1, _W2, _W3,
                   _KD, _STRIDE, law)


@_compiled
def _derivative_block(n, Z, params, obstacles, law):
    """The closed loop's derivative (into KD) at the lanes' stage states T, modes held."""
    _field_start(n, Z)
    _field_obstacles(n, Z, obstacles)
    if params[16] == 4.0:
        _field_direct_k4(n, Z, params)  # the common k: no selects between the roots
    else:
        _field_direct(n, Z, params, params[16])
    need = 0.0
    for v in range(n):
        need += Z[_LOG + v]
    if need != 0.0:
        _field_log(n, Z, params)
    _law_block(n, Z, params, law)


@_compiled
def _stage(n, Z, weight, c):
    """``ACC += weight KD`` and the next stage ``T = S + c KD``."""
    for j in range(6):
        o = j * _STRIDE
        for v in range(n):
            kd = Z[_KD + o + v]
            Z[_ACC + o + v] = Z[_ACC + o + v] + weight * kd
            Z[_T + o + v] = Z[_S + o + v] + c * kd


@_compiled
def _rk4_block(n, dt, Z, params, obstacles, law):
    """One held-mode RK4 step of every lane into OUT (K1 holds the derivative at S) and the
    derivative KD at its end, by the operations of :func:`dipolarnav.engines._kernel.rk4_step`."""
    h = 0.5 * dt
    for j in range(6):
        o = j * _STRIDE
        for v in range(n):
            k1 = Z[_K1 + o + v]
            Z[_ACC + o + v] = k1
            Z[_T + o + v] = Z[_S + o + v] + h * k1
    for v in range(n):
        Z[_FLAG + v] = 0.0
    _derivative_block(n, Z, params, obstacles, law)
    _stage(n, Z, 2.0, h)
    _derivative_block(n, Z, params, obstacles, law)
    _stage(n, Z, 2.0, dt)
    _derivative_block(n, Z, params, obstacles, law)
    c = dt / 6.0
    for j in range(6):
        o = j * _STRIDE
        for v in range(n):
            out = Z[_S + o + v] + c * (Z[_ACC + o + v] + Z[_KD + o + v])
            Z[_OUT + o + v] = out
            Z[_T + o + v] = out
    _derivative_block(n, Z, params, obstacles, law)


@_compiled
def _end_block(n, Z, guard, params, obstacles):
    """Per lane at the step's end: clearance, distance to the goal, step length, body rates,
    and whether the step is quiet (see the module's docstring)."""
    px, py, pz, ri = params[0], params[1], params[2], params[6]
    for v in range(n):
        x = Z[_OUT + v]
        y = Z[_OUT + _STRIDE + v]
        z = Z[_OUT + 2 * _STRIDE + v]
        Z[_DIST + v] = ri - math.sqrt(x * x + y * y + z * z)
        Z[_NEAREST + v] = -1.0
    for i in range(obstacles.shape[0]):
        ox = obstacles[i, 0]
        oy = obstacles[i, 1]
        oz = obstacles[i, 2]
        rr = obstacles[i, 3]
        fi = float(i)
        for v in range(n):
            ex = Z[_OUT + v] - ox
            ey = Z[_OUT + _STRIDE + v] - oy
            ez = Z[_OUT + 2 * _STRIDE + v] - oz
            d = math.sqrt(ex * ex + ey * ey + ez * ez) - rr
            closer = d < Z[_DIST + v]
            Z[_DIST + v] = d if closer else Z[_DIST + v]
            Z[_NEAREST + v] = fi if closer else Z[_NEAREST + v]
    for v in range(n):
        x = Z[_OUT + v]
        y = Z[_OUT + _STRIDE + v]
        z = Z[_OUT + 2 * _STRIDE + v]
        ex = x - px
        ey = y - py
        ez = z - pz
        Z[_GOAL + v] = math.sqrt(ex * ex + ey * ey + ez * ez)
        ex = x - Z[_S + v]
        ey = y - Z[_S + _STRIDE + v]
        ez = z - Z[_S + 2 * _STRIDE + v]
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
        Z[_LENGTH + v] = length
        s1, c1 = vsincos(Z[_OUT + 3 * _STRIDE + v])
        c2 = Z[_C2 + v]
        s2 = Z[_S2 + v]
        w1 = Z[_W1 + v]
        w2 = Z[_W2 + v]
        w3 = Z[_W3 + v]
        Z[_P + v] = w1 - s2 * w3
        Z[_Q + v] = c1 * w2 + c2 * s1 * w3
        Z[_R + v] = -s1 * w2 + c2 * c1 * w3
        hg = Z[_HG + v]
        xn = Z[_XN + v]
        sig_end = 1.0 if hg >= 0.0 else -1.0
        side_end = 1.0 if xn >= 0.0 else -1.0
        total = (x + y + z + Z[_OUT + 3 * _STRIDE + v] + Z[_OUT + 4 * _STRIDE + v]
                 + Z[_OUT + 5 * _STRIDE + v] + Z[_V + v] + Z[_U + v] + w1 + w2 + w3 + hg + xn
                 + length)
        dist0 = Z[_LDIST + v]
        goal0 = Z[_LGOAL + v]
        too_long = (length > K.GUARD_CLEARANCE * dist0) | (
            (goal0 > 0.0) & (length > K.GUARD_GOAL * goal0))
        cut = 1.0 if (guard & too_long) else 0.0
        quiet = ((Z[_FLAG + v] == 0.0) & (Z[_SLIDE + v] == 0.0) & (sig_end == Z[_HOLD + v])
                 & (side_end == Z[_SIDE + v]) & (abs(total) < math.inf) & (Z[_DIST + v] > 0.0)
                 & (cut == 0.0))
        Z[_QUIET + v] = 1.0 if quiet else 0.0


# Offsets of the lane rows and the metric rows that the vector bookkeeping uses.
_LNEAREST, _LU, _LW1, _LW2, _LW3, _LV, _LHG, _LXN = (_at(Z_LS + r) for r in (
    L_NEAREST, L_U, L_W1, L_W2, L_W3, L_V, L_HG, L_XN))
_LBP, _LBQ, _LBR, _LHLAST, _LSTEP, _K1_, _PREV = (_at(Z_LS + L_BP), _at(Z_LS + L_BQ),
                                                  _at(Z_LS + L_BR), _at(Z_LS + L_HLAST),
                                                  _at(Z_LS + L_STEP), _at(Z_K1), _at(Z_PREV))
_MO = _at(Z_M)


def _m(slot: int) -> int:
    """The offset of metric row ``slot`` (a ``dipolarnav.engines._kernel.M_*``)."""
    return _MO + slot * LANES


(_M_MIN_CLEAR, _M_MIN_TO, _M_PATH, _M_MAX_INC, _M_FLIPS, _M_SUM_R2, _M_SUM_W1, _M_SUM_W2,
 _M_SUM_W3, _M_SAMPLES, _M_PREV_U, _M_PREV_V, _M_MAX_STEP, _M_LAST_STEP, _M_LAST_CLEAR,
 _M_MAX_RATIO, _M_RATIO_STEP, _M_RATIO_CLEAR, _M_MAX_GOAL, _M_GOAL_STEP, _M_GOAL_DIST,
 _M_PEAK_U, _M_PEAK_W1, _M_PEAK_W2, _M_PEAK_W3, _M_PEAK_P, _M_PEAK_Q, _M_PEAK_R,
 _M_REACHED) = (_m(slot) for slot in (
    K.M_MIN_CLEARANCE, K.M_MIN_CLEARANCE_TO, K.M_PATH_LENGTH, K.M_MAX_V_INCREASE,
    K.M_U_SIGN_CHANGES, K.M_SUM_R2, K.M_SUM_W1_2, K.M_SUM_W2_2, K.M_SUM_W3_2, K.M_SAMPLES,
    K.M_PREV_U, K.M_PREV_V, K.M_MAX_STEP, K.M_LAST_STEP, K.M_LAST_CLEARANCE,
    K.M_MAX_STEP_RATIO, K.M_RATIO_STEP, K.M_RATIO_CLEARANCE, K.M_MAX_GOAL_RATIO,
    K.M_GOAL_RATIO_STEP, K.M_GOAL_RATIO_DISTANCE, K.M_PEAK_SPEED, K.M_PEAK_W, K.M_PEAK_W + 1,
    K.M_PEAK_W + 2, K.M_PEAK_BODY, K.M_PEAK_BODY + 1, K.M_PEAK_BODY + 2, K.M_REACHED_TIME))


#: The rows :func:`_finish_quiet_block` writes: the lane rows and metrics it updates, then
#: PREV, S and K1 (a row written there and missing here would change the loud lanes:
#: ``test_finishing_the_quiet_lanes_leaves_the_others_as_they_were`` fails).
_WRITTEN = np.array([_LSTEP, _LHLAST, _M_PATH, _M_MAX_STEP, _M_MAX_RATIO, _M_RATIO_STEP,
                     _M_RATIO_CLEAR, _M_MAX_GOAL, _M_GOAL_STEP, _M_GOAL_DIST, _M_LAST_STEP,
                     _M_LAST_CLEAR, _LDIST, _LNEAREST, _M_MIN_CLEAR, _M_MIN_TO, _LHG, _LXN,
                     _HOLD, _SIDE, _LU, _LW1, _LW2, _LW3, _LV, _LBP, _LBQ, _LBR]
                    + [base + j * _STRIDE for base in (_PREV, _S, _K1_) for j in range(6)],
                    dtype=np.int64)
assert len(_WRITTEN) == N_KEEP
_KEEP = _at(Z_KEEP)


@_compiled
def _finish_quiet_block(n, Z, dt):
    """:func:`_finish_step` for the quiet lanes, vectorised: the step is the vector step, and
    what :func:`dipolarnav.engines._kernel.run` does after a step that needed no cut, no guard and
    landed in free space. The other lanes (*loud*: on the paper's world about 1.6 steps of a
    run's 2000) are left as they were: their rows that the loops write are kept aside before
    and put back after, one lane at a time. So the loops take every lane as quiet, without a
    select or a read of the values they replace (measured: ``simulate_batch`` on one thread
    1-15% faster, median 7% over eight pairs, than with a select per row and lane; and the
    block engine compiles in 56 s of CPU instead of 63 s).
    """
    loud = False
    for v in range(n):
        loud |= Z[_QUIET + v] == 0.0
    if loud:
        for v in range(n):
            if Z[_QUIET + v] == 0.0:
                for r in range(N_KEEP):
                    Z[_KEEP + r * _STRIDE + v] = Z[_WRITTEN[r] + v]
    for v in range(n):
        length = Z[_LENGTH + v]
        dist0 = Z[_LDIST + v]
        goal0 = Z[_LGOAL + v]
        Z[_LSTEP + v] = Z[_LSTEP + v] + 1.0
        Z[_LHLAST + v] = dt
        Z[_M_PATH + v] = Z[_M_PATH + v] + length
        longer = length > Z[_M_MAX_STEP + v]
        Z[_M_MAX_STEP + v] = length if longer else Z[_M_MAX_STEP + v]
        ratio = (dist0 > 0.0) & (length > Z[_M_MAX_RATIO + v] * dist0)
        Z[_M_MAX_RATIO + v] = length / dist0 if ratio else Z[_M_MAX_RATIO + v]
        Z[_M_RATIO_STEP + v] = length if ratio else Z[_M_RATIO_STEP + v]
        Z[_M_RATIO_CLEAR + v] = dist0 if ratio else Z[_M_RATIO_CLEAR + v]
        goal = (goal0 > 0.0) & (length > Z[_M_MAX_GOAL + v] * goal0)
        Z[_M_MAX_GOAL + v] = length / goal0 if goal else Z[_M_MAX_GOAL + v]
        Z[_M_GOAL_STEP + v] = length if goal else Z[_M_GOAL_STEP + v]
        Z[_M_GOAL_DIST + v] = goal0 if goal else Z[_M_GOAL_DIST + v]
        Z[_M_LAST_STEP + v] = length
        Z[_M_LAST_CLEAR + v] = dist0
        dist = Z[_DIST + v]
        nearest = Z[_NEAREST + v]
        Z[_LDIST + v] = dist
        Z[_LNEAREST + v] = nearest
        closer = dist < Z[_M_MIN_CLEAR + v]
        Z[_M_MIN_CLEAR + v] = dist if closer else Z[_M_MIN_CLEAR + v]
        Z[_M_MIN_TO + v] = nearest if closer else Z[_M_MIN_TO + v]
        hg = Z[_HG + v]
        xn = Z[_XN + v]
        Z[_LHG + v] = hg
        Z[_LXN + v] = xn
        Z[_HOLD + v] = 1.0 if hg >= 0.0 else -1.0
        Z[_SIDE + v] = 1.0 if xn >= 0.0 else -1.0
        Z[_LU + v] = Z[_U + v]
        Z[_LW1 + v] = Z[_W1 + v]
        Z[_LW2 + v] = Z[_W2 + v]
        Z[_LW3 + v] = Z[_W3 + v]
        Z[_LV + v] = Z[_V + v]
        Z[_LBP + v] = Z[_P + v]
        Z[_LBQ + v] = Z[_Q + v]
        Z[_LBR + v] = Z[_R + v]
    for j in range(6):
        o = j * _STRIDE
        for v in range(n):
            Z[_PREV + o + v] = Z[_S + o + v]
            Z[_S + o + v] = Z[_OUT + o + v]
            Z[_K1_ + o + v] = Z[_KD + o + v]
    if loud:
        for v in range(n):
            if Z[_QUIET + v] == 0.0:
                for r in range(N_KEEP):
                    Z[_WRITTEN[r] + v] = Z[_KEEP + r * _STRIDE + v]


@_compiled
def _check_block(n, Z, params, n_steps, stall_steps, stall_every, record_every,
                 position_tolerance):
    """The check of :func:`_check_lane`, vectorised, for the lanes where it can only update
    metrics; ``SPECIAL`` marks the others (a non-finite value, a stall checkpoint, within
    the goal's tolerance, the last step, a sample to record), left to :func:`_check_lane`."""
    px, py, pz = params[0], params[1], params[2]
    every = float(stall_every)
    rec = float(record_every)
    last = float(n_steps)
    stall = stall_steps > 0
    for v in range(n):
        u = Z[_LU + v]
        w1 = Z[_LW1 + v]
        w2 = Z[_LW2 + v]
        w3 = Z[_LW3 + v]
        V = Z[_LV + v]
        step = Z[_LSTEP + v]
        ex = Z[_S + v] - px
        ey = Z[_S + _STRIDE + v] - py
        ez = Z[_S + 2 * _STRIDE + v] - pz
        goal_distance = math.sqrt(ex * ex + ey * ey + ez * ez)
        total = u + w1 + w2 + w3 + V
        checkpoint = stall & (step - every * np.floor(step / every) == 0.0)
        # A lane that has arrived and flies on (stop_at_goal off) needs the scalar check
        # at its goal no more: its arrival is taken, and its end is the last step's check.
        arriving = (goal_distance <= position_tolerance) & (Z[_M_REACHED + v] < 0.0)
        special = (~(abs(total) < math.inf) | checkpoint | arriving
                   | (step >= last) | (step - rec * np.floor(step / rec) == 0.0))
        Z[_SPECIAL + v] = 1.0 if special else 0.0
        ok = ~special
        Z[_LGOAL + v] = goal_distance if ok else Z[_LGOAL + v]
        r = Z[_LBR + v]
        Z[_M_PEAK_U + v] = max(Z[_M_PEAK_U + v], abs(u)) if ok else Z[_M_PEAK_U + v]
        Z[_M_PEAK_W1 + v] = max(Z[_M_PEAK_W1 + v], abs(w1)) if ok else Z[_M_PEAK_W1 + v]
        Z[_M_PEAK_W2 + v] = max(Z[_M_PEAK_W2 + v], abs(w2)) if ok else Z[_M_PEAK_W2 + v]
        Z[_M_PEAK_W3 + v] = max(Z[_M_PEAK_W3 + v], abs(w3)) if ok else Z[_M_PEAK_W3 + v]
        Z[_M_PEAK_P + v] = (max(Z[_M_PEAK_P + v], abs(Z[_LBP + v])) if ok
                            else Z[_M_PEAK_P + v])
        Z[_M_PEAK_Q + v] = (max(Z[_M_PEAK_Q + v], abs(Z[_LBQ + v])) if ok
                            else Z[_M_PEAK_Q + v])
        Z[_M_PEAK_R + v] = max(Z[_M_PEAK_R + v], abs(r)) if ok else Z[_M_PEAK_R + v]
        Z[_M_SAMPLES + v] = Z[_M_SAMPLES + v] + 1.0 if ok else Z[_M_SAMPLES + v]
        Z[_M_SUM_R2 + v] = Z[_M_SUM_R2 + v] + r * r if ok else Z[_M_SUM_R2 + v]
        Z[_M_SUM_W1 + v] = Z[_M_SUM_W1 + v] + w1 * w1 if ok else Z[_M_SUM_W1 + v]
        Z[_M_SUM_W2 + v] = Z[_M_SUM_W2 + v] + w2 * w2 if ok else Z[_M_SUM_W2 + v]
        Z[_M_SUM_W3 + v] = Z[_M_SUM_W3 + v] + w3 * w3 if ok else Z[_M_SUM_W3 + v]
        later = ok & (step > 0.0)
        rise = V - Z[_M_PREV_V + v]
        up = later & (rise > Z[_M_MAX_INC + v])
        Z[_M_MAX_INC + v] = rise if up else Z[_M_MAX_INC + v]
        flip = later & ((u >= 0.0) != (Z[_M_PREV_U + v] >= 0.0))
        Z[_M_FLIPS + v] = Z[_M_FLIPS + v] + 1.0 if flip else Z[_M_FLIPS + v]
        Z[_M_PREV_U + v] = u if ok else Z[_M_PREV_U + v]
        Z[_M_PREV_V + v] = V if ok else Z[_M_PREV_V + v]


@_compiled
def _sign(a):
    return 1.0 if a >= 0.0 else -1.0


@_compiled
def _move_lane(src, dst, Z2):
    """Lane ``src`` (all its rows of Z but the scratch rows of KEEP) into lane ``dst``."""
    for j in range(Z_KEEP):
        Z2[j, dst] = Z2[j, src]


@_compiled
def _set_law(ln, s, u, w1, w2, w3, V, hg, xn, k1, S, K1, LS):
    """Lane ``ln`` at state ``s`` with the law's values there (its next step holds its modes);
    the body rates as :func:`dipolarnav.engines._kernel.run` computes them."""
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
    LS[L_BP, ln], LS[L_BQ, ln], LS[L_BR, ln] = K.body_rates(s[3], s[4], w1, w2, w3)


@_compiled
def _start_lane(ln, veh, starts, params, obstacles, dt, metrics, M, S, K1, LS, s, k1, law):
    """Put run ``veh`` into lane ``ln`` at its start (as :func:`dipolarnav.engines._kernel.run` starts)."""
    for j in range(6):
        s[j] = starts[veh, j]
    K.start_metrics(s, params, obstacles, metrics[veh])
    for j in range(K.N_METRICS):
        M[j, ln] = metrics[veh, j]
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
def _end_lane(ln, status, S, LS, M, final, codes, steps, rows, metrics):
    veh = int(LS[L_VEH, ln])
    for j in range(K.N_METRICS):
        metrics[veh, j] = M[j, ln]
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
def _check_lane(ln, S, LS, n_steps, dt, position_tolerance, cos_tol, stop_at_goal,
                stall_steps, stall_tolerance, stall_checks, stall_every, record_every, params,
                obstacles, M, ring, states, commands, samples, s):
    """The check at the top of :func:`dipolarnav.engines._kernel.run`'s loop for lane ``ln``'s state:
    metrics, stall test, goal, time-out, recording. Returns the status."""
    veh = int(LS[L_VEH, ln])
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
        M[K.M_PEAK_SPEED, ln] = max(M[K.M_PEAK_SPEED, ln], abs(u))
        M[K.M_PEAK_W, ln] = max(M[K.M_PEAK_W, ln], abs(w1))
        M[K.M_PEAK_W + 1, ln] = max(M[K.M_PEAK_W + 1, ln], abs(w2))
        M[K.M_PEAK_W + 2, ln] = max(M[K.M_PEAK_W + 2, ln], abs(w3))
        M[K.M_PEAK_BODY, ln] = max(M[K.M_PEAK_BODY, ln], abs(LS[L_BP, ln]))
        M[K.M_PEAK_BODY + 1, ln] = max(M[K.M_PEAK_BODY + 1, ln], abs(LS[L_BQ, ln]))
        M[K.M_PEAK_BODY + 2, ln] = max(M[K.M_PEAK_BODY + 2, ln], abs(r))
        M[K.M_SAMPLES, ln] += 1.0
        M[K.M_SUM_R2, ln] += r * r
        M[K.M_SUM_W1_2, ln] += w1 * w1
        M[K.M_SUM_W2_2, ln] += w2 * w2
        M[K.M_SUM_W3_2, ln] += w3 * w3
        if step > 0:
            if V - M[K.M_PREV_V, ln] > M[K.M_MAX_V_INCREASE, ln]:
                M[K.M_MAX_V_INCREASE, ln] = V - M[K.M_PREV_V, ln]
            if (u >= 0.0) != (M[K.M_PREV_U, ln] >= 0.0):
                M[K.M_U_SIGN_CHANGES, ln] += 1.0
        M[K.M_PREV_U, ln] = u
        M[K.M_PREV_V, ln] = V
        goal_distance = K.distance_to_goal(S[0, ln], S[1, ln], S[2, ln], params)
        LS[L_GOAL, ln] = goal_distance
        if stall_steps > 0 and step % stall_every == 0 and M[K.M_REACHED_TIME, ln] < 0.0:
            c = step // stall_every
            logit = K.potential_logit(S[0, ln], S[1, ln], S[2, ln], params, obstacles)
            slot = c % (stall_checks + 1)
            path = M[K.M_PATH_LENGTH, ln]
            sliding_time = M[K.M_SLIDING_TIME, ln]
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
                    if K.made_no_progress(gained, travelled, slid,
                                          stall_checks * stall_every * dt):
                        status = K.NO_PROGRESS
                        M[K.M_WINDOW_PROGRESS, ln] = gained
                        M[K.M_WINDOW_PATH, ln] = travelled
                        M[K.M_WINDOW_SLIDING, ln] = slid
        inside = False
        if goal_distance <= position_tolerance:
            if K.heading_alignment(S[4, ln], S[5, ln], params) >= cos_tol:
                inside = True
                if M[K.M_REACHED_TIME, ln] < 0.0:
                    M[K.M_REACHED_TIME, ln] = step * dt
                    for j in range(3):
                        M[K.M_ARRIVAL_ATTITUDE + j, ln] = S[3 + j, ln]
                if stop_at_goal:
                    status = K.REACHED
        if status == K.RUNNING and step >= n_steps:
            status = K.arrival_status(M[K.M_REACHED_TIME, ln], inside)
    if status != K.RUNNING or step % record_every == 0:
        _record_lane(ln, S, LS, s, u, w1, w2, w3, V, states, commands, samples)
    return status


@_compiled
def _finish_step(ln, dt, max_halvings, params, obstacles, S, K1, PREV, LS, M, states, commands,
                 samples, s, nxt, k1, k2, k3, k4, tmp, mid, kmid, prev, cur, trial, k1s, stats,
                 slide, law):
    """The rest of :func:`dipolarnav.engines._kernel.run`'s loop for lane ``ln`` whose vector step was
    not quiet: the kernel's own step from the state at its start, and the checks of where it
    lands (:func:`_finish_quiet_block` is the same for the quiet lanes). Returns the status."""
    was_sliding = LS[L_SLIDE, ln]
    dist = LS[L_DIST, ln]
    goal_distance = LS[L_GOAL, ln]
    for j in range(6):
        s[j] = S[j, ln]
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
    M[K.M_EVENTS, ln] += ev
    floor = cut and stats[12] != 0.0
    step = int(LS[L_STEP, ln])
    if not floor:
        if LS[L_SLIDE, ln] != 0.0 or was_sliding != 0.0:
            M[K.M_SLIDING_TIME, ln] += dt
        step += 1
    LS[L_STEP, ln] = step
    if cut:
        M[K.M_PATH_LENGTH, ln] += stats[0]
        if stats[1] > M[K.M_MAX_STEP, ln]:
            M[K.M_MAX_STEP, ln] = stats[1]
        if stats[2] > M[K.M_MAX_STEP_RATIO, ln]:
            M[K.M_MAX_STEP_RATIO, ln] = stats[2]
            M[K.M_RATIO_STEP, ln] = stats[3]
            M[K.M_RATIO_CLEARANCE, ln] = stats[4]
        if stats[5] > M[K.M_MAX_GOAL_RATIO, ln]:
            M[K.M_MAX_GOAL_RATIO, ln] = stats[5]
            M[K.M_GOAL_RATIO_STEP, ln] = stats[6]
            M[K.M_GOAL_RATIO_DISTANCE, ln] = stats[7]
        if stats[8] < M[K.M_MIN_CLEARANCE, ln]:
            M[K.M_MIN_CLEARANCE, ln] = stats[8]
            M[K.M_MIN_CLEARANCE_TO, ln] = int(stats[9])
        M[K.M_REFINED_STEPS, ln] += 1.0
        if stats[10] < M[K.M_MIN_SUBSTEP, ln]:
            M[K.M_MIN_SUBSTEP, ln] = stats[10]
        LS[L_HLAST, ln] = stats[11]
    else:
        LS[L_HLAST, ln] = dt
    if not cut and math.isfinite(length):
        M[K.M_PATH_LENGTH, ln] += length
        if length > M[K.M_MAX_STEP, ln]:
            M[K.M_MAX_STEP, ln] = length
        if dist > 0.0 and length > M[K.M_MAX_STEP_RATIO, ln] * dist:
            M[K.M_MAX_STEP_RATIO, ln] = length / dist
            M[K.M_RATIO_STEP, ln] = length
            M[K.M_RATIO_CLEARANCE, ln] = dist
        if goal_distance > 0.0 and length > M[K.M_MAX_GOAL_RATIO, ln] * goal_distance:
            M[K.M_MAX_GOAL_RATIO, ln] = length / goal_distance
            M[K.M_GOAL_RATIO_STEP, ln] = length
            M[K.M_GOAL_RATIO_DISTANCE, ln] = goal_distance
    M[K.M_LAST_STEP, ln] = length
    M[K.M_LAST_CLEARANCE, ln] = dist
    for j in range(6):
        if not cut:
            prev[j] = s[j]  # else refined_step has set prev: where its last sub-step started
        PREV[j, ln] = prev[j]
        s[j] = nxt[j]
    dist, nearest = K.clearance(s[0], s[1], s[2], params, obstacles)
    if dist < M[K.M_MIN_CLEARANCE, ln]:
        M[K.M_MIN_CLEARANCE, ln] = dist
        M[K.M_MIN_CLEARANCE_TO, ln] = nearest
    status = K.RUNNING
    if not (math.isfinite(s[0]) and math.isfinite(s[1]) and math.isfinite(s[2])
            and math.isfinite(s[3]) and math.isfinite(s[4]) and math.isfinite(s[5])):
        status = K.DIVERGED
        code, d2, n2, length = K._stage_exit(prev, LS[L_HLAST, ln], params, obstacles, k1, k2,
                                             tmp, law)
        M[K.M_LAST_STEP, ln] = length
        if length > M[K.M_MAX_STEP, ln]:
            M[K.M_MAX_STEP, ln] = length
        if code != K.DIVERGED:
            status = code
            nearest = n2
            M[K.M_MIN_CLEARANCE_TO, ln] = n2
            if d2 < M[K.M_MIN_CLEARANCE, ln]:
                M[K.M_MIN_CLEARANCE, ln] = d2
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
    else:
        _set_law(ln, s, u, w1, w2, w3, V, hg, xn, k1, S, K1, LS)
    return status


@_allocating
def run_block(first, last, starts, dt, n_steps, position_tolerance, heading_tolerance,
              stop_at_goal, stall_steps, stall_tolerance, max_halvings, params, obstacles,
              record_every, final, codes, steps, rows, metrics, ring, states, commands, samples,
              law):
    """Integrate runs ``first .. last - 1`` (rows of ``starts``) in :data:`LANES` lanes,
    each as :func:`dipolarnav.engines._kernel.run` with ``locate`` true would from its start to its
    end; outputs by run: ``final`` state, status ``codes``, ``steps``, recorded ``rows``, and
    ``metrics``, ``ring``, ``states``, ``commands``, ``samples`` as that function fills them.
    Returns the number of vehicle-steps redone by the kernel."""
    Z = np.zeros(N_Z * LANES)
    scratch = np.empty((13, 6))
    stats = np.zeros(13)
    slide = np.zeros(1)
    return _run_lanes(first, last, starts, dt, n_steps, position_tolerance, heading_tolerance,
                      stop_at_goal, stall_steps, stall_tolerance, max_halvings, params, obstacles,
                      record_every, final, codes, steps, rows, metrics, ring, states, commands,
                      samples, law, Z, Z.reshape((N_Z, LANES)), scratch, stats, slide)


@_compiled
def _lay_constants(Z, params):
    """The scenario's attitude gains and bounds and the field's constants into their rows of
    every lane (its obstacles were grown by the vehicle's radius when packed)."""
    for v in range(LANES):
        lay_gains(Z, v, params, _KP1, _KP2, _KP3, _MR1, _MR2, _MR3, _LEVEL, _GOAL_BANK)
        lay_field(Z, v, params, -0.0, _F)


@_compiled
def _run_lanes(first, last, starts, dt, n_steps, position_tolerance, heading_tolerance,
               stop_at_goal, stall_steps, stall_tolerance, max_halvings, params, obstacles, record_every,
               final, codes, steps, rows, metrics, ring, states, commands, samples, law, Z, Z2,
               scratch, stats, slide):
    """:func:`run_block`'s loop, given its buffers (``Z`` and its 2-d view ``Z2``): compiled
    without Numba's reference counting, so that passing arrays costs nothing."""
    S = Z2[Z_S:Z_S + 6]
    K1 = Z2[Z_K1:Z_K1 + 6]
    PREV = Z2[Z_PREV:Z_PREV + 6]
    E = Z2[Z_E:Z_E + N_END]
    LS = Z2[Z_LS:Z_LS + N_LANE]
    M = Z2[Z_M:Z_M + K.N_METRICS]
    s, nxt, k1, k2, k3, k4 = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4], scratch[5]
    tmp, mid, kmid, prev, cur, trial = (scratch[6], scratch[7], scratch[8], scratch[9],
                                        scratch[10], scratch[11])
    k1s = scratch[12]
    _lay_constants(Z, params)
    cos_tol = math.cos(heading_tolerance) if heading_tolerance >= 0.0 else -2.0
    stall_checks, stall_every = K.stall_checkpoints(stall_steps)
    guard = max_halvings > 0
    redone = 0
    nxt_run = first
    n = 0
    while n < LANES and nxt_run < last:
        _start_lane(n, nxt_run, starts, params, obstacles, dt, metrics, M, S, K1, LS, s, k1, law)
        nxt_run += 1
        n += 1
    while n > 0:
        # The check of every lane's current state: vectorised where it only updates metrics,
        # else the scalar check. A lane whose run ends takes the next run (checked in turn),
        # or the last lane's.
        _check_block(n, Z, params, n_steps, stall_steps, stall_every, record_every,
                     position_tolerance)
        lane = 0
        while lane < n:
            status = K.RUNNING
            if E[E_SPECIAL, lane] != 0.0:
                status = _check_lane(lane, S, LS, n_steps, dt, position_tolerance, cos_tol,
                                     stop_at_goal, stall_steps, stall_tolerance, stall_checks, stall_every,
                                     record_every, params, obstacles, M, ring, states,
                                     commands, samples, s)
            if status == K.RUNNING:
                lane += 1
                continue
            _end_lane(lane, status, S, LS, M, final, codes, steps, rows, metrics)
            if nxt_run < last:
                _start_lane(lane, nxt_run, starts, params, obstacles, dt, metrics, M, S, K1,
                            LS, s, k1, law)
                nxt_run += 1
                E[E_SPECIAL, lane] = 1.0  # a run's first check records its start
            else:
                n -= 1
                if lane < n:
                    _move_lane(n, lane, Z2)
        if n == 0:
            break
        # One held-mode RK4 step of every lane; the quiet ones taken (vectorised), the
        # others redone by the kernel.
        _rk4_block(n, dt, Z, params, obstacles, law)
        _end_block(n, Z, guard, params, obstacles)
        _finish_quiet_block(n, Z, dt)
        ended = 0
        for lane in range(n):
            if E[E_QUIET, lane] != 0.0:
                continue
            redone += 1
            status = _finish_step(lane, dt, max_halvings, params, obstacles, S, K1, PREV, LS, M,
                                  states, commands, samples, s, nxt, k1, k2, k3, k4, tmp, mid,
                                  kmid, prev, cur, trial, k1s, stats, slide, law)
            if status != K.RUNNING:
                _end_lane(lane, status, S, LS, M, final, codes, steps, rows, metrics)
                LS[L_VEH, lane] = -1.0
                ended += 1
        if ended:
            # Ended lanes take the next runs, or are filled from the end.
            lane = 0
            while lane < n:
                if LS[L_VEH, lane] >= 0.0:
                    lane += 1
                elif nxt_run < last:
                    _start_lane(lane, nxt_run, starts, params, obstacles, dt, metrics, M, S,
                                K1, LS, s, k1, law)
                    nxt_run += 1
                    lane += 1
                else:
                    n -= 1
                    if lane < n:
                        _move_lane(n, lane, Z2)
    return redone


# --- Python side -----------------------------------------------------------------------------

#: ``simulate_batch(engine="auto")`` takes the block engine from this many runs on. Measured
#: on the paper's world, one thread: 0.8x the per-run path's speed for 1 run, 1.0x for 2,
#: 2.3x for 4, 3.0x for 8, 3.4x for 32.
BLOCK_MIN_RUNS = 4

#: Blocks' worth of runs per chunk of a one-thread batch (see :func:`simulate_block`).
CHUNK_BLOCKS = 16

_block_ready: set[tuple] = set()
_block_lock = threading.Lock()


def unsupported(scenario: Scenario, locate: bool) -> str | None:
    """Why the block engine cannot run ``scenario`` (``None``: it can)."""
    if not locate:
        return "locate_switches=False (the block engine is the default integrator's)"
    if law_code(scenario.law) not in VECTOR_LAWS:
        return f"the law {scenario.law!r} (it has the paper's and settling_bank)"
    if float(scenario.resolved_k) not in VECTOR_K:
        return (f"k = {scenario.resolved_k:g} (it has k = 1, 2, 4, 8, whose roots are square "
                f"roots)")
    return None


class _Batch:
    """The packed world, the per-run outputs and the loop's settings of one block batch."""

    def __init__(self, scenario: Scenario, starts: np.ndarray, record_every: int | None,
                 refine: bool, packed: tuple[np.ndarray, np.ndarray] | None = None):
        template = _Loop(scenario, record_every, True, packed, refine=refine)
        self.template = template
        self.scenario = scenario
        self.starts = np.ascontiguousarray(starts, dtype=float)
        n = len(self.starts)
        rows = template.states.shape[0]
        self.final = np.empty((n, 6))
        self.codes = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.rows = np.zeros(n, dtype=np.int64)
        self.metrics = np.zeros((n, K.N_METRICS))
        self.ring = np.empty((n, 4, template.ring.shape[1]))
        self.states = np.empty((n, rows, 6))
        self.commands = np.empty((n, rows, 4))
        self.samples = np.empty((n, rows, 4))
        self.redone: list[int] = []  # vehicle-steps redone by the kernel, per chunk

    def run(self, first: int, last: int) -> None:
        """Integrate runs ``first .. last - 1`` (releases the GIL)."""
        t = self.template
        sc = self.scenario
        redone = run_block(
            first, last, self.starts, t.dt, t.n_steps, sc.position_tolerance, t.heading_tol,
            sc.stop_at_goal, t.stall_steps, sc.stall_tolerance, t.max_halvings, t.params, t.obstacles,
            t.record_every, self.final, self.codes, self.steps, self.rows, self.metrics,
            self.ring, self.states, self.commands, self.samples, t.law)
        self.redone.append(redone)  # atomic under the GIL, from any thread

    def trajectory(self, i: int, scenario: Scenario, wall: float) -> Trajectory:
        """Run ``i`` as :class:`Trajectory` (what :meth:`_Loop.trajectory` makes of a run)."""
        t = self.template
        loop = object.__new__(_Loop)
        loop.scenario = scenario
        loop.max_halvings = t.max_halvings
        loop.dt = t.dt
        loop.n_steps = t.n_steps
        loop.record_every = t.record_every
        loop.states = self.states[i]
        loop.commands = self.commands[i]
        loop.samples = self.samples[i]
        loop.metrics = self.metrics[i]
        loop.state = self.final[i]
        loop.code = int(self.codes[i])
        loop.steps = int(self.steps[i])
        loop.rows = int(self.rows[i])
        loop.wall = wall
        return loop.trajectory()


def compile_block(scenario: Scenario, *, notice: bool = True) -> bool:
    """Compile the block engine for ``scenario``'s law variant, or load it from Numba's cache
    (once per process and variant, as :func:`~dipolarnav.engines._simulate.compile_kernel`).
    Returns True if this call compiled something."""
    with _block_lock:
        tag = kernel_tag(scenario)
        if tag in _block_ready:
            return False
        listener = _CompileNotice(sys.stderr if notice else None)
        with compile_lock(f"block-{len(tag)}"), event.install_listener("numba:compile", listener):
            one = scenario.replace(duration=scenario.time_step)
            _Batch(one, one.start.state[None, :], None, True).run(0, 1)
        _block_ready.add(tag)
        return listener.compiled


def simulate_block(scenario: Scenario, runs: list[Scenario], record_every: int | None,
                   refine: bool, workers: int, progress=None,
                   packed: tuple[np.ndarray, np.ndarray] | None = None) -> list[Trajectory]:
    """The runs of one world (``runs``: ``scenario`` with each start) by the block engine.

    ``workers`` threads take chunks of the runs in turn; ``progress(k)`` is called with the
    number of runs done after each chunk. Each run's ``wall_time`` is its chunk's wall time
    shared equally among the chunk's runs. A thread makes its chunk's trajectories (Python,
    holding the GIL) while the others' chunks run (compiled, without it): made after all
    the chunks, they were a third of a two-thread batch's time.
    """
    n = len(runs)
    if n == 0:
        return []
    starts = np.array([run.start.state for run in runs], dtype=float).reshape(-1, 6)
    batch = _Batch(scenario, starts, record_every, refine, packed)
    # With threads, chunks of one block, taken in turn: a thread on a core that runs slower
    # (busy with other work) takes fewer, and the threads finish together (two threads on
    # the paper's world, 1000 runs: 237 ms median against 259 with chunks of 125 runs, in
    # alternation). A block's lanes are not refilled then, so runs of very unequal lengths
    # leave lanes idle; in one world the paper's runs end within 10% of each other. One
    # thread: chunks of CHUNK_BLOCKS blocks, whose lanes take the chunk's next runs as runs
    # end; the progress bar moves at each.
    chunk = LANES if workers > 1 else CHUNK_BLOCKS * LANES
    bounds = [(lo, min(lo + chunk, n)) for lo in range(0, n, chunk)]
    results: list[Trajectory | None] = [None] * n
    done = [0]
    lock = threading.Lock()

    def run_chunk(c: int) -> None:
        lo, hi = bounds[c]
        wall = time.perf_counter()
        batch.run(lo, hi)
        share = (time.perf_counter() - wall) / (hi - lo)
        for i in range(lo, hi):
            results[i] = batch.trajectory(i, runs[i], share)
        if progress is not None:
            with lock:
                done[0] += hi - lo
                progress(done[0])

    take_in_turn(len(bounds), run_chunk, workers)
    return results
