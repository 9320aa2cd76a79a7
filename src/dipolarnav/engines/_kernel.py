"""The closed loop's hot path: field gradient, law, model, RK4 step, checks, recording.

Plain scalar loops over float arrays, compiled to machine code by Numba (``njit``, cached on
disk after the first use). The vectorised NumPy definitions in :mod:`dipolarnav.model._field`,
:mod:`dipolarnav.laws._controller` (with the laws' references in :mod:`dipolarnav.laws`) and
:mod:`dipolarnav.kinematics` are the readable reference;
the tests hold this kernel against them. Each function's plain Python source stays
available as ``function.py_func``.

Layout of the packed inputs (see :func:`pack`):

``params`` (float64, length ``N_PARAMS``)
    goal position (3), goal heading ``n`` (3), ``(R - r)``, ``k``, ``eps``, ``k_u``, ``k_z``,
    ``k_phi`` (3), ``1e300**(1/k)`` (the largest ``gamma`` whose ``gamma**k`` is computed
    directly), the sliding gain (rate [1/s] at which a sliding state is pulled back onto
    ``h . grad V = 0``), ``k`` if it is an integer in ``[1, 32]`` else 0, the weight ``w`` of the
    dipole in ``H = eps + w (n . (p - p_d))^2`` (1; 0 with ``eps = 1`` for the classic field);
    then the control law's slots: its code, the speed bound, the three rate bounds, the goal's
    bank, the levelling angle, the linear speed gain and the approach rate (the bound on
    ``|u| / |p - p_d|``) (:mod:`dipolarnav.laws._layout`).
``obstacles`` (float64, shape ``(m, 4)``)
    centre (3) and grown radius ``r + r_i``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import allocating as _allocating
from .._jit import compiled as _compiled
from .._jit import inlined as _inlined
from ..laws._dispatch import attitude_rates
from ..laws._layout import N_PARAMS
from ..laws._speed import speed_bound
from ..model._vector_math import vfrexp, vsincos

# Status codes shared with dipolarnav.engines._simulate.Status.
RUNNING = 0
REACHED = 1
COLLIDED = 2
LEFT_WORKSPACE = 3
STALLED = 4
DIVERGED = 5
TIMEOUT = 6
STEP_LIMIT = 7  # the guard's floor was reached and the sub-step was still too long
NO_PROGRESS = 8  # stalled (dipolarnav.engines._simulate.Status.STALLED): circling, not closing in
LEFT_GOAL = 9  # flew on after arriving (stop_at_goal off) and was outside the tolerance at the end

# Metric slots written by run().
M_MIN_CLEARANCE = 0
M_MIN_CLEARANCE_TO = 1  # obstacle index, or -1 for the boundary
M_PATH_LENGTH = 2
M_MAX_V_INCREASE = 3
M_U_SIGN_CHANGES = 4
M_SUM_R2 = 5
M_SUM_W1_2 = 6
M_SUM_W2_2 = 7
M_SUM_W3_2 = 8
M_SAMPLES = 9
M_REACHED_TIME = 10
M_EVENTS = 11  # switching events located
M_PREV_U = 12  # carried between chunks
M_PREV_V = 13
M_SLIDING = 14  # sliding flag, carried between chunks
M_SLIDING_TIME = 15
M_MAX_STEP = 16  # longest step-to-step displacement
M_LAST_STEP = 17  # length of the last step taken
M_LAST_CLEARANCE = 18  # clearance before the last step
M_MAX_STEP_RATIO = 19  # largest (step length / clearance the step started from)
M_RATIO_STEP = 20  # that step's length
M_RATIO_CLEARANCE = 21  # and the clearance it started from
M_MAX_GOAL_RATIO = 22  # largest (step length / distance to the goal the step started from)
M_GOAL_RATIO_STEP = 23  # that step's length
M_GOAL_RATIO_DISTANCE = 24  # and the distance it started from
M_REFINED_STEPS = 25  # steps retaken as shorter sub-steps (guarded stepping)
M_MIN_SUBSTEP = 26  # shortest sub-step taken, seconds
M_WINDOW_PROGRESS = 27  # NO_PROGRESS: the distance to the goal gained over the stall window
M_WINDOW_PATH = 28  # the path travelled over it
M_WINDOW_SLIDING = 29  # and the time slid in it
M_PEAK_SPEED = 30  # largest |u| at the sampled states
M_PEAK_W = 31  # 3 slots: largest |w1|, |w2|, |w3|
M_PEAK_BODY = 34  # 3 slots: largest |p|, |q|, |r|
M_ARRIVAL_ATTITUDE = 37  # 3 slots: the attitude at the first arrival (set with M_REACHED_TIME)
N_METRICS = 40

#: Guarded stepping: a step (or sub-step) is retaken as two halves when it would move further
#: than this fraction of its starting clearance, or of its starting distance to the goal (the
#: trust checks fail at 1 and 1/2), down to ``dt / 2**max_halvings``.
GUARD_CLEARANCE = 0.5
GUARD_GOAL = 0.25

#: No progress (status NO_PROGRESS): over the stall window, the distance to the goal fell by at
#: most this fraction of the path travelled in it, while the law slid for at least
#: ``NO_PROGRESS_SLIDING`` of the window. An orbit about a spurious minimum, where the logit
#: of V still creeps down, so that the stall test on it does not fire. Reached runs of the
#: benchmark sweeps gain at least 0.24 of their path in every window, and barely slide.
NO_PROGRESS_FRACTION = 0.01
NO_PROGRESS_SLIDING = 0.5

_LN2 = math.log(2.0)
_RESCALE = 1e100
_BIG = 1e300
_TINY = 1e-300


def pack(goal_position, normal, inner_radius, k, eps, k_u, k_z, k_phi, centers, grown_radii,
         sliding_gain=0.0, dipole=1.0, *, law=0, max_speed=math.inf, max_rates=math.inf,
         goal_bank=0.0, level_angle=0.1, k_l=0.0, approach_rate=math.inf):
    """Pack the closed loop's constants into the kernel's flat arrays (layout:
    :mod:`dipolarnav.laws._layout`; ``law`` is a code of :data:`dipolarnav.laws.LAWS`)."""
    params = np.empty(N_PARAMS)
    params[0:3] = goal_position
    params[3:6] = normal
    params[6] = inner_radius
    params[7] = k
    params[8] = eps
    params[9] = k_u
    params[10] = k_z
    params[11:14] = k_phi
    # 1e300**(1/k), without overflowing for small k.
    params[14] = 10.0 ** (300.0 / k) if 300.0 / k < 308.0 else math.inf
    params[15] = sliding_gain
    # k as a small integer (powers by multiplication, roots by square roots), else 0.
    params[16] = float(k) if float(k).is_integer() and 1 <= k <= 32 else 0.0
    params[17] = dipole
    params[18] = law
    params[19] = max_speed
    params[20:23] = max_rates
    params[23] = goal_bank
    params[24] = level_angle
    params[25] = k_l
    params[26] = approach_rate
    obstacles = np.empty((len(grown_radii), 4))
    if len(grown_radii):
        obstacles[:, :3] = centers
        obstacles[:, 3] = grown_radii
    return params, obstacles


@_compiled
def _power(x, k, ik):
    """``x**k``; by multiplications when ``k`` is a small integer (``ik = k``, else 0)."""
    if ik == 4.0:
        x2 = x * x
        return x2 * x2
    if ik > 0.0:
        p = x
        for _ in range(int(ik) - 1):
            p *= x
        return p
    return x**k


@_compiled
def _root(x, k, ik):
    """``x**(1/k)``; by square roots when ``k`` is 1, 2, 4 or 8 (``ik = k``)."""
    if ik == 4.0:
        return math.sqrt(math.sqrt(x))
    if ik == 2.0:
        return math.sqrt(x)
    if ik == 1.0:
        return x
    if ik == 8.0:
        return math.sqrt(math.sqrt(math.sqrt(x)))
    return x ** (1.0 / k)


#: The smallest normal double.
NORMAL_MIN = 2.2250738585072014e-308


@_inlined
def made_no_progress(gained, travelled, slid, window):
    """The no-progress test (status ``NO_PROGRESS``) of one stall window of ``window``
    seconds: the distance to the goal fell by at most :data:`NO_PROGRESS_FRACTION` of the
    path ``travelled`` in it (``gained``), while the law slid for at least
    :data:`NO_PROGRESS_SLIDING` of the window (``slid`` seconds). One function for the
    per-run kernel and the block engine, tested at its boundaries."""
    return gained <= NO_PROGRESS_FRACTION * travelled and slid >= NO_PROGRESS_SLIDING * window


@_inlined
def distance_to_goal(x, y, z, params):
    """:math:`|p - p_d|`: the distance to the goal that the arrival test, the stall window and
    the guard take. One function for the per-run kernel and the block engine."""
    ex = x - params[0]
    ey = y - params[1]
    ez = z - params[2]
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@_inlined
def heading_alignment(a2, a3, params):
    r""":math:`h \cdot n`: the cosine of the angle between the heading at elevation ``a2`` and
    azimuth ``a3`` and the goal's heading ``n``, which the arrival test holds against
    ``cos(heading_tolerance)``. One function for the per-run kernel and the block engine."""
    c2 = math.cos(a2)
    return math.cos(a3) * c2 * params[3] + math.sin(a3) * c2 * params[4] - math.sin(a2) * params[5]


@_inlined
def times_factor(G, G_exp, g):
    """``(G, G_exp, odd)``: the running product ``G * 2**G_exp`` times the factor ``g``, kept
    within ``[1 / _RESCALE, _RESCALE]`` by ``frexp`` as :func:`potential_gradient` keeps it,
    without branches (the ``frexp`` from the bits, for the vectorised loops); ``odd`` when
    ``g <= 0`` or the product is not a positive normal number (that ``frexp`` is then not
    ``math.frexp``: such a lane is taken again by the per-vehicle code)."""
    P = G * g
    aP = abs(P)
    odd = (g <= 0.0) | (aP < NORMAL_MIN) | (aP == math.inf) | (P != P)
    out = (P > _RESCALE) | (P < 1.0 / _RESCALE)
    mant, e = vfrexp(P)
    return (mant if out else P), (G_exp + e if out else G_exp), odd


#: Values of ``k`` whose root is taken by square roots (:func:`_root`): the vector paths'
#: (the block batch engine, the fleet's lane blocks).
VECTOR_K = (1.0, 2.0, 4.0, 8.0)


@_inlined
def power_k(x, ik):
    """``x**k`` by the operations of :func:`_power` for ``k = ik`` in :data:`VECTOR_K`,
    without branches on ``x`` (for vectorised loops)."""
    p = x
    if ik == 2.0:
        p = x * x
    if ik == 4.0:
        x2 = x * x
        p = x2 * x2
    if ik == 8.0:
        p = x * x * x * x * x * x * x * x
    return p


@_inlined
def root_k(D, ik):
    """``D**(1/k)`` by the square roots of :func:`_root` for ``k = ik`` in :data:`VECTOR_K`."""
    r = D
    if ik == 2.0:
        r = math.sqrt(D)
    if ik == 4.0:
        r = math.sqrt(math.sqrt(D))
    if ik == 8.0:
        r = math.sqrt(math.sqrt(math.sqrt(D)))
    return r


@_compiled
def potential_gradient(x, y, z, params, obstacles):
    """``(V, dV/dx, dV/dy, dV/dz)`` at one point, one pass over the obstacles."""
    return _gradient(x, y, z, params, obstacles)


@_inlined
def goal_terms(dx, dy, dz, nx, ny, nz, eps, w):
    """``(xn, H, f)`` of the dipole at ``p - p_d = (dx, dy, dz)``: ``xn = n . (p - p_d)``,
    ``H = eps + w xn^2``, and ``f`` with ``f n`` the dipole's term of ``S = grad B / B``.
    One definition for the scalar fields and the lane blocks (the block engine's, the
    fleet's): the same operations, so the same bits."""
    xn = nx * dx + ny * dy + nz * dz
    H = eps + w * xn * xn
    return xn, H, 2.0 * w * xn / H


@_inlined
def heading_vector(c2, s2, c3, s3):
    r"""The heading :math:`h = (c_3 c_2,\; s_3 c_2,\; -s_2)` from the sines and cosines of the
    elevation and azimuth: the model's velocity is :math:`u h`, and :math:`h \cdot \nabla V`
    the law's switching function. One definition for every engine (the per-run kernel, the
    block engine's lanes, the fleet's): the same products, so the same bits."""
    return c3 * c2, s3 * c2, -s2


@_inlined
def obstacle_term(ex, ey, ez, rr, G, G_exp, sx, sy, sz):
    """One obstacle in the lane blocks' field: its factor ``g = |e|^2 - rr^2`` (``e`` the
    point's offset from the centre, ``rr`` the grown radius) into the running product
    (:func:`times_factor`) and its term ``2 e / g`` of ``S = grad B / B``:
    ``(G, G_exp, odd, sx, sy, sz)``. The per-point loop of :func:`static_terms` takes the
    same operations (its renormalisation a branch: the same bits for a positive normal
    product)."""
    g = ex * ex + ey * ey + ez * ez - rr * rr
    G, G_exp, odd = times_factor(G, G_exp, g)
    f = 2.0 / g
    return G, G_exp, odd, sx + f * ex, sy + f * ey, sz + f * ez


@_inlined
def boundary_term(x, y, z, ri, sx, sy, sz):
    r"""The boundary's factor :math:`\beta_0 = (R - r)^2 - |p|^2` (``ri = R - r``) and ``S``
    with its term ``-2 p / beta_0``: ``(b0, sx, sy, sz)``."""
    b0 = ri * ri - (x * x + y * y + z * z)
    f = 2.0 / b0
    return b0, sx - f * x, sy - f * y, sz - f * z


@_inlined
def gradient_of(scale, ax, ay, az, c, sx, sy, sz):
    r""":math:`\nabla V = \text{scale}\,(\nabla A - (A / k) S)` from the field's ``scale``
    (:func:`field_value`), :math:`\nabla A = (a_x, a_y, a_z)` (``2 (p - p_d)``, plus a fleet
    vehicle's term), ``c = A / k`` and ``S = grad B / B``."""
    return scale * (ax - c * sx), scale * (ay - c * sy), scale * (az - c * sz)


@_inlined
def goal_at(x, y, z, params):
    """``(dx, dy, dz, nx, ny, nz, gamma, xn, H, f)`` at ``(x, y, z)``: the offset from the
    goal, the dipole's axis ``n``, ``gamma = |p - p_d|^2`` and :func:`goal_terms`, from the
    packed parameters. The one reading of the goal's slots for :func:`static_terms` and
    :func:`curvature_along` (which leaves ``f``)."""
    dx = x - params[0]
    dy = y - params[1]
    dz = z - params[2]
    nx = params[3]
    ny = params[4]
    nz = params[5]
    gamma = dx * dx + dy * dy + dz * dz
    xn, H, f = goal_terms(dx, dy, dz, nx, ny, nz, params[8], params[17])
    return dx, dy, dz, nx, ny, nz, gamma, xn, H, f


@_inlined
def static_terms(x, y, z, params, obstacles, grow):
    """What the field at one point takes from its goal, the obstacles and the boundary:
    ``(dx, dy, dz, gamma, xn, H, G, G_exp, b0, sx, sy, sz)``, with ``G * 2**G_exp`` the
    obstacles' product and ``S = (sx, sy, sz) = grad B / B`` without the vehicle terms.

    Each obstacle's radius is grown by ``grow``: the single vehicle's are grown when packed
    (``grow = -0.0``, which adds nothing to any radius, and which the compiler drops), a
    fleet's by each vehicle's own radius. The one pass over the obstacles of
    :func:`potential_gradient`, :func:`potential_logit` and the fleet's field."""
    dx, dy, dz, nx, ny, nz, gamma, xn, H, f = goal_at(x, y, z, params)
    # S = grad(B) / B with B = H * G * beta0.
    sx = f * nx
    sy = f * ny
    sz = f * nz
    # G = prod g_i, kept as G * 2**G_exp: the mantissa is renormalised whenever it leaves
    # [1e-100, 1e100], so no number of obstacles or size of world over- or underflows it.
    G = 1.0
    G_exp = 0
    for i in range(obstacles.shape[0]):
        ex = x - obstacles[i, 0]
        ey = y - obstacles[i, 1]
        ez = z - obstacles[i, 2]
        rr = obstacles[i, 3] + grow
        g = ex * ex + ey * ey + ez * ez - rr * rr
        G *= g
        if G > _RESCALE or G < 1.0 / _RESCALE:  # rare (and taken for G <= 0, harmlessly)
            G, e = _frexp(G)
            G_exp += e
        f = 2.0 / g
        sx += f * ex
        sy += f * ey
        sz += f * ez
    b0, sx, sy, sz = boundary_term(x, y, z, params[6], sx, sy, sz)
    return dx, dy, dz, gamma, xn, H, G, G_exp, b0, sx, sy, sz


@_inlined
def field_value(A, H, G, G_exp, b0, params):
    """``(V, scale)`` of the field from :func:`static_terms` (``G`` with any vehicle terms):
    ``V = A / D^(1/k)`` with ``D = A^k + B`` and the gradient's ``scale = B D^(-1/k-1)``, in
    the direct form where no product over- or underflows, else through logarithms. ``A``:
    ``gamma``, or a fleet vehicle's ``gamma`` plus its vehicle term."""
    k = params[7]
    HG = H * G
    B = HG * b0
    # params[14] = _BIG**(1/k): below it A**k cannot overflow (no exception, no warning).
    # G_exp != 0: the running product left [1e-100, 1e100] (it never went subnormal, which
    # would have cost it digits): take the log form, even if B would end in range.
    direct = False
    V = 0.0
    scale = 0.0
    if G_exp == 0 and A < params[14] and HG > _TINY and _TINY < B < _BIG:
        D = _power(A, k, params[16]) + B
        Dk = _root(D, k, params[16])
        den = Dk * D  # D^(1 + 1/k) can over- or underflow even when B does not
        if _TINY < den < _BIG:
            direct = True
            # A / D^(1/k) < 1 in exact arithmetic, but rounds up to 1 + 2^-52 where B << A^k.
            V = min(A / Dk, 1.0)
            scale = B / den
    if not direct:
        V, scale = _log_scale(A, H, G, G_exp, b0, k)
    return V, scale


@_inlined
def direct_form(A, HG, B, G_exp, big_root, ik):
    """``(V, scale, direct)``: :func:`field_value`'s direct form for ``k = ik`` in
    :data:`VECTOR_K`, without branches (for the lane blocks: the block engine's, the
    fleet's), and whether it holds there (else the lane needs the log form)."""
    D = power_k(A, ik) + B
    Dk = root_k(D, ik)
    den = Dk * D
    direct = ((G_exp == 0.0) & (A < big_root) & (HG > _TINY) & (B > _TINY) & (B < _BIG)
              & (den > _TINY) & (den < _BIG))
    return min(A / Dk, 1.0), B / den, direct


@_inlined
def _gradient(x, y, z, params, obstacles):
    """:func:`potential_gradient`, inlined where it is called (the closed loop's stages)."""
    dx, dy, dz, gamma, xn, H, G, G_exp, b0, sx, sy, sz = static_terms(x, y, z, params,
                                                                      obstacles, -0.0)
    V, scale = field_value(gamma, H, G, G_exp, b0, params)
    gx, gy, gz = gradient_of(scale, 2.0 * dx, 2.0 * dy, 2.0 * dz, gamma / params[7], sx, sy,
                             sz)
    return V, gx, gy, gz


@_compiled
def _frexp(G):
    """``math.frexp(G)``, out of line: the rare branch stays small in the inlined gradient."""
    return math.frexp(G)


@_compiled
def _log_scale(gamma, H, G, G_exp, b0, k):
    """``(V, scale)`` of :func:`potential_gradient` where a product would over- or underflow:
    the same quantities through logarithms (out of line: the rare branch)."""
    if G > 0.0 and b0 > 0.0:
        log_B = math.log(H) + math.log(G) + G_exp * _LN2 + math.log(b0)
    else:
        log_B = math.nan  # outside free space: the field is not defined
    return _log_form(gamma, log_B, k)


@_compiled
def _log_form(gamma, log_B, k):
    """``(V, B D^(-1/k-1))`` from ``log B``, for when the direct products over- or underflow."""
    if gamma == 0.0:
        return 0.0, math.exp(-log_B / k)
    log_gk = k * math.log(gamma)
    delta = log_B - log_gk  # log(B / gamma^k)
    # softplus(delta) = log(1 + B / gamma^k) = log(D / gamma^k), computed without overflow.
    sp = delta + math.log1p(math.exp(-delta)) if delta > 0.0 else math.log1p(math.exp(delta))
    log_D = log_gk + sp
    return math.exp(-sp / k), math.exp(log_B - (1.0 + 1.0 / k) * log_D)


@_compiled
def potential_logit(x, y, z, params, obstacles):
    r"""``log(V / (1 - V))`` at one point, accurate where :math:`V` rounds to 0 or to 1.

    With :math:`q = B / \gamma^k` (:math:`B = H G \beta_0`), :math:`-\log V = a =
    \log(1 + q) / k` and the logit is :math:`-\log(e^a - 1)`, computed from :math:`\log B`.
    It falls whenever :math:`V` does, and keeps changing where :math:`V` is 1.0 to the last
    bit (a large ``k``, far from the goal), so the stall test uses it. ``-inf`` at the goal.
    """
    dx, dy, dz, gamma, xn, H, G, G_exp, b0, _, _, _ = static_terms(x, y, z, params, obstacles,
                                                                   -0.0)
    if gamma == 0.0:
        return -math.inf
    log_B = math.log(H)
    if not (G > 0.0 and b0 > 0.0):
        return math.nan
    log_B += math.log(G) + G_exp * _LN2 + math.log(b0)
    k = params[7]
    delta = log_B - k * math.log(gamma)
    if delta < -36.0:
        # a = log1p(e^delta) / k below e^-36: the logit is -log(a) to the last bit, and
        # e^delta itself would be subnormal (digits lost) from delta < -708.
        return math.log(k) - delta
    sp = delta + math.log1p(math.exp(-delta)) if delta > 0.0 else math.log1p(math.exp(delta))
    a = sp / k
    # log(e^a - 1) = a + log(1 - e^-a), without overflow for large a or cancellation for small.
    return -(a + math.log(-math.expm1(-a)))


@_compiled
def curvature_along(x, y, z, hx, hy, hz, params, obstacles):
    """``h^T (Hess V) h`` at ``(x, y, z)`` for a unit vector ``h``: analytic, one pass, log-safe.

    The Hessian of :class:`~dipolarnav.DipolarField` contracted with ``h``, in the same form.
    """
    k = params[7]
    a = 1.0 / k
    dx, dy, dz, nx, ny, nz, gamma, xn, H, _ = goal_at(x, y, z, params)
    nh = nx * hx + ny * hy + nz * hz
    w = params[17]
    haH = 2.0 * w * xn * nh / H
    hS = haH
    # hS^2 + sum_f (hess f / f - (grad f / f)^2) = sum_f hess f / f + sum_{f != f'} ha_f ha_f':
    # summed as the pairs (cross), because near a surface hS^2 and ha_i^2 ~ 1 / g_i^2 cancel.
    curv = 2.0 * w * nh * nh / H
    cross = 0.0
    log_B = math.log(H)
    for i in range(obstacles.shape[0]):
        ex = x - obstacles[i, 0]
        ey = y - obstacles[i, 1]
        ez = z - obstacles[i, 2]
        rr = obstacles[i, 3]
        g = ex * ex + ey * ey + ez * ez - rr * rr
        ha = 2.0 * (hx * ex + hy * ey + hz * ez) / g
        cross += 2.0 * hS * ha
        hS += ha
        curv += 2.0 / g
        log_B += math.log(g) if g > 0.0 else math.nan
    ri = params[6]
    b0 = ri * ri - (x * x + y * y + z * z)
    ha = -2.0 * (hx * x + hy * y + hz * z) / b0
    cross += 2.0 * hS * ha
    hS += ha
    curv += -2.0 / b0
    log_B += math.log(b0) if b0 > 0.0 else math.nan
    if gamma == 0.0:
        return 2.0 * math.exp(-a * log_B)  # Hess V = 2 B^(-1/k) I at the goal
    # With r = B / gamma^k, V = (1 + r)^(-1/k) and rho = r / (1 + r) = B / D:
    #   h^T Hess V h = -(Da rho / k) (T1 - (1 + 1/k) rho T2),
    #   T1 = gamma (r'' / r) = gamma (sum_f hess f / f + cross) - 2k hS hgg + k (k+1) hgg^2 / gamma - 2k,
    #   T2 = gamma ((log r)')^2 = (gamma hS - k hgg)^2 / gamma  (' = d/dt along h, hgg = gamma').
    # Every term carries rho: where B << gamma^k (V = 1 - tiny) the curvature keeps its relative
    # accuracy instead of being the rounding left over from O(1) terms that cancel.
    lg = math.log(gamma)
    delta = log_B - k * lg
    sp = delta + math.log1p(math.exp(-delta)) if delta > 0.0 else math.log1p(math.exp(delta))
    Da = math.exp(-a * (k * lg + sp))
    if delta > 0.0:
        rho = 1.0 / (1.0 + math.exp(-delta))
    else:
        e = math.exp(delta)
        rho = e / (1.0 + e)
    hgg = 2.0 * (hx * dx + hy * dy + hz * dz)
    X = hgg * (hgg / gamma)
    T1 = gamma * (curv + cross) - 2.0 * k * hS * hgg + k * (k + 1.0) * X - 2.0 * k
    w = gamma * hS - k * hgg
    T2 = w * (w / gamma)
    return -(Da * rho * a) * (T1 - (1.0 + a) * rho * T2)


SLIDE = 2.0  # hold_u value: Filippov's equivalent control on h . grad V = 0


@_compiled
def _turning_rate(c2, s2, c3, s3, gx, gy, gz, w2, w3):
    """``rot = (dh/dt) . grad V``: the part of ``d(h . grad V)/dt`` from turning the heading."""
    return (-c3 * s2 * gx - s3 * s2 * gy - c2 * gz) * w2 + (-s3 * c2 * gx + c3 * c2 * gy) * w3


@_compiled
def control(x, y, z, a1, a2, a3, params, obstacles, hold_u, hold_side, law):
    """The law (eq. 4) at one state: ``(u, w1, w2, w3, V, hg, xn)``.

    ``hg = h . grad V`` and ``xn = n . (p - p_d)`` are the switching functions of the two
    discrete modes of the law, the sign of ``u`` and the dipole side ``s``. ``hold_u`` and
    ``hold_side`` are ``0.0`` to use the law's own modes, or ``+-1.0`` to hold a mode (the
    integrator holds them within a step, so that each RK4 stage sees one smooth field).
    ``hold_u = SLIDE`` replaces ``u`` by Filippov's equivalent control on the surface
    ``hg = 0`` (see :func:`sliding_terms`), with a pull ``-params[15] * hg`` back onto it.
    """
    return _law(x, y, z, a1, a2, a3, math.cos(a2), math.sin(a2), math.cos(a3), math.sin(a3),
                params, obstacles, hold_u, hold_side, law)


@_compiled
def _law(x, y, z, a1, a2, a3, c2, s2, c3, s3, params, obstacles, hold_u, hold_side, law):
    """:func:`control` given the cosines and sines of ``a2`` and ``a3`` (shared with the model)."""
    return _law_inlined(x, y, z, a1, a2, a3, c2, s2, c3, s3, params, obstacles, hold_u, hold_side,
                        law)


@_inlined
def _law_inlined(x, y, z, a1, a2, a3, c2, s2, c3, s3, params, obstacles, hold_u, hold_side, law):
    """:func:`_law`, inlined where it is called (the closed loop's stages)."""
    V, gx, gy, gz = _gradient(x, y, z, params, obstacles)
    dx = x - params[0]
    dy = y - params[1]
    dz = z - params[2]
    xn = params[3] * dx + params[4] * dy + params[5] * dz
    if hold_side != 0.0:
        side = hold_side
    else:
        side = 1.0 if xn >= 0.0 else -1.0
    F1 = speed_bound(dx * dx + dy * dy + dz * dz, gx * gx + gy * gy + gz * gz, params)
    hx, hy, hz = heading_vector(c2, s2, c3, s3)
    hg = hx * gx + hy * gy + hz * gz
    w1, w2, w3 = attitude_rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law)
    if hold_u == SLIDE:
        # d(hg)/dt = rot + curv * u; choose u so that d(hg)/dt = -params[15] * hg.
        rot = _turning_rate(c2, s2, c3, s3, gx, gy, gz, w2, w3)
        curv = curvature_along(x, y, z, *heading_vector(c2, s2, c3, s3), params, obstacles)
        u = -(rot + params[15] * hg) / curv if curv > 0.0 else (-F1 if hg >= 0.0 else F1)
        if u > F1:
            u = F1
        elif u < -F1:
            u = -F1
    elif hold_u != 0.0:
        u = -hold_u * F1
    else:
        u = -F1 if hg >= 0.0 else F1
    return u, w1, w2, w3, V, hg, xn


