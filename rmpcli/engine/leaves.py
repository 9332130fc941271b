"""Leaf RMPs in natural form (f, M), one leaf-space state at a time, and their energies: each leaf a geometric
dynamical system in the stable form (1) of docs/method.md (general form and units: :func:`barrier_1d`; parameters:
:mod:`rmpcli.engine.registry`; :func:`obstacle_distance` re-exported from :mod:`rmpcli.engine.obstacles`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.metric import MetricNet, metric_row
from rmpcli.engine.obstacles import BOX, CAPSULE, CYLINDER, PLANE, SPHERE, obstacle_distance  # noqa: F401  (re-exported)
from rmpcli.engine.potential import PotentialField, value_grad_row

LOG2 = math.log(2.0)

# goal attractor parameter row: gain, alpha, damping, metric_scalar, metric_length, min_metric
GOAL_GAIN, GOAL_ALPHA, GOAL_DAMP, GOAL_C, GOAL_ELL, GOAL_EPS = range(6)
# barrier parameter row: active_distance, min_distance, weight, gain, damping, epsilon, switch_velocity
BAR_DA, BAR_DMIN, BAR_W, BAR_GAIN, BAR_DAMP, BAR_EPS, BAR_V0 = range(7)


class Learned(NamedTuple):
    """A learned leaf's potential and gains as the kernels take them; its metric network
    (:class:`~rmpcli.engine.metric.MetricNet`) travels apart, where it is evaluated (RMPflow
    evaluates it for a block of states at once)."""

    potential: PotentialField
    has_metric: bool  # False: M = I
    gain: float  # k, subtask units/s² (∇Φ is dimensionless)
    damping: float  # γ, 1/s


# ---------------------------------------------------------------------------------------------
# goal attractor


@njit
def goal_row(v: np.ndarray, yd: np.ndarray, p: np.ndarray, f: np.ndarray, M: np.ndarray) -> float:
    """RMPflow's goal attractor at v = y − goal (m,), ẏ (m,); fills f (m,), M (m, m); returns its energy.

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
def barrier_1d(s: float, sd: float, p: np.ndarray) -> tuple[float, float, float]:
    """(f, M, energy) of the 1-D barrier GDS in a clearance s (rad or m) at rate ṡ, shared by joint limits
    and collision avoidance.

    Every leaf of this module is a geometric dynamical system in the stable form (1) of docs/method.md,
    generalised to a metric G(y, ẏ) that may depend on the velocity (as this one's does):

        M = G + Ξ_G,  Ξ_G = ½ Σ_i ẏ_i ∂G_{:,i}/∂ẏ,
        f = −∇Φ(y) − B(y, ẏ) ẏ − ξ_G,  ξ_G = (Σ_k ∂G/∂y_k ẏ_k) ẏ − ½ ∇_y(ẏᵀ G ẏ),

    with Φ ≥ 0 and B ⪰ 0, so that its energy ½ ẏᵀGẏ + Φ(y) obeys d/dt energy = −ẏᵀBẏ ≤ 0 alone,
    and RMPflow sums the leaves' energies into a Lyapunov function of the whole tree. The tests
    check exactly this identity by finite differences of each leaf's energy, for every leaf type
    of the registry (:mod:`rmpcli.engine.registry`, where the parameters and their units live).
    Units: Cartesian leaves in m (velocities m/s), joint leaves in rad; metrics are dimensionless
    priority weights, so f has units of weight × units/s².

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
def joint_limit_row(q: np.ndarray, qd: np.ndarray, lower: np.ndarray, upper: np.ndarray, p: np.ndarray,
                    f: np.ndarray, mdiag: np.ndarray) -> float:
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
def damping_row(qd: np.ndarray, gain: float, weight: float, f: np.ndarray, mdiag: np.ndarray) -> float:
    """M = weight·I, f = −gain·weight·q̇ (no potential)."""
    e = 0.0
    for i in range(qd.shape[0]):
        f[i] -= gain * weight * qd[i]
        mdiag[i] += weight
        e += 0.5 * weight * qd[i] * qd[i]
    return e


@njit
def velocity_cap_row(qd: np.ndarray, limit: np.ndarray, gain: float, weight: float, max_ratio: float,
                     f: np.ndarray, mdiag: np.ndarray) -> float:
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
def posture_row(q: np.ndarray, qd: np.ndarray, target: np.ndarray, gain: float, damping: float, weight: float,
                f: np.ndarray, mdiag: np.ndarray) -> float:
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


# flat arguments: tests/unit/test_warp.py (outside the engine) calls it with the packed program's columns
@njit
def learned_row(y: np.ndarray, yd: np.ndarray, C: np.ndarray, bias: np.ndarray, tilt: np.ndarray, sigma: float,
                eta: float, has_metric: bool, w: np.ndarray, layers: np.ndarray, mshift: np.ndarray, scale: float,
                clamp: float, eps: float, gain: float, damp: float, f: np.ndarray, M: np.ndarray) -> None:
    """Learned leaf (natural form; potential + Cholesky metric, packed as :class:`Learned`):
    f = −(k∇Φ + ξ_M) − γ M ẏ, M = L Lᵀ (M = I without a metric)."""
    leaf = Learned(PotentialField(C, bias, tilt, sigma, eta), has_metric, gain, damp)
    m = y.shape[0]
    L = np.empty((m, m))
    xi = np.empty(m)
    if has_metric:
        metric_row(y, yd, MetricNet(w, layers, mshift, scale, clamp, eps), True, L, xi)
    learned_rmp(y, yd, leaf, L, xi, f, M)


@njit
def learned_rmp(y: np.ndarray, yd: np.ndarray, leaf: Learned, L: np.ndarray, xi: np.ndarray, f: np.ndarray,
                M: np.ndarray) -> None:
    """:func:`learned_row` given the metric's L (m, m) and ξ_M (m,) at (y, ẏ) (ignored without a
    metric): RMPflow evaluates the networks of a block of states at once (:mod:`~rmpcli.engine.tree`)."""
    m = y.shape[0]
    gain, damp = leaf.gain, leaf.damping
    grad = np.empty(m)
    value_grad_row(y, leaf.potential, grad)
    if not leaf.has_metric:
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
def learned_accel_row(y: np.ndarray, yd: np.ndarray, leaf: Learned, net: MetricNet, a: np.ndarray) -> None:
    """Canonical form of :func:`learned_row` with the metric ``net``: a = −M⁻¹(k∇Φ + ξ_M) − γẏ by two
    triangular solves (:func:`learned_accel_energy_row`, its energy dropped)."""
    learned_accel_energy_row(y, yd, leaf, net, a)


@njit
def learned_energy_row(y: np.ndarray, yd: np.ndarray, leaf: Learned, net: MetricNet) -> float:
    """½ ẏᵀMẏ + kΦ(y) with the metric ``net``."""
    m = y.shape[0]
    L = np.empty((m, m))
    xi = np.empty(m)
    if leaf.has_metric:
        metric_row(y, yd, net, False, L, xi)
    return learned_energy(y, yd, leaf, L)


@njit
def learned_energy(y: np.ndarray, yd: np.ndarray, leaf: Learned, L: np.ndarray) -> float:
    """:func:`learned_energy_row` given the metric's L (m, m) at y (ignored without a metric)."""
    m = y.shape[0]
    grad = np.empty(m)
    pot = value_grad_row(y, leaf.potential, grad)
    ke = 0.0
    if not leaf.has_metric:
        for i in range(m):
            ke += yd[i] * yd[i]
        return 0.5 * ke + leaf.gain * pot
    for j in range(m):
        u = 0.0
        for i in range(m):
            u += L[i, j] * yd[i]
        ke += u * u
    return 0.5 * ke + leaf.gain * pot


@njit
def learned_accel_energy_row(y: np.ndarray, yd: np.ndarray, leaf: Learned, net: MetricNet, a: np.ndarray) -> float:
    """:func:`learned_accel_row` into ``a`` and the energy ½ẏᵀMẏ + kΦ (returned) at the same state,
    sharing one potential and one metric evaluation (the point rollouts need both every step)."""
    m = y.shape[0]
    gain, damp = leaf.gain, leaf.damping
    grad = np.empty(m)
    pot = value_grad_row(y, leaf.potential, grad)
    if not leaf.has_metric:
        ke = 0.0
        for i in range(m):
            a[i] = -gain * grad[i] - damp * yd[i]
            ke += yd[i] * yd[i]
        return 0.5 * ke + gain * pot
    L = np.empty((m, m))
    xi = np.empty(m)
    metric_row(y, yd, net, True, L, xi)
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
