"""Leaf RMPs in natural form (f, M), one leaf-space state at a time, and their energies.

Every leaf is a geometric dynamical system in the stable form (1) of docs/method.md, generalised to
a metric G(y, ẏ) that may depend on the velocity:

    M = G + Ξ_G,  Ξ_G = ½ Σ_i ẏ_i ∂G_{:,i}/∂ẏ,
    f = −∇Φ(y) − B(y, ẏ) ẏ − ξ_G,  ξ_G = (Σ_k ∂G/∂y_k ẏ_k) ẏ − ½ ∇_y(ẏᵀ G ẏ),

with Φ ≥ 0 and B ⪰ 0, so that its energy ½ ẏᵀGẏ + Φ(y) obeys d/dt energy = −ẏᵀBẏ ≤ 0 alone,
and RMPflow sums the leaves' energies into a Lyapunov function of the whole tree. The tests
check exactly this identity by finite differences of each leaf's energy, for every leaf type
of the registry (:mod:`rmpcli.engine.registry`, where the parameters and their units live).

Units: Cartesian leaves in m (velocities m/s), joint leaves in rad; metrics are dimensionless
priority weights, so f has units of weight × units/s².

- :func:`goal_row` RMPflow's goal attractor (y − goal, (m,)); :func:`barrier_1d` the barrier GDS
  in a clearance s > 0 shared by joint limits and collision avoidance; :func:`joint_row` the
  joint-space leaves (limits, damping, velocity caps; diagonal metrics); :func:`learned_row` the
  learned leaf (potential + Cholesky metric); :func:`obstacle_distance` signed distances to
  spheres, capsules, cylinders and boxes with their gradient and curvature ẋᵀ∇²dẋ.
"""

from __future__ import annotations

import math

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.metric import metric_row
from rmpcli.engine.potential import value_grad_row

LOG2 = math.log(2.0)

# goal attractor parameter row: gain, alpha, damping, metric_scalar, metric_length, min_metric
GOAL_GAIN, GOAL_ALPHA, GOAL_DAMP, GOAL_C, GOAL_ELL, GOAL_EPS = range(6)
# barrier parameter row: active_distance, min_distance, weight, gain, damping, epsilon, switch_velocity
BAR_DA, BAR_DMIN, BAR_W, BAR_GAIN, BAR_DAMP, BAR_EPS, BAR_V0 = range(7)
# obstacle shape codes; parameters (16,): sphere c(3) r; capsule p0(3) p1(3) r; cylinder c(3) unit
# axis(3) r half_length; box c(3) half_extents(3) R(9, row-major, columns = box axes in the base frame);
# plane p(3) unit normal(3) (the free side is where the normal points)
SPHERE, CAPSULE, CYLINDER, BOX, PLANE = range(5)


# ---------------------------------------------------------------------------------------------
# goal attractor


@njit
def goal_row(v, yd, p, f, M) -> float:
    """Goal attractor at v = y − goal (m,), ẏ (m,); fills f (m,), M (m, m); returns its energy.

    Φ = gain·(c + ε)·log cosh(α‖v‖)/α; M = c(ℓ²I + v vᵀ)/(ℓ² + ‖v‖²) + εI (directional far from the
    goal, isotropic within ℓ); f = −∇Φ − damping·Mẏ − ξ_M with ξ_M of eq. (2) in closed form."""
    m = v.shape[0]
    gain, alpha, damp = p[GOAL_GAIN], p[GOAL_ALPHA], p[GOAL_DAMP]
    c, ell2, eps = p[GOAL_C], p[GOAL_ELL] ** 2, p[GOAL_EPS]
    s = 0.0
    vy = 0.0
    yy = 0.0
    for i in range(m):
        s += v[i] * v[i]
        vy += v[i] * yd[i]
        yy += yd[i] * yd[i]
    gam = c / (ell2 + s)
    iso = ell2 * gam + eps
    r = max(np.sqrt(s), 1e-30)
    coef = gain * (c + eps) * np.tanh(alpha * r) / r
    g2c = gam * gam / c if c != 0.0 else 0.0
    a1 = -2.0 * ell2 * g2c * vy
    a2 = gam * yy + ell2 * g2c * yy - g2c * vy * vy
    ke = 0.0
    for i in range(m):
        myd = iso * yd[i] + gam * vy * v[i]
        ke += yd[i] * myd
        f[i] = -coef * v[i] - damp * myd - (a1 * yd[i] + a2 * v[i])
        for j in range(m):
            M[i, j] = gam * v[i] * v[j]
        M[i, i] += iso
    z = alpha * np.sqrt(s)
    logcosh = z + np.log1p(np.exp(-2.0 * z)) - LOG2
    return 0.5 * ke + gain * (c + eps) * logcosh / alpha