@_compiled
def sliding_terms(s, params, obstacles, side, law):
    """``(rot, curv, F1)`` at state ``s`` for the surface ``hg = h . grad V = 0``.

    Along the closed loop ``d(hg)/dt = rot + curv * u`` with ``rot`` the part from turning
    the heading (``w2``, ``w3``) and ``curv = h^T (Hess V) h``. The two sides' fields, with
    ``u = -F1`` above and ``u = +F1`` below, both point into the surface when
    ``curv * F1 > |rot|``: then Filippov's solution slides on it with the equivalent control
    ``u_eq = -rot / curv`` in ``(-F1, F1)``, and ``dV/dt = hg * u_eq = 0`` there.
    """
    x, y, z = s[0], s[1], s[2]
    V, gx, gy, gz = potential_gradient(x, y, z, params, obstacles)
    c2 = math.cos(s[4])
    s2 = math.sin(s[4])
    c3 = math.cos(s[5])
    s3 = math.sin(s[5])
    w1, w2, w3 = attitude_rates(s[3], s[4], s[5], c2, s2, c3, s3, gx, gy, gz, side, params, law)
    rot = _turning_rate(c2, s2, c3, s3, gx, gy, gz, w2, w3)
    curv = curvature_along(x, y, z, *heading_vector(c2, s2, c3, s3), params, obstacles)
    dx = x - params[0]
    dy = y - params[1]
    dz = z - params[2]
    F1 = speed_bound(dx * dx + dy * dy + dz * dz, gx * gx + gy * gy + gz * gz, params)
    return rot, curv, F1


@_inlined
def _closed_loop(x, y, z, a1, a2, a3, params, obstacles, hold_u, hold_side, law):
    """The closed loop's state derivative at one state, and :func:`control`'s tuple there:
    ``(dx, dy, dz, dphi1, dphi2, dphi3, u, w1, w2, w3, V, hg, xn)``.

    Scalars in, scalars out: :func:`derivative` and the stages of :func:`rk4_step` are this
    one function (the same operations in the same order, so the same bits), and the compiler
    keeps a step's stages in registers instead of passing them through arrays.
    """
    c2 = math.cos(a2)
    s2 = math.sin(a2)
    c3 = math.cos(a3)
    s3 = math.sin(a3)
    u, w1, w2, w3, V, hg, xn = _law_inlined(x, y, z, a1, a2, a3, c2, s2, c3, s3, params,
                                            obstacles, hold_u, hold_side, law)
    hx, hy, hz = heading_vector(c2, s2, c3, s3)
    return hx * u, hy * u, hz * u, w1, w2, w3, u, w1, w2, w3, V, hg, xn


@_compiled
def derivative(s, params, obstacles, hold_u, hold_side, out, law):
    """Write the closed-loop state derivative at ``s`` into ``out``; return :func:`control`'s tuple."""
    (out[0], out[1], out[2], out[3], out[4], out[5], u, w1, w2, w3, V, hg,
     xn) = _closed_loop(s[0], s[1], s[2], s[3], s[4], s[5], params, obstacles, hold_u, hold_side,
                        law)
    return u, w1, w2, w3, V, hg, xn