# ---------------------------------------------------------------------------------------------
# barrier GDS (joint limits, collision avoidance)


@njit
def barrier_1d(s, sd, p):
    """(f, M, energy) of the 1-D barrier GDS in a clearance s (rad or m) at rate ṡ.

    h(s) = max(0, d_a/s − 1), continued linearly below ``min_distance`` (finite, still pushing at
    s ≤ 0); G = weight·h²·(ε + σ(ṡ)), σ = ṡ²/(ṡ² + v₀²) while approaching (ṡ < 0), else 0;
    M = G + ½ṡ ∂G/∂ṡ; Φ = ½·gain·d_a·h²; B = damping·G; ξ = ½ ∂G/∂s ṡ²."""
    da, dmin = p[BAR_DA], p[BAR_DMIN]
    sc = max(s, dmin)
    inv = da / sc
    h = max(inv - 1.0, 0.0)
    dh = -(inv / sc) if h > 0.0 else 0.0
    h = h + dh * (s - sc)
    v2 = p[BAR_V0] * p[BAR_V0]
    neg = min(sd, 0.0)
    n2 = neg * neg
    den = 1.0 / (n2 + v2)
    u = p[BAR_EPS] + n2 * den
    w = p[BAR_W] * h * h
    G = w * u
    M = w * (u + n2 * v2 * den * den)
    gd = p[BAR_GAIN] * da * h
    sd2 = sd * sd
    f = -gd * dh - p[BAR_DAMP] * G * sd - p[BAR_W] * h * dh * u * sd2
    return f, M, 0.5 * (G * sd2 + gd * h)


# ---------------------------------------------------------------------------------------------
# joint-space leaves (identity map, diagonal metrics)


@njit
def joint_limit_row(q, qd, lower, upper, p, f, mdiag) -> float:
    """Adds one barrier per side and joint (clearances q − lower, upper − q) into f, mdiag (n,)."""
    e = 0.0
    for i in range(q.shape[0]):
        f1, m1, e1 = barrier_1d(q[i] - lower[i], qd[i], p)
        f2, m2, e2 = barrier_1d(upper[i] - q[i], -qd[i], p)
        f[i] += f1 - f2
        mdiag[i] += m1 + m2
        e += e1 + e2
    return e


@njit
def damping_row(qd, gain, weight, f, mdiag) -> float:
    """M = weight·I, f = −gain·weight·q̇ (no potential)."""
    e = 0.0
    for i in range(qd.shape[0]):
        f[i] -= gain * weight * qd[i]
        mdiag[i] += weight
        e += 0.5 * weight * qd[i] * qd[i]
    return e


@njit
def velocity_cap_row(qd, limit, gain, weight, max_ratio, f, mdiag) -> float:
    """M = weight·I, f_i = −weight·gain·b(z_i)·q̇_i, z = |q̇_i|/limit_i, b = z²/max(1 − z², 1 − max_ratio²)."""
    e = 0.0
    floor = 1.0 - max_ratio * max_ratio
    for i in range(qd.shape[0]):
        z2 = (qd[i] / limit[i]) ** 2
        b = z2 / max(1.0 - z2, floor)
        f[i] -= weight * gain * b * qd[i]
        mdiag[i] += weight
        e += 0.5 * weight * qd[i] * qd[i]
    return e


@njit
def posture_row(q, qd, target, gain, damping, weight, f, mdiag) -> float:
    """A null-space preference for a joint posture: M = weight·I, f = −weight·(gain·(q − q*) + damping·q̇)
    (``target`` q* (n,) rad, ``gain`` 1/s², ``damping`` 1/s); energy ½·weight·(|q̇|² + gain·|q − q*|²)."""
    e = 0.0
    for i in range(qd.shape[0]):
        dq = q[i] - target[i]
        f[i] -= weight * (gain * dq + damping * qd[i])
        mdiag[i] += weight
        e += 0.5 * weight * (qd[i] * qd[i] + gain * dq * dq)
    return e


# ---------------------------------------------------------------------------------------------
# learned leaf


@njit
def learned_row(y, yd, C, bias, tilt, sigma, eta, has_metric, w, layers, mshift, scale, clamp, eps, gain, damp,
                f, M) -> None:
    """Learned leaf (natural form): f = −(k∇Φ + ξ_M) − γ M ẏ, M = L Lᵀ (M = I without a metric)."""
    m = y.shape[0]
    L = np.empty((m, m))
    xi = np.empty(m)
    if has_metric:
        metric_row(y, yd, w, layers, mshift, scale, clamp, eps, True, L, xi)
    learned_rmp(y, yd, C, bias, tilt, sigma, eta, has_metric, L, xi, gain, damp, f, M)