@_compiled
def rk4_step(s, dt, params, obstacles, hold_u, hold_side, k1, k2, k3, k4, tmp, out, law):
    """One classical RK4 step from ``s`` into ``out`` with the modes held.

    ``k1`` must already hold the derivative at ``s`` (with the same held modes). ``k2``,
    ``k3``, ``k4`` receive the other stages' derivatives and ``tmp`` the last stage's point.
    """
    (out[0], out[1], out[2], out[3], out[4], out[5], k2[0], k2[1], k2[2], k2[3], k2[4], k2[5],
     k3[0], k3[1], k3[2], k3[3], k3[4], k3[5], k4[0], k4[1], k4[2], k4[3], k4[4], k4[5],
     tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5]) = _rk4(
        s[0], s[1], s[2], s[3], s[4], s[5], k1[0], k1[1], k1[2], k1[3], k1[4], k1[5], dt, params,
        obstacles, hold_u, hold_side, law)


@_inlined
def _rk4(x0, x1, x2, x3, x4, x5, d0, d1, d2, d3, d4, d5, dt, params, obstacles, hold_u,
         hold_side, law):
    """:func:`rk4_step` on scalars: the new state, then ``k2``, ``k3``, ``k4`` and the last
    stage's point (30 values)."""
    # sum = k1 + 2 k2 + 2 k3 + k4, accumulated stage by stage in that order.
    s0, s1, s2, s3, s4, s5 = d0, d1, d2, d3, d4, d5
    h = 0.5 * dt
    b0 = b1 = b2 = b3 = b4 = b5 = c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    # One loop over the three stages (one copy of the inlined closed loop, not three: a third
    # of the compile time), each stage's values in registers.
    for stage in range(3):
        f = dt if stage == 2 else h
        t0, t1, t2, t3, t4, t5 = (x0 + f * d0, x1 + f * d1, x2 + f * d2, x3 + f * d3,
                                  x4 + f * d4, x5 + f * d5)
        d0, d1, d2, d3, d4, d5, _, _, _, _, _, _, _ = _closed_loop(
            t0, t1, t2, t3, t4, t5, params, obstacles, hold_u, hold_side, law)
        if stage == 0:
            b0, b1, b2, b3, b4, b5 = d0, d1, d2, d3, d4, d5
        elif stage == 1:
            c0, c1, c2, c3, c4, c5 = d0, d1, d2, d3, d4, d5
        w = 1.0 if stage == 2 else 2.0  # w * d is exact: the same sum as k1 + 2 k2 + 2 k3 + k4
        s0, s1, s2, s3, s4, s5 = (s0 + w * d0, s1 + w * d1, s2 + w * d2, s3 + w * d3,
                                  s4 + w * d4, s5 + w * d5)
    c = dt / 6.0
    return (x0 + c * s0, x1 + c * s1, x2 + c * s2, x3 + c * s3, x4 + c * s4, x5 + c * s5,
            b0, b1, b2, b3, b4, b5, c0, c1, c2, c3, c4, c5, d0, d1, d2, d3, d4, d5,
            t0, t1, t2, t3, t4, t5)


@_compiled
def _unswitched_step(s, dt, params, obstacles, locate, hg, xn, k1, out, law):
    """:func:`switching_step` for a step that does not slide and in which no mode switches:
    ``(done, u, w1, w2, w3, V, hg, xn)``.

    The same held-mode RK4 step and the law at its end, by the same functions (so the same
    bits), with the stages in registers and none of the location's buffers. ``done`` is false
    when the step is not such a step (a mode switched, or the state is not finite with
    ``locate``): ``out`` and ``k1`` are then to be discarded, and the step retaken by
    :func:`switching_step` (from ``k1`` as it was). The caller checks that it does not slide.
    """
    sig = _sign(hg) if locate else 0.0
    side = _sign(xn) if locate else 0.0
    (o0, o1, o2, o3, o4, o5, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _,
     _) = _rk4(s[0], s[1], s[2], s[3], s[4], s[5], k1[0], k1[1], k1[2], k1[3], k1[4], k1[5], dt,
               params, obstacles, sig, side, law)
    out[0], out[1], out[2], out[3], out[4], out[5] = o0, o1, o2, o3, o4, o5
    (k1[0], k1[1], k1[2], k1[3], k1[4], k1[5], u, w1, w2, w3, V, hg1,
     xn1) = _closed_loop(o0, o1, o2, o3, o4, o5, params, obstacles, 0.0, 0.0, law)
    if not locate:
        return True, u, w1, w2, w3, V, hg1, xn1
    if not (math.isfinite(o0) and math.isfinite(o1) and math.isfinite(o2) and math.isfinite(o3)
            and math.isfinite(o4) and math.isfinite(o5)):
        return False, u, w1, w2, w3, V, hg1, xn1
    if not (math.isfinite(hg1) and math.isfinite(xn1)):
        return True, u, w1, w2, w3, V, hg1, xn1
    return (_sign(hg1) == sig and _sign(xn1) == side), u, w1, w2, w3, V, hg1, xn1


@_compiled
def _sign(a):
    return 1.0 if a >= 0.0 else -1.0


@_compiled
def switching_step(s, dt, params, obstacles, locate, slide, max_events, hg, xn, k1, k2, k3, k4,
                   tmp, mid, kmid, out, law):
    """Advance ``s`` by ``dt`` into ``out``, cutting the step where a mode of the law switches.

    See :func:`_locating_step`. If locating produces a non-finite state (a held-mode trial
    stage left free space, where the law is not defined), the step is retaken as plain RK4.
    """
    r = _locating_step(s, dt, params, obstacles, locate, slide, max_events, hg, xn, k1, k2, k3, k4,
                       tmp, mid, kmid, out, law)
    if locate and not (math.isfinite(out[0]) and math.isfinite(out[1]) and math.isfinite(out[2])
                       and math.isfinite(out[3]) and math.isfinite(out[4])
                       and math.isfinite(out[5])):
        slide[0] = 0.0
        derivative(s, params, obstacles, 0.0, 0.0, k1, law)
        r = _locating_step(s, dt, params, obstacles, False, slide, 0, hg, xn, k1, k2, k3, k4, tmp,
                           mid, kmid, out, law)
    return r


@_compiled
def _slides(rot, curv, F1):
    """Both sides' fields point into ``hg = 0`` (Filippov sliding), see :func:`sliding_terms`."""
    return curv > 0.0 and curv * F1 > abs(rot)


@_compiled
def _locating_step(s, dt, params, obstacles, locate, slide, max_events, hg, xn, k1, k2, k3, k4,
                   tmp, mid, kmid, out, law):
    """Advance ``s`` by ``dt`` into ``out``, cutting the step where a mode of the law switches.

    On entry ``k1`` holds the law's derivative at ``s``, and ``hg`` and ``xn`` its switching
    functions there (see :func:`control`); on return ``k1`` holds the law's
    derivative at ``out``, and the law's tuple there (see :func:`control`) is returned with
    the number of switching events located, as ``(events, u, w1, w2, w3, V, hg, xn)``.

    The modes (the sign of ``u``, the dipole side) are held within each RK4 (sub)step, so
    that every stage sees one smooth vector field. When the state at the end of a (sub)step
    lies in another mode, the switching time is located by the Illinois method on that
    mode's switching function along the held-mode RK4 step, the step is cut there and the
    rest is taken in the new mode; at most ``max_events`` cuts per step.

    Where the sign of ``u`` switches onto a surface ``hg = 0`` that both sides' fields point
    into, the law chatters; its Filippov solution slides on the surface, and so does the
    integrator: ``u`` is then Filippov's equivalent control (``hold_u = SLIDE``) until the
    sliding condition fails at the start of a step. ``slide[0]`` carries the sliding flag
    from step to step.

    With ``locate`` false the step is plain RK4 with the law (modes included) evaluated at
    every stage, and no sliding.
    """
    if not locate:
        rk4_step(s, dt, params, obstacles, 0.0, 0.0, k1, k2, k3, k4, tmp, out, law)
        r = derivative(out, params, obstacles, 0.0, 0.0, k1, law)
        return 0, r[0], r[1], r[2], r[3], r[4], r[5], r[6]
    for j in range(6):
        mid[j] = s[j]
        kmid[j] = k1[j]
    remaining = dt
    events = 0
    sig = _sign(hg)
    side = _sign(xn)
    if slide[0] != 0.0:
        rot, curv, F1 = sliding_terms(s, params, obstacles, side, law)
        if _slides(rot, curv, F1):
            sig = SLIDE
        else:
            # Leave the surface to the side that the heading's turning pushes towards.
            slide[0] = 0.0
            if curv > 0.0:
                sig = _sign(rot)
        if sig != _sign(hg):
            derivative(mid, params, obstacles, sig, side, kmid, law)
    while True:
        rk4_step(mid, remaining, params, obstacles, sig, side, kmid, k2, k3, k4, tmp, out, law)
        if sig == SLIDE:
            _project_on_surface(out, params, obstacles)
        r = derivative(out, params, obstacles, 0.0, 0.0, k1, law)
        if not (math.isfinite(r[5]) and math.isfinite(r[6])):
            return events, r[0], r[1], r[2], r[3], r[4], r[5], r[6]
        u_switched = False
        slide_ends = False
        if sig == SLIDE:
            slide_ends = _switch_value(out, params, obstacles, sig, side, _SLIDE_MARGIN, law) <= 0.0
        else:
            u_switched = _sign(r[5]) != sig
        side_switched = _sign(r[6]) != side
        if not (u_switched or slide_ends or side_switched) or events >= max_events:
            return events, r[0], r[1], r[2], r[3], r[4], r[5], r[6]
        # Locate the switch of u's sign (or the end of sliding) first: it is the one that
        # matters for V. Else the dipole side.
        if u_switched:
            slot = 5
            old = sig
        elif slide_ends:
            slot = _SLIDE_MARGIN
            old = 1.0
        else:
            slot = 6
            old = side
        fb = _switch_value(out, params, obstacles, sig, side, slot, law)
        b, _, _ = locate_switch(mid, remaining, fb, dt, params, obstacles, sig, side, slot, old,
                                kmid, k2, k3, k4, tmp, out, law)
        # Cut at the far end of the bracket, where the mode has switched, and go on from there.
        rk4_step(mid, b, params, obstacles, sig, side, kmid, k2, k3, k4, tmp, out, law)
        for j in range(6):
            mid[j] = out[j]
        remaining -= b
        events += 1
        if u_switched:
            rot, curv, F1 = sliding_terms(mid, params, obstacles, side, law)
            if _slides(rot, curv, F1):
                sig = SLIDE
                slide[0] = 1.0
            else:
                sig = -sig
        elif slide_ends:
            # Leave the surface to the side that the heading's turning pushes towards.
            rot, curv, F1 = sliding_terms(mid, params, obstacles, side, law)
            sig = _sign(rot)
            slide[0] = 0.0
        else:
            side = -side
        if remaining <= 1e-12 * dt:
            r = derivative(out, params, obstacles, 0.0, 0.0, k1, law)
            return events, r[0], r[1], r[2], r[3], r[4], r[5], r[6]
        derivative(mid, params, obstacles, sig, side, kmid, law)


_SLIDE_MARGIN = 7

#: The switch location stops when its bracket is this many time steps wide, or after
#: ``LOCATE_ITERATIONS``.
LOCATE_WIDTH = 1e-12
LOCATE_ITERATIONS = 60


@_compiled
def locate_switch(mid, remaining, fb, dt, params, obstacles, sig, side, slot, old, kmid, k2,
                  k3, k4, tmp, out, law):
    """Where, along the held-mode RK4 step of ``remaining`` seconds from ``mid`` (whose
    derivative is ``kmid``), the switching function ``slot`` leaves the sign ``old``; ``fb``
    is its value at the step's end (where it has left it).

    The Illinois method: regula falsi on the bracket ``[a, b]`` (``b`` where the mode has
    switched), halving the value kept at the end that did not move twice in a row, so that
    the bracket shrinks from both sides; bisection where the secant leaves it. It stops when
    the bracket is ``LOCATE_WIDTH dt`` wide, at an exact zero, or after
    ``LOCATE_ITERATIONS``. ``out`` is left at the last trial point.

    Returns ``(b, a, iterations)``.
    """
    a = 0.0
    fa = _switch_value(mid, params, obstacles, sig, side, slot, law)
    b = remaining
    last = 0
    iterations = 0
    for _ in range(LOCATE_ITERATIONS):
        if b - a <= LOCATE_WIDTH * dt:
            break
        iterations += 1
        t = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (a < t < b):
            t = 0.5 * (a + b)
        rk4_step(mid, t, params, obstacles, sig, side, kmid, k2, k3, k4, tmp, out, law)
        ft = _switch_value(out, params, obstacles, sig, side, slot, law)
        if ft == 0.0 or _sign(ft) != old:
            b = t
            fb = ft
            if last == 1:
                fa *= 0.5
            last = 1
        else:
            a = t
            fa = ft
            if last == -1:
                fb *= 0.5
            last = -1
        if ft == 0.0:
            break
    return b, a, iterations


@_compiled
def _project_on_surface(x, params, obstacles):
    """Move a sliding state back onto ``hg = 0`` along its heading (one Newton step).

    Truncation error lets ``hg`` drift off zero during a sliding step. Moving the position by
    ``delta = -hg / curv`` along ``h`` cancels the drift to first order and changes ``V`` by
    ``-hg^2 / (2 curv) <= 0``: the projection itself never raises ``V``.
    """
    c2 = math.cos(x[4])
    hx = math.cos(x[5]) * c2
    hy = math.sin(x[5]) * c2
    hz = -math.sin(x[4])
    V, gx, gy, gz = potential_gradient(x[0], x[1], x[2], params, obstacles)
    curv = curvature_along(x[0], x[1], x[2], hx, hy, hz, params, obstacles)
    hg = hx * gx + hy * gy + hz * gz
    delta = -hg / curv if curv > 0.0 else 0.0
    # Only the small correction it is meant to be: where the field is flat (tiny curv) a
    # large move would be a jump, not a projection.
    if math.isfinite(delta) and abs(delta) <= 1e-6 * params[6]:
        x[0] += delta * hx
        x[1] += delta * hy
        x[2] += delta * hz


@_compiled
def _switch_value(x, params, obstacles, sig, side, slot, law):
    """The switching function ``slot``: 5 ``hg``, 6 ``xn``, 7 the sliding margin."""
    if slot == _SLIDE_MARGIN:
        rot, curv, F1 = sliding_terms(x, params, obstacles, side, law)
        return curv * F1 - abs(rot)
    r = control(x[0], x[1], x[2], x[3], x[4], x[5], params, obstacles, sig, side, law)
    return r[slot]