@njit
def learned_rmp(y, yd, C, bias, tilt, sigma, eta, has_metric, L, xi, gain, damp, f, M) -> None:
    """:func:`learned_row` given the metric's L (m, m) and ξ_M (m,) at (y, ẏ) (ignored without a
    metric): RMPflow evaluates the networks of a block of states at once (:mod:`~rmpcli.engine.tree`)."""
    m = y.shape[0]
    grad = np.empty(m)
    value_grad_row(y, C, bias, tilt, sigma, eta, grad)
    if not has_metric:
        for i in range(m):
            f[i] = -gain * grad[i] - damp * yd[i]
            for j in range(m):
                M[i, j] = 1.0 if i == j else 0.0
        return
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(m):
                s += L[i, k] * L[j, k]
            M[i, j] = s
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += M[i, j] * yd[j]
        f[i] = -(gain * grad[i] + xi[i]) - damp * s


@njit
def learned_accel_row(y, yd, C, bias, tilt, sigma, eta, has_metric, w, layers, mshift, scale, clamp, eps, gain, damp,
                      a) -> None:
    """Canonical form of :func:`learned_row`: a = −M⁻¹(k∇Φ + ξ_M) − γẏ by two triangular solves
    (:func:`learned_accel_energy_row`, its energy dropped)."""
    learned_accel_energy_row(y, yd, C, bias, tilt, sigma, eta, has_metric, w, layers, mshift, scale, clamp, eps, gain,
                             damp, a)


@njit
def learned_energy_row(y, yd, C, bias, tilt, sigma, eta, has_metric, w, layers, mshift, scale, clamp, eps,
                       gain) -> float:
    """½ ẏᵀMẏ + kΦ(y)."""
    m = y.shape[0]
    L = np.empty((m, m))
    xi = np.empty(m)
    if has_metric:
        metric_row(y, yd, w, layers, mshift, scale, clamp, eps, False, L, xi)
    return learned_energy(y, yd, C, bias, tilt, sigma, eta, has_metric, L, gain)


@njit
def learned_energy(y, yd, C, bias, tilt, sigma, eta, has_metric, L, gain) -> float:
    """:func:`learned_energy_row` given the metric's L (m, m) at y (ignored without a metric)."""
    m = y.shape[0]
    grad = np.empty(m)
    pot = value_grad_row(y, C, bias, tilt, sigma, eta, grad)
    ke = 0.0
    if not has_metric:
        for i in range(m):
            ke += yd[i] * yd[i]
        return 0.5 * ke + gain * pot
    for j in range(m):
        u = 0.0
        for i in range(m):
            u += L[i, j] * yd[i]
        ke += u * u
    return 0.5 * ke + gain * pot


# ---------------------------------------------------------------------------------------------
# obstacles: signed distance (negative inside), its unit gradient and ẋᵀ∇²d ẋ (m/s²)


@njit
def _norm3(v) -> float:
    return np.sqrt(max(v[0] * v[0] + v[1] * v[1] + v[2] * v[2], 2.2250738585072014e-308))