@_inlined
def clearance(x, y, z, params, obstacles):
    """``(distance, nearest)``: signed clearance of the vehicle and the nearest index (-1 = boundary)."""
    best = params[6] - math.sqrt(x * x + y * y + z * z)
    nearest = -1
    for i in range(obstacles.shape[0]):
        ex = x - obstacles[i, 0]
        ey = y - obstacles[i, 1]
        ez = z - obstacles[i, 2]
        d = math.sqrt(ex * ex + ey * ey + ez * ez) - obstacles[i, 3]
        if d < best:
            best = d
            nearest = i
    return best, nearest


@_compiled
def _stage_exit(s, dt, params, obstacles, k, knext, tmp, law):
    """Where a step from ``s`` that came out non-finite first leaves free space, if it does.

    Returns ``(status, clearance, nearest, distance)``: ``COLLIDED`` or ``LEFT_WORKSPACE``
    with the clearance of the point where the step left free space and its distance from
    ``s``, or ``DIVERGED`` when every stage point is in free space.
    """
    derivative(s, params, obstacles, 0.0, 0.0, k, law)
    # First the straight line along the velocity at the step's start (where the vehicle was
    # heading), then the RK4 stage points themselves.
    for frac in (0.25, 0.5, 0.75, 1.0):
        d, nearest = clearance(s[0] + frac * dt * k[0], s[1] + frac * dt * k[1],
                               s[2] + frac * dt * k[2], params, obstacles)
        if d <= 0.0:
            length = frac * dt * math.sqrt(k[0] * k[0] + k[1] * k[1] + k[2] * k[2])
            return (COLLIDED if nearest >= 0 else LEFT_WORKSPACE), d, nearest, length
    for frac in (0.5, 0.5, 1.0):
        for j in range(6):
            tmp[j] = s[j] + frac * dt * k[j]
        d, nearest = clearance(tmp[0], tmp[1], tmp[2], params, obstacles)
        if d <= 0.0:
            ex = tmp[0] - s[0]
            ey = tmp[1] - s[1]
            ez = tmp[2] - s[2]
            length = math.sqrt(ex * ex + ey * ey + ez * ez)
            return (COLLIDED if nearest >= 0 else LEFT_WORKSPACE), d, nearest, length
        derivative(tmp, params, obstacles, 0.0, 0.0, knext, law)
        for j in range(6):
            k[j] = knext[j]
    return DIVERGED, math.nan, -1, 0.0


@_compiled
def _record(i, s, u, w1, w2, w3, V, dist, nearest, states, commands, samples):
    _store(i, s, u, w1, w2, w3, V, dist, nearest, body_rates(s[3], s[4], w1, w2, w3)[2], states,
           commands, samples)


@_inlined
def _attitude_sincos(a):
    """``(sin a, cos a)`` of an attitude angle for the body rates: the branch-free
    :func:`~dipolarnav.model._vector_math.vsincos` (within 2 ulps, no call into the C library, whose
    four ``sin``/``cos`` took 35-55 ns of a 650 ns step), the C library's beyond its range."""
    if abs(a) <= 268435456.0:  # 2**28
        return vsincos(a)
    return math.sin(a), math.cos(a)


@_compiled
def body_rates(a1, a2, w1, w2, w3):
    r"""``(p, q, r)``: the body rates of the Euler-angle rates ``(w1, w2, w3)`` at bank ``a1``
    and elevation ``a2`` (:func:`dipolarnav.kinematics.body_rates`):

    .. math::
        p = w_1 - s_2 w_3, \qquad q = c_1 w_2 + c_2 s_1 w_3, \qquad r = -s_1 w_2 + c_2 c_1 w_3.

    The same products in the same order wherever the kernels record or bound them (the
    block engine's vector rows too), so a state gives the same bits in every path while its
    angles are within ``2**28`` (beyond, the vector rows keep the vector ``sincos`` up to
    ``3e8``, this the C library's). Compiled
    once and called (not inlined): inlined, it made every law variant of the kernel compile
    2-4 s longer, for no measurable speed."""
    s1, c1 = _attitude_sincos(a1)
    s2, c2 = _attitude_sincos(a2)
    return w1 - s2 * w3, c1 * w2 + c2 * s1 * w3, -s1 * w2 + c2 * c1 * w3


@_inlined
def _store(i, s, u, w1, w2, w3, V, dist, nearest, yaw_rate, states, commands, samples):
    """Row ``i`` of the recording; ``yaw_rate`` is the body yaw rate ``r`` (see :func:`_record`)."""
    if i >= states.shape[0]:
        return  # never past the buffers (compiled code does not check bounds)
    for j in range(6):
        states[i, j] = s[j]
    commands[i, 0] = u
    commands[i, 1] = w1
    commands[i, 2] = w2
    commands[i, 3] = w3
    samples[i, 0] = V
    samples[i, 1] = dist
    samples[i, 2] = nearest
    samples[i, 3] = yaw_rate


@_compiled
def start_metrics(state0, params, obstacles, metrics):
    """Initialise the ``M_*`` slots (also the loop's carried values) for a run from ``state0``."""
    for j in range(N_METRICS):
        metrics[j] = 0.0
    dist, nearest = clearance(state0[0], state0[1], state0[2], params, obstacles)
    metrics[M_MIN_CLEARANCE] = dist
    metrics[M_MIN_CLEARANCE_TO] = nearest
    metrics[M_MAX_V_INCREASE] = -math.inf
    metrics[M_REACHED_TIME] = -1.0
    metrics[M_MIN_SUBSTEP] = math.inf


@_inlined
def step_too_long(s, out, dist, goal_distance):
    """Guarded stepping's test: the step ``s -> out`` is non-finite, or moves further than
    ``GUARD_CLEARANCE`` times the clearance or ``GUARD_GOAL`` times the goal distance."""
    ex = out[0] - s[0]
    ey = out[1] - s[1]
    ez = out[2] - s[2]
    length = math.sqrt(ex * ex + ey * ey + ez * ez)
    if not (math.isfinite(length) and math.isfinite(out[3]) and math.isfinite(out[4])
            and math.isfinite(out[5])):
        return True
    return length > GUARD_CLEARANCE * dist or (goal_distance > 0.0
                                               and length > GUARD_GOAL * goal_distance)


@_compiled
def refined_step(s, dt, dist, goal_distance, max_halvings, params, obstacles, locate, slide,
                 hg, xn, k1, k2, k3, k4, tmp, mid, kmid, cur, trial, k1s, prev, stats, out, law):
    """Advance ``s`` by ``dt`` into ``out`` in sub-steps short enough for the vehicle's speed.

    :func:`run` takes each step whole first (:func:`switching_step`) and calls this only if
    it was too long (:func:`step_too_long`). If a step would move further than
    ``GUARD_CLEARANCE`` times the clearance it starts from, or ``GUARD_GOAL`` times its distance
    to the goal, or gives a non-finite state, it is retaken as two halves, each under the same
    rule, down to ``dt / 2**max_halvings`` (``max_halvings = 0``: plain steps), and growing
    back by doubling where the time taken allows it. The law's
    speed ``k_z |grad V|^2`` has no bound: in the thin shells where ``V`` falls from 1 with a
    large ``k`` one step of ``dt = 0.01`` can carry the vehicle through an obstacle.

    ``stats`` receives ``[path, longest sub-step, its ratio to the clearance it started from,
    that length, that clearance, ratio to the goal distance, that length, that distance,
    smallest clearance at the sub-steps' ends, its obstacle (-1 boundary),
    shortest sub-step, last sub-step, floor]`` and ``prev`` the state the last sub-step started
    from (for diagnosing a non-finite end). ``floor`` is 1 when a sub-step of
    ``dt / 2**max_halvings`` was still too long: it is not taken (no step may jump), ``out``
    is where the sub-steps before it ended, and :func:`run` ends with ``STEP_LIMIT``.
    ``k1``, ``slide``, ``hg`` and ``xn`` must be those at ``s``. Returns what
    :func:`switching_step` returns for the last sub-step.
    """
    for j in range(6):
        cur[j] = s[j]
    stats[0] = 0.0
    stats[1] = 0.0
    stats[2] = 0.0
    stats[3] = 0.0
    stats[4] = 0.0
    stats[5] = 0.0
    stats[6] = 0.0
    stats[7] = 0.0
    stats[8] = math.inf
    stats[9] = -1.0
    stats[10] = dt
    stats[11] = dt
    stats[12] = 0.0
    events = 0
    level = 1  # the whole step was too long: start with halves
    done = 0.0  # fraction of dt taken
    d_cur = dist
    g_cur = goal_distance
    u = w1 = w2 = w3 = V = 0.0
    while True:
        h = dt / (1 << level) if level < 62 else dt * 2.0 ** -level
        last = done + 1.0 / (1 << level) >= 1.0 - 1e-12
        for j in range(6):
            k1s[j] = k1[j]
        slide0 = slide[0]
        hg0 = hg
        xn0 = xn
        ev, u, w1, w2, w3, V, hg, xn = switching_step(cur, h, params, obstacles, locate, slide, 4,
                                                      hg0, xn0, k1, k2, k3, k4, tmp, mid, kmid,
                                                      trial, law)
        ex = trial[0] - cur[0]
        ey = trial[1] - cur[1]
        ez = trial[2] - cur[2]
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
        if step_too_long(cur, trial, d_cur, g_cur):
            # Retake from cur in halves: restore what the trial changed.
            for j in range(6):
                k1[j] = k1s[j]
            slide[0] = slide0
            hg = hg0
            xn = xn0
            if level >= max_halvings:
                stats[12] = 1.0  # at the floor and still too long: stop at cur
                break
            level += 1
            continue
        events += ev
        for j in range(6):
            prev[j] = cur[j]
        if math.isfinite(length):
            stats[0] += length
            if length > stats[1]:
                stats[1] = length
            if d_cur > 0.0 and length > stats[2] * d_cur:
                stats[2] = length / d_cur
                stats[3] = length
                stats[4] = d_cur
            if g_cur > 0.0 and length > stats[5] * g_cur:
                stats[5] = length / g_cur
                stats[6] = length
                stats[7] = g_cur
        if h < stats[10]:
            stats[10] = h
        stats[11] = h
        for j in range(6):
            cur[j] = trial[j]
        done += 1.0 / (1 << level) if level < 62 else 2.0 ** -level
        if last or not math.isfinite(length):
            break
        d_cur, nearest = clearance(cur[0], cur[1], cur[2], params, obstacles)
        if d_cur < stats[8]:
            stats[8] = d_cur
            stats[9] = nearest
        if d_cur <= 0.0:
            break  # touched an obstacle between samples: the run ends there
        g_cur = distance_to_goal(cur[0], cur[1], cur[2], params)
        # Where the time done is a whole number of the next coarser sub-step, try that size
        # again: one fast moment does not condemn the rest of the step to the finest size.
        coarser = done * (1 << (level - 1)) if level < 62 else done * 2.0 ** (level - 1)
        if level > 1 and coarser == math.floor(coarser):
            level -= 1
    for j in range(6):
        out[j] = cur[j]
    return events, u, w1, w2, w3, V, hg, xn