@njit
def _dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def obstacle_distance(shape, p, x, xd, grad):
    """(d, curvature) of point x (3,) base frame m moving at ẋ (3,) m/s; ∇d into ``grad`` (3,).

    Where the distance is only piecewise smooth (box, cylinder), the gradient and Hessian are
    those of the closest feature (face, edge, corner, rim, cap; inside: the nearest face)."""
    if shape == SPHERE:
        v = x - p[0:3]
        r = _norm3(v)
        grad[:] = v / r
        ud = _dot3(grad, xd)
        return r - p[3], (_dot3(xd, xd) - ud * ud) / r
    if shape == CAPSULE:
        e = p[3:6] - p[0:3]
        ell2 = max(_dot3(e, e), 2.2250738585072014e-308)
        rel = x - p[0:3]
        s_raw = _dot3(rel, e) / ell2
        s = min(max(s_raw, 0.0), 1.0)
        v = rel - s * e
        r = _norm3(v)
        grad[:] = v / r
        xe = xd.copy()
        if 0.0 < s_raw < 1.0:  # in the slab the distance is to a line: Hessian (P − u uᵀ)/r, P = I − ê êᵀ
            eh = e / np.sqrt(ell2)
            xe -= _dot3(xd, eh) * eh
        ud = _dot3(grad, xd)
        return r - p[6], (_dot3(xe, xe) - ud * ud) / r
    if shape == PLANE:  # d = n·(x − p): ∇d = n, ∇²d = 0 (negative on the far side)
        grad[:] = p[3:6]
        return _dot3(p[3:6], x - p[0:3]), 0.0
    if shape == CYLINDER:
        ax = p[3:6]
        v = x - p[0:3]
        a = _dot3(v, ax)
        wv = v - a * ax
        rho = _norm3(wv)
        w = wv / rho
        sg = -1.0 if a < 0.0 else 1.0
        dr = rho - p[6]
        da = abs(a) - p[7]
        w_xd = _dot3(w, xd)
        a_xd = _dot3(ax, xd)
        p_xd2 = _dot3(xd, xd) - a_xd * a_xd
        if dr > 0.0 and da > 0.0:  # rim: d = √(dr² + da²)
            d = np.sqrt(dr * dr + da * da)
            grad[:] = (dr * w + (da * sg) * ax) / d
            f_curv = w_xd * w_xd + a_xd * a_xd + dr * (p_xd2 - w_xd * w_xd) / rho
            return d, (f_curv - _dot3(grad, xd) ** 2) / d
        if dr >= da:  # side: d = ρ − R, ∇²d = (P − w wᵀ)/ρ
            grad[:] = w
            return dr, (p_xd2 - w_xd * w_xd) / rho
        grad[:] = sg * ax  # cap: ∇²d = 0
        return da, 0.0
    # box
    R = p[6:15]
    pl = np.empty(3)
    pd = np.empty(3)
    for i in range(3):  # local coordinates Rᵀ(x − c), Rᵀẋ
        pl[i] = R[i] * (x[0] - p[0]) + R[3 + i] * (x[1] - p[1]) + R[6 + i] * (x[2] - p[2])
        pd[i] = R[i] * xd[0] + R[3 + i] * xd[1] + R[6 + i] * xd[2]
    sgn = np.empty(3)
    q = np.empty(3)
    outside = False
    for i in range(3):
        sgn[i] = -1.0 if pl[i] < 0.0 else 1.0
        q[i] = abs(pl[i]) - p[3 + i]
        if q[i] > 0.0:
            outside = True
    gl = np.zeros(3)
    if outside:
        qp = np.maximum(q, 0.0)
        d = _norm3(qp)
        gl[:] = sgn * qp / d
        s = 0.0
        for i in range(3):
            if q[i] > 0.0:
                s += pd[i] * pd[i]
        curv = (s - _dot3(gl, pd) ** 2) / d
    else:
        k = 0
        for i in range(1, 3):
            if q[i] > q[k]:
                k = i
        d = q[k]
        gl[k] = sgn[k]
        curv = 0.0
    for i in range(3):
        grad[i] = R[3 * i] * gl[0] + R[3 * i + 1] * gl[1] + R[3 * i + 2] * gl[2]
    return d, curv


@njit
def learned_accel_energy_row(y, yd, C, bias, tilt, sigma, eta, has_metric, w, layers, mshift, scale, clamp, eps,
                             gain, damp, a) -> float:
    """:func:`learned_accel_row` into ``a`` and the energy ½ẏᵀMẏ + kΦ (returned) at the same state,
    sharing one potential and one metric evaluation (the point rollouts need both every step)."""
    m = y.shape[0]
    grad = np.empty(m)
    pot = value_grad_row(y, C, bias, tilt, sigma, eta, grad)
    if not has_metric:
        ke = 0.0
        for i in range(m):
            a[i] = -gain * grad[i] - damp * yd[i]
            ke += yd[i] * yd[i]
        return 0.5 * ke + gain * pot
    L = np.empty((m, m))
    xi = np.empty(m)
    metric_row(y, yd, w, layers, mshift, scale, clamp, eps, True, L, xi)
    z = np.empty(m)
    for i in range(m):  # L z = k∇Φ + ξ
        s = gain * grad[i] + xi[i]
        for k in range(i):
            s -= L[i, k] * z[k]
        z[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):  # Lᵀ a' = z
        s = z[i]
        for k in range(i + 1, m):
            s -= L[k, i] * a[k]
        a[i] = s / L[i, i]
    ke = 0.0
    for j in range(m):
        u = 0.0
        for i in range(m):
            u += L[i, j] * yd[i]
        ke += u * u
    for i in range(m):
        a[i] = -a[i] - damp * yd[i]
    return 0.5 * ke + gain * pot