@_inlined
def _peaks(u, w1, w2, w3, p, q, r, metrics):
    """Keep the largest magnitudes of the inputs and body rates in ``metrics``."""
    metrics[M_PEAK_SPEED] = max(metrics[M_PEAK_SPEED], abs(u))
    metrics[M_PEAK_W] = max(metrics[M_PEAK_W], abs(w1))
    metrics[M_PEAK_W + 1] = max(metrics[M_PEAK_W + 1], abs(w2))
    metrics[M_PEAK_W + 2] = max(metrics[M_PEAK_W + 2], abs(w3))
    metrics[M_PEAK_BODY] = max(metrics[M_PEAK_BODY], abs(p))
    metrics[M_PEAK_BODY + 1] = max(metrics[M_PEAK_BODY + 1], abs(q))
    metrics[M_PEAK_BODY + 2] = max(metrics[M_PEAK_BODY + 2], abs(r))


STALL_CHECKS = 100


@_compiled
def stall_checkpoints(stall_steps):
    """``(checks, every)``: the stall test compares checkpoints ``every`` steps apart, over
    ``checks * every >= stall_steps`` steps (at most 1% more); ``ring`` holds ``checks + 1``
    of each of the logit of V, the distance to the goal, the path and the sliding time."""
    if stall_steps <= 0:
        return 1, 1
    checks = min(stall_steps, STALL_CHECKS)
    return checks, (stall_steps + checks - 1) // checks


@_compiled
def arrival_status(reached_time, inside):
    """The status of a run at the end of its duration (the per-run kernel's and the block
    engine's one rule).

    Parameters
    ----------
    reached_time : float
        The first arrival's time, negative if it never arrived.
    inside : bool
        Within the tolerances at this last state.

    Returns
    -------
    int
        ``TIMEOUT`` if it never arrived, else ``REACHED`` if it is inside, else ``LEFT_GOAL``.
    """
    if reached_time < 0.0:
        return TIMEOUT
    return REACHED if inside else LEFT_GOAL


@_allocating
def run(state, step, step_end, dt, n_steps, position_tolerance, heading_tolerance, stop_at_goal,
        stall_steps, stall_tolerance, locate, max_halvings, params, obstacles, record_every, rows,
        states, commands, samples, metrics, ring, law):
    """Integrate the closed loop with fixed-step RK4 from step ``step``, checking every step.

    ``state`` is the current state, updated in place (at the end: the loop works on its own
    copy, so that runs in parallel threads never write to one cache line). The run goes on
    until it ends (any status but ``RUNNING``) or until step ``step_end`` has been taken, so
    that a caller can run it in chunks (for a progress bar) with the same result as in one go;
    ``metrics`` (initialised by :func:`start_metrics`) and ``ring`` (length ``checks + 1`` of
    :func:`stall_checkpoints`, shape ``(4, checks + 1)``) carry the loop's state between
    chunks.

    Rows ``0, record_every, 2 record_every, ...`` of ``states`` (n, 6), ``commands`` (n, 4)
    and ``samples`` (n, 4: V, clearance, nearest, body yaw rate) are filled from row
    ``rows``, and the state where the run ends is always recorded last.
    ``heading_tolerance < 0`` disables the heading test. ``stop_at_goal`` ends the run
    ``REACHED`` at the first arrival; without it the run flies on to ``n_steps``, and ends
    ``REACHED`` if it is within the tolerances then, ``LEFT_GOAL`` if it arrived and is not
    (``M_REACHED_TIME`` and ``M_ARRIVAL_ATTITUDE`` hold the first arrival either way, and
    the stall tests stop once it has arrived: at rest at the goal is no stall).
    ``stall_steps <= 0`` disables the stall test
    (stalled: :func:`potential_logit` fell by at most ``stall_tolerance`` over the last
    ``stall_steps`` steps, checked at :func:`stall_checkpoints`; ``NO_PROGRESS``: over them
    the distance to the goal fell by at most ``NO_PROGRESS_FRACTION`` of the path, sliding
    for at least ``NO_PROGRESS_SLIDING`` of the time);
    ``locate`` selects :func:`switching_step`'s event location; ``max_halvings > 0`` guarded
    steps (:func:`refined_step`; ``STEP_LIMIT`` when their floor is too long).

    ``law`` is the control law's tag (:func:`dipolarnav.laws._dispatch.law_tag`), passed on
    to every function below that evaluates the law; the loop is compiled once per law.

    Returns ``(status, step, rows)``.
    """
    # The work buffers are allocated here, and the loop runs in a function compiled without
    # Numba's runtime (_nrt=False): in this one, every call that passed an array counted its
    # references atomically, 7.7% of the paper run's samples (NRT_incref, NRT_decref).
    s = np.empty(6)
    buffers = np.empty((12, 6))
    stats = np.empty(13)
    slide = np.empty(1)
    return _run_loop(state, step, step_end, dt, n_steps, position_tolerance, heading_tolerance,
                     stop_at_goal, stall_steps, stall_tolerance, locate, max_halvings, params,
                     obstacles, record_every, rows, states, commands, samples, metrics, ring,
                     law, s, buffers[0], buffers[1], buffers[2], buffers[3], buffers[4],
                     buffers[5], buffers[6], buffers[7], buffers[8], buffers[9], buffers[10],
                     buffers[11], stats, slide)


@_compiled
def _run_loop(state, step, step_end, dt, n_steps, position_tolerance, heading_tolerance,
              stop_at_goal, stall_steps, stall_tolerance, locate, max_halvings, params, obstacles,
              record_every, rows, states, commands, samples, metrics, ring, law, s, nxt, k1, k2,
              k3, k4, tmp, mid, kmid, prev, cur, trial, k1s, stats, slide):
    """:func:`run`'s loop, in the work buffers it allocated."""
    for j in range(6):
        s[j] = state[j]
    slide[0] = metrics[M_SLIDING]
    sliding_time = metrics[M_SLIDING_TIME]
    cos_tol = math.cos(heading_tolerance) if heading_tolerance >= 0.0 else -2.0
    stall_checks, stall_every = stall_checkpoints(stall_steps)

    min_clear = metrics[M_MIN_CLEARANCE]
    min_to = int(metrics[M_MIN_CLEARANCE_TO])
    path = metrics[M_PATH_LENGTH]
    max_step = metrics[M_MAX_STEP]
    max_ratio = metrics[M_MAX_STEP_RATIO]
    ratio_step = metrics[M_RATIO_STEP]
    ratio_clearance = metrics[M_RATIO_CLEARANCE]
    max_goal_ratio = metrics[M_MAX_GOAL_RATIO]
    goal_ratio_step = metrics[M_GOAL_RATIO_STEP]
    goal_ratio_distance = metrics[M_GOAL_RATIO_DISTANCE]
    goal_distance = 0.0
    last_clearance = metrics[M_LAST_CLEARANCE]
    last_step = metrics[M_LAST_STEP]
    max_inc = metrics[M_MAX_V_INCREASE]
    flips = int(metrics[M_U_SIGN_CHANGES])
    events = int(metrics[M_EVENTS])
    sum_r2 = metrics[M_SUM_R2]
    sum_w1 = metrics[M_SUM_W1_2]
    sum_w2 = metrics[M_SUM_W2_2]
    sum_w3 = metrics[M_SUM_W3_2]
    n_samples = int(metrics[M_SAMPLES])
    reached_time = metrics[M_REACHED_TIME]
    prev_u = metrics[M_PREV_U]
    prev_V = metrics[M_PREV_V]
    refined = int(metrics[M_REFINED_STEPS])
    min_substep = metrics[M_MIN_SUBSTEP]
    h_last = dt
    status = RUNNING
    dist, nearest = clearance(s[0], s[1], s[2], params, obstacles)
    u, w1, w2, w3, V, hg, xn = derivative(s, params, obstacles, 0.0, 0.0, k1, law)
    # Each pass: check the current state (the law was evaluated there), record it, step.
    while True:
        if not (math.isfinite(V) and math.isfinite(u) and math.isfinite(w1)
                and math.isfinite(w2) and math.isfinite(w3)):
            status = DIVERGED
        p, q, r = body_rates(s[3], s[4], w1, w2, w3)
        if status == RUNNING:
            _peaks(u, w1, w2, w3, p, q, r, metrics)
            n_samples += 1
            sum_r2 += r * r
            sum_w1 += w1 * w1
            sum_w2 += w2 * w2
            sum_w3 += w3 * w3
            if step > 0:
                if V - prev_V > max_inc:
                    max_inc = V - prev_V
                if (u >= 0.0) != (prev_u >= 0.0):
                    flips += 1
            prev_u = u
            prev_V = V
            goal_distance = distance_to_goal(s[0], s[1], s[2], params)
            if stall_steps > 0 and step % stall_every == 0 and reached_time < 0.0:
                # The logit of V at checkpoints, not V itself: with a large k, V is 1.0 to
                # the last bit far from the goal, flat while the vehicle flies on.
                c = step // stall_every
                logit = potential_logit(s[0], s[1], s[2], params, obstacles)
                slot = c % (stall_checks + 1)
                ring[0, slot] = logit
                ring[1, slot] = goal_distance
                ring[2, slot] = path
                ring[3, slot] = sliding_time
                if c >= stall_checks:
                    old = (c - stall_checks) % (stall_checks + 1)
                    if ring[0, old] - logit <= stall_tolerance:
                        status = STALLED
                    else:
                        # Circling (a spurious minimum) while the logit still creeps down.
                        gained = ring[1, old] - goal_distance
                        travelled = path - ring[2, old]
                        slid = sliding_time - ring[3, old]
                        if made_no_progress(gained, travelled, slid,
                                            stall_checks * stall_every * dt):
                            status = NO_PROGRESS
                            metrics[M_WINDOW_PROGRESS] = gained
                            metrics[M_WINDOW_PATH] = travelled
                            metrics[M_WINDOW_SLIDING] = slid
            inside = False
            if goal_distance <= position_tolerance:
                if heading_alignment(s[4], s[5], params) >= cos_tol:
                    inside = True
                    if reached_time < 0.0:
                        reached_time = step * dt
                        metrics[M_ARRIVAL_ATTITUDE] = s[3]
                        metrics[M_ARRIVAL_ATTITUDE + 1] = s[4]
                        metrics[M_ARRIVAL_ATTITUDE + 2] = s[5]
                    if stop_at_goal:
                        status = REACHED
            if status == RUNNING and step >= n_steps:
                status = arrival_status(reached_time, inside)
        if status != RUNNING or step % record_every == 0:
            # r as _record computes it, without its sines and cosines again.
            _store(rows, s, u, w1, w2, w3, V, dist, nearest, r, states, commands, samples)
            rows += 1
        if status != RUNNING:
            break
        # Take the step and check where it lands.
        was_sliding = slide[0]
        if max_halvings > 0:
            for j in range(6):
                k1s[j] = k1[j]
        hg0 = hg
        xn0 = xn
        done = False
        if slide[0] == 0.0:
            # The common step (no sliding, no switch) taken directly; else retaken in full.
            for j in range(6):
                k1s[j] = k1[j]
            done, u, w1, w2, w3, V, hg, xn = _unswitched_step(s, dt, params, obstacles, locate,
                                                              hg0, xn0, k1, nxt, law)
            ev = 0
            if not done:
                for j in range(6):
                    k1[j] = k1s[j]
        if not done:
            ev, u, w1, w2, w3, V, hg, xn = switching_step(s, dt, params, obstacles, locate, slide,
                                                          4, hg0, xn0, k1, k2, k3, k4, tmp, mid,
                                                          kmid, nxt, law)
        cut = max_halvings > 0 and step_too_long(s, nxt, dist, goal_distance)
        if cut:
            # Guarded stepping: retake the step in halves, from what held at s.
            for j in range(6):
                k1[j] = k1s[j]
            slide[0] = was_sliding
            ev, u, w1, w2, w3, V, hg, xn = refined_step(
                s, dt, dist, goal_distance, max_halvings, params, obstacles, locate, slide, hg0,
                xn0, k1, k2, k3, k4, tmp, mid, kmid, cur, trial, k1s, prev, stats, nxt, law)
        events += ev
        # At the guard's floor the step is not completed: the run ends where it got to.
        floor = cut and stats[12] != 0.0
        if not floor:
            if slide[0] != 0.0 or was_sliding != 0.0:
                sliding_time += dt
            step += 1
        ex = nxt[0] - s[0]
        ey = nxt[1] - s[1]
        ez = nxt[2] - s[2]
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
        if cut:
            # The sub-steps are the steps taken: the path and the step checks are theirs.
            path += stats[0]
            if stats[1] > max_step:
                max_step = stats[1]
            if stats[2] > max_ratio:
                max_ratio = stats[2]
                ratio_step = stats[3]
                ratio_clearance = stats[4]
            if stats[5] > max_goal_ratio:
                max_goal_ratio = stats[5]
                goal_ratio_step = stats[6]
                goal_ratio_distance = stats[7]
            if stats[8] < min_clear:
                min_clear = stats[8]
                min_to = int(stats[9])
            refined += 1
            if stats[10] < min_substep:
                min_substep = stats[10]
            h_last = stats[11]
        else:
            h_last = dt
        if not cut and math.isfinite(length):
            path += length
            if length > max_step:
                max_step = length
            # A step longer than its starting clearance may cross an obstacle between samples.
            if dist > 0.0 and length > max_ratio * dist:
                max_ratio = length / dist
                ratio_step = length
                ratio_clearance = dist
            # A step longer than its distance to the goal jumped at (or past) the goal.
            if goal_distance > 0.0 and length > max_goal_ratio * goal_distance:
                max_goal_ratio = length / goal_distance
                goal_ratio_step = length
                goal_ratio_distance = goal_distance
        last_step = length
        last_clearance = dist
        for j in range(6):
            if not cut:
                prev[j] = s[j]  # else refined_step has set prev: where its last sub-step started
            s[j] = nxt[j]
        dist, nearest = clearance(s[0], s[1], s[2], params, obstacles)
        if dist < min_clear:
            min_clear = dist
            min_to = nearest
        if not (math.isfinite(s[0]) and math.isfinite(s[1]) and math.isfinite(s[2])
                and math.isfinite(s[3]) and math.isfinite(s[4]) and math.isfinite(s[5])):
            status = DIVERGED
            # An RK4 stage that lands outside free space, where the law is not defined, makes
            # the step NaN: redo the stages from the previous state and see where they go.
            code, d2, n2, length = _stage_exit(prev, h_last, params, obstacles, k1, k2, tmp, law)
            last_step = length
            if length > max_step:
                max_step = length
            if code != DIVERGED:
                status = code
                nearest = n2
                min_to = n2
                if d2 < min_clear:
                    min_clear = d2
                # The NaN step has no state to show: the last row holds the last state in free
                # space, with the clearance of the point where the step left free space.
                for j in range(6):
                    s[j] = prev[j]
                dist = d2
        elif dist <= 0.0:
            status = COLLIDED if nearest >= 0 else LEFT_WORKSPACE
        elif floor:
            # In free space, where the law is defined: record it there.
            status = STEP_LIMIT
            u, w1, w2, w3, V, hg, xn = derivative(s, params, obstacles, 0.0, 0.0, k1, law)
            _record(rows, s, u, w1, w2, w3, V, dist, nearest, states, commands, samples)
            rows += 1
            break
        if status != RUNNING:
            # Record where the run ended; the law is not defined outside free space.
            nan = math.nan
            _record(rows, s, nan, nan, nan, nan, nan, dist, nearest, states, commands, samples)
            rows += 1
            break
        if step >= step_end:
            break  # end of this chunk; the next one starts by checking this state
    metrics[M_MIN_CLEARANCE] = min_clear
    metrics[M_MIN_CLEARANCE_TO] = min_to
    metrics[M_PATH_LENGTH] = path
    metrics[M_MAX_STEP] = max_step
    metrics[M_MAX_STEP_RATIO] = max_ratio
    metrics[M_RATIO_STEP] = ratio_step
    metrics[M_RATIO_CLEARANCE] = ratio_clearance
    metrics[M_MAX_GOAL_RATIO] = max_goal_ratio
    metrics[M_GOAL_RATIO_STEP] = goal_ratio_step
    metrics[M_GOAL_RATIO_DISTANCE] = goal_ratio_distance
    metrics[M_LAST_CLEARANCE] = last_clearance
    metrics[M_LAST_STEP] = last_step
    metrics[M_MAX_V_INCREASE] = max_inc
    metrics[M_U_SIGN_CHANGES] = flips
    metrics[M_SUM_R2] = sum_r2
    metrics[M_SUM_W1_2] = sum_w1
    metrics[M_SUM_W2_2] = sum_w2
    metrics[M_SUM_W3_2] = sum_w3
    metrics[M_SAMPLES] = n_samples
    metrics[M_REACHED_TIME] = reached_time
    metrics[M_EVENTS] = events
    metrics[M_PREV_U] = prev_u
    metrics[M_PREV_V] = prev_V
    metrics[M_SLIDING] = slide[0]
    metrics[M_SLIDING_TIME] = sliding_time
    metrics[M_REFINED_STEPS] = refined
    metrics[M_MIN_SUBSTEP] = min_substep
    for j in range(6):
        state[j] = s[j]
    return status, step, rows
