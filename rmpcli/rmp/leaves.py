"""Leaf RMPs in natural form, batched: ``leaf(y, yd) -> NaturalRMP(f (B, m), M (B, m, m))``.

``y``, ``yd`` (B, m) are the leaf-space position and velocity produced by the leaf's task map
(units: m for Cartesian leaves, rad for joint leaves; velocities per second). Metrics are
dimensionless priority weights, so ``f`` has units of weight × units/s².

Every leaf is a geometric dynamical system (GDS, Cheng et al. 2018 §5) in the stable form (1)
of METHOD.md, generalised to a metric G(y, ẏ) that may depend on the velocity:

    M = G + Ξ_G,  Ξ_G = ½ Σ_i ẏ_i ∂G_{:,i}/∂ẏ,
    f = −∇Φ(y) − B(y, ẏ) ẏ − ξ_G,  ξ_G = (Σ_k ∂G/∂y_k ẏ_k) ẏ − ½ ∇_y(ẏᵀ G ẏ)

with Φ ≥ 0 and B positive semi-definite. For a position-only metric Ξ_G = 0 and ξ_G is eq.
(2). Then ``energy(y, yd) = ½ ẏᵀ G ẏ + Φ(y)`` obeys d/dt energy = −ẏᵀ B ẏ ≤ 0 for the leaf alone,
and RMPflow sums the leaves' energies into a Lyapunov function of the whole tree (tree.energy).

Each class documents its parameters with units, has ``params()`` (a JSON-able dict with a
``type`` key from :data:`LEAF_TYPES`), ``energy(y, yd)`` (B,) and, where it has one,
``potential(y)`` (B,).
"""

from __future__ import annotations

import math

import torch

from rmpcli.rmp.core import NaturalRMP
from rmpcli.rmp.learned import LearnedLeaf


def _f(v) -> float:
    return float(v)


def _vec(v) -> torch.Tensor:
    return v.detach().to(torch.float64) if isinstance(v, torch.Tensor) else torch.as_tensor(v, dtype=torch.float64)


def _diag(v: torch.Tensor) -> torch.Tensor:
    return torch.diag_embed(v)


# ---------------------------------------------------------------------------------------------
# goal attractor


class GoalAttractor:
    """RMPflow's goal attractor in stable form (1): pulls y to ``goal`` (default the origin).

    Potential Φ(y) = gain·(metric_scalar + min_metric)·(1/alpha)·log cosh(alpha‖y − goal‖),
    whose gradient is the soft-normalised direction to the goal,
    ∇Φ = gain·(c + ε)·s(‖y‖)·y/‖y‖ with s(r) = tanh(alpha r) = (1 − e^{−2αr})/(1 + e^{−2αr}).

    Metric (position-only, smooth, positive definite), with ℓ = ``metric_length``:
        M(y) = c·[(1 − β) û ûᵀ + β I] + min_metric·I,   β = ℓ²/(ℓ² + ‖y‖²),
             = c·(ℓ² I + y yᵀ)/(ℓ² + ‖y‖²) + min_metric·I,
    i.e. directional (c·û ûᵀ) far from the goal, isotropic c·I near it, floor min_metric·I.
    (RMPflow blends with a Gaussian β; this rational β gives the same picture with a closed-
    form, cancellation-free curvature term at ‖y‖ → 0, in float32 too.) M's eigenvalue along
    û is always c + min_metric, so with ẏ = 0 the acceleration is exactly
    a = −gain·s(‖y‖)·û: ``gain`` is the far-field acceleration.

    Force: f = −∇Φ − damping·M ẏ − ξ_M (B = damping·M, as the learned leaves), with ξ_M of
    eq. (2) in closed form. Canonically a = −gain·s·û − damping·ẏ − M⁻¹ ξ_M.

    Parameters: ``gain`` (units/s²) far-field acceleration; ``alpha`` (1/units) soft-normalisation
    sharpness (s ≈ 1 beyond ~2/alpha); ``damping`` (1/s) — terminal speed ≈ gain/damping;
    ``metric_scalar`` c (dimensionless priority); ``metric_length`` ℓ (units) the radius of the
    isotropic region (β = ½ at ‖y‖ = ℓ); ``min_metric`` ε (dimensionless) metric floor;
    ``goal`` (m,) leaf coordinates, or None for the origin.
    """

    def __init__(self, gain: float = 2.0, alpha: float = 10.0, damping: float = 4.0, metric_scalar: float = 1.0,
                 metric_length: float = 0.1, min_metric: float = 0.05, goal=None) -> None:
        if metric_length <= 0 or alpha <= 0 or metric_scalar < 0 or min_metric < 0 or metric_scalar + min_metric <= 0:
            raise ValueError("goal_attractor needs alpha > 0, metric_length > 0, metric_scalar, min_metric ≥ 0 "
                             "and metric_scalar + min_metric > 0")
        self.gain, self.alpha, self.damping = _f(gain), _f(alpha), _f(damping)
        self.metric_scalar, self.metric_length, self.min_metric = _f(metric_scalar), _f(metric_length), _f(min_metric)
        self.goal = None if goal is None else _vec(goal)

    def params(self) -> dict:
        return {"type": "goal_attractor", "gain": self.gain, "alpha": self.alpha, "damping": self.damping,
                "metric_scalar": self.metric_scalar, "metric_length": self.metric_length,
                "min_metric": self.min_metric, "goal": None if self.goal is None else self.goal.tolist()}

    def _rel(self, y: torch.Tensor) -> torch.Tensor:
        return y if self.goal is None else y - self.goal.to(y.dtype)

    def potential(self, y: torch.Tensor) -> torch.Tensor:
        """Φ(y), (B,), units²/s² per unit metric."""
        z = self.alpha * torch.sqrt((self._rel(y) ** 2).sum(-1))
        logcosh = z + torch.nn.functional.softplus(-2.0 * z) - math.log(2.0)
        return self.gain * (self.metric_scalar + self.min_metric) * logcosh / self.alpha

    def _grad_coef(self, s: torch.Tensor) -> torch.Tensor:
        """gain·(c + ε)·tanh(α r)/r with r² = s (B,); r is floored at 1e-30, where tanh(αr)/r = α."""
        r = torch.sqrt(s).clamp_min(1e-30)
        return (self.gain * (self.metric_scalar + self.min_metric)) * torch.tanh(self.alpha * r) / r

    def metric(self, y: torch.Tensor) -> torch.Tensor:
        """M(y), (B, m, m)."""
        v = self._rel(y)
        ell2 = self.metric_length**2
        gam = self.metric_scalar / (ell2 + (v * v).sum(-1))  # c/(ℓ² + r²)
        eye = torch.eye(v.shape[-1], dtype=v.dtype, device=v.device)
        vvt = v[:, :, None] * v[:, None, :]
        return (ell2 * gam + self.min_metric)[:, None, None] * eye + gam[:, None, None] * vvt

    def curvature(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        """ξ_M(y, ẏ) of eq. (2), (B, m). With γ = c/(ℓ² + ‖y‖²), M = γ(ℓ² I + y yᵀ) + εI:
        ξ = −(2ℓ²/c) γ² (y·ẏ) ẏ + (γ‖ẏ‖² + (ℓ²/c) γ² ‖ẏ‖² − γ²(y·ẏ)²/c) y."""
        v = self._rel(y)
        gam = self.metric_scalar / (self.metric_length**2 + (v * v).sum(-1))
        return self._xi(v, yd, gam, (v * yd).sum(-1), (yd * yd).sum(-1))

    def _xi(self, v, yd, gam, vy, yy):
        c, ell2 = self.metric_scalar, self.metric_length**2
        if c == 0.0:
            return torch.zeros_like(v)
        g2c = gam * gam / c
        return (-2.0 * ell2 * g2c * vy)[:, None] * yd + (gam * yy + ell2 * g2c * yy - g2c * vy * vy)[:, None] * v

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> NaturalRMP:
        v = self._rel(y)
        s = (v * v).sum(-1)
        ell2 = self.metric_length**2
        gam = self.metric_scalar / (ell2 + s)
        iso = ell2 * gam + self.min_metric  # (B,) eigenvalue across û
        eye = torch.eye(v.shape[-1], dtype=v.dtype, device=v.device)
        M = iso[:, None, None] * eye + gam[:, None, None] * (v[:, :, None] * v[:, None, :])
        vy = (v * yd).sum(-1)
        m_yd = iso[:, None] * yd + (gam * vy)[:, None] * v  # M ẏ without a matmul
        f = -self._grad_coef(s)[:, None] * v - self.damping * m_yd - self._xi(v, yd, gam, vy, (yd * yd).sum(-1))
        return NaturalRMP(f, M)

    def energy(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        """½ ẏᵀ M(y) ẏ + Φ(y), (B,)."""
        m_yd = torch.einsum("bij,bj->bi", self.metric(y), yd)
        return 0.5 * (yd * m_yd).sum(-1) + self.potential(y)


# ---------------------------------------------------------------------------------------------
# barrier GDS shared by the joint-limit and collision leaves (elementwise in the last axis)


class _Barrier:
    """1-D barrier GDS in a clearance s > 0 (distance to a joint limit or to an obstacle).

    h(s) = max(0, d_a/s − 1) (dimensionless; 0 beyond ``active_distance`` d_a, ∞ at contact),
    continued linearly below ``min_distance`` so that it stays finite and keeps pushing when
    s ≤ 0 (penetration or a violated limit).

    - Metric G(s, ṡ) = weight·h(s)²·(epsilon + σ(ṡ)),  σ(ṡ) = ṡ²/(ṡ² + v₀²) for ṡ < 0 else 0:
      active only within d_a and while approaching (ṡ < 0), ``epsilon``·weight·h² otherwise;
      σ is C¹, saturates at 1 for fast approach; v₀ = ``switch_velocity``.
    - Inertia M = G + Ξ_G = weight·h²·(epsilon + σ + ½ ṡ σ'(ṡ)) ≥ epsilon·weight·h² ≥ 0.
    - Potential Φ(s) = ½·gain·d_a·h(s)²: repulsive force −Φ' = gain·d_a·h·d_a/s² (> 0).
    - Damping B = damping·G (acts on approach), curvature ξ_G = ½ ∂G/∂s ṡ².
    """

    def __init__(self, active_distance: float, min_distance: float, weight: float, gain: float, damping: float,
                 epsilon: float, switch_velocity: float) -> None:
        if not 0 < min_distance < active_distance:
            raise ValueError(f"need 0 < min_distance ({min_distance}) < active_distance ({active_distance})")
        if switch_velocity <= 0 or weight < 0 or gain < 0 or damping < 0 or epsilon < 0:
            raise ValueError("need switch_velocity > 0 and weight, gain, damping, epsilon ≥ 0")
        self.active_distance, self.min_distance = _f(active_distance), _f(min_distance)
        self.weight, self.gain, self.damping = _f(weight), _f(gain), _f(damping)
        self.epsilon, self.switch_velocity = _f(epsilon), _f(switch_velocity)

    def _params(self) -> dict:
        return {"active_distance": self.active_distance, "min_distance": self.min_distance, "weight": self.weight,
                "gain": self.gain, "damping": self.damping, "epsilon": self.epsilon,
                "switch_velocity": self.switch_velocity}

    def _h(self, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """h(s) and h'(s), elementwise; linear continuation below min_distance."""
        sc = s.clamp_min(self.min_distance)
        inv = self.active_distance / sc
        h = (inv - 1.0).clamp_min(0.0)  # 0 for s ≥ d_a
        dh = -(inv / sc) * (h > 0)
        return h + dh * (s - sc), dh  # s − sc ≠ 0 only below min_distance, where dh is constant

    def potential_1d(self, s: torch.Tensor) -> torch.Tensor:
        h, _ = self._h(s)
        return 0.5 * self.gain * self.active_distance * h * h

    def rmp_1d(self, s: torch.Tensor, sd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Elementwise (f, M, energy) in the clearance coordinate, each shaped like ``s``."""
        h, dh = self._h(s)
        v2 = self.switch_velocity**2
        neg = sd.clamp_max(0.0)  # ṡ while approaching, else 0
        n2 = neg * neg
        den = 1.0 / (n2 + v2)
        u = self.epsilon + n2 * den  # ε + σ(ṡ)
        w = self.weight * h * h
        G = w * u
        M = w * (u + n2 * v2 * den * den)  # G + ½ ṡ ∂G/∂ṡ, ½ ṡ σ' = ṡ² v₀²/(ṡ² + v₀²)² on approach
        gd = self.gain * self.active_distance * h
        sd2 = sd * sd
        # f = −Φ' − damping·G·ṡ − ½ (∂G/∂s) ṡ²,  ∂G/∂s = 2·weight·h·h'·u
        f = -gd * dh - self.damping * G * sd - self.weight * h * dh * u * sd2
        energy = 0.5 * (G * sd2 + gd * h)
        return f, M, energy


class JointLimit(_Barrier):
    """RMPflow-style joint-limit RMP on joint coordinate(s) y (B, m) (rad or m), m = len(lower).

    One barrier GDS (:class:`_Barrier`) per side, in the clearances s = y − lower and
    s = upper − y: metric growing as the joint nears a limit, switched off (to ``epsilon``·
    weight·h²) when moving away; acceleration pushing away from the limit. Diagonal metric.

    Parameters: ``lower``, ``upper`` (m,) or scalars (rad); ``active_distance`` (rad) the
    buffer inside each limit where the leaf acts; ``min_distance`` (rad) where the barrier
    stops steepening; ``weight`` (dimensionless); ``gain`` (rad/s²) barrier strength;
    ``damping`` (1/s); ``epsilon`` (dimensionless) metric left when moving away;
    ``switch_velocity`` (rad/s) approach speed at which the metric is half on.
    """

    def __init__(self, lower, upper, active_distance: float = 0.2, min_distance: float = 1e-3,
                 weight: float = 1.0, gain: float = 1.0, damping: float = 10.0, epsilon: float = 0.1,
                 switch_velocity: float = 0.1) -> None:
        super().__init__(active_distance, min_distance, weight, gain, damping, epsilon, switch_velocity)
        self.lower, self.upper = _vec(lower).reshape(-1), _vec(upper).reshape(-1)
        if bool((self.upper <= self.lower).any()):
            raise ValueError("joint_limit needs upper > lower")

    def params(self) -> dict:
        return {"type": "joint_limit", "lower": self.lower.tolist(), "upper": self.upper.tolist(), **self._params()}

    def _sides(self, y):
        """Clearances to both limits in one tensor (B, 2m): [y − lower, upper − y]."""
        return torch.cat([y - self.lower.to(y.dtype), self.upper.to(y.dtype) - y], -1)

    def potential(self, y: torch.Tensor) -> torch.Tensor:
        return self.potential_1d(self._sides(y)).sum(-1)

    def _both(self, y, yd):
        m = y.shape[-1]
        f, mm, e = self.rmp_1d(self._sides(y), torch.cat([yd, -yd], -1))
        return f[:, :m] - f[:, m:], mm[:, :m] + mm[:, m:], e.sum(-1)

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> NaturalRMP:
        f, m, _ = self._both(y, yd)
        return NaturalRMP(f, _diag(m))

    def energy(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        return self._both(y, yd)[2]


class CollisionAvoidance(_Barrier):
    """RMPflow-style obstacle RMP on a clearance y (B, 1) from :class:`~rmpcli.rmp.taskmaps.SphereDistance` (m).

    Barrier GDS (:class:`_Barrier`) in s = y: barrier potential in the distance, metric active
    only within ``active_distance`` and when approaching (ẏ < 0), damping on approach.

    Parameters: ``active_distance`` (m); ``min_distance`` (m) where the barrier stops
    steepening (it keeps pushing out at penetration); ``weight`` (dimensionless); ``gain``
    (m/s²); ``damping`` (1/s); ``epsilon`` (dimensionless); ``switch_velocity`` (m/s).
    """

    def __init__(self, active_distance: float = 0.1, min_distance: float = 1e-3, weight: float = 1.0,
                 gain: float = 1.0, damping: float = 10.0, epsilon: float = 0.1, switch_velocity: float = 0.1) -> None:
        super().__init__(active_distance, min_distance, weight, gain, damping, epsilon, switch_velocity)

    def params(self) -> dict:
        return {"type": "collision", **self._params()}

    def potential(self, y: torch.Tensor) -> torch.Tensor:
        return self.potential_1d(y).sum(-1)

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> NaturalRMP:
        f, m, _ = self.rmp_1d(y, yd)
        return NaturalRMP(f, _diag(m))

    def energy(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        return self.rmp_1d(y, yd)[2].sum(-1)


# ---------------------------------------------------------------------------------------------
# damping and velocity cap (joint space, identity map)


class Damping:
    """Joint damping: M = weight·I, f = −gain·M ẏ (no potential; B = gain·weight·I).

    Keeps the root metric positive definite. ``gain`` (1/s); ``weight`` (dimensionless).
    """

    def __init__(self, gain: float = 1.0, weight: float = 0.01) -> None:
        if weight <= 0 or gain < 0:
            raise ValueError("damping needs weight > 0 and gain ≥ 0")
        self.gain, self.weight = _f(gain), _f(weight)

    def params(self) -> dict:
        return {"type": "damping", "gain": self.gain, "weight": self.weight}

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> NaturalRMP:
        m = y.shape[-1]
        eye = torch.eye(m, dtype=y.dtype, device=y.device).expand(y.shape[0], m, m)
        return NaturalRMP(-(self.gain * self.weight) * yd, self.weight * eye)

    def potential(self, y: torch.Tensor) -> torch.Tensor:
        return y.new_zeros(y.shape[0])

    def energy(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        return 0.5 * self.weight * (yd * yd).sum(-1)


class VelocityCap:
    """Velocity-dependent damping that grows without bound as |ẏ_i| approaches ``limit``.

    M = weight·I (constant), f_i = −weight·gain·b(z_i)·ẏ_i with z_i = |ẏ_i|/limit_i and
    b(z) = z²/max(1 − z², 1 − max_ratio²): negligible at low speed, ~gain/(2(1 − z)) near the cap.
    Purely dissipative (B ≥ 0, constant metric), so it preserves stability exactly.
    ``limit`` (m,) or scalar (rad/s); ``gain`` (1/s); ``weight`` (dimensionless); ``max_ratio``
    (dimensionless, < 1) where b stops growing.
    """

    def __init__(self, limit, gain: float = 10.0, weight: float = 0.01, max_ratio: float = 0.99) -> None:
        self.limit = _vec(limit).reshape(-1)
        if bool((self.limit <= 0).any()) or not 0 < max_ratio < 1 or weight <= 0 or gain < 0:
            raise ValueError("velocity_cap needs limit > 0, 0 < max_ratio < 1, weight > 0, gain ≥ 0")
        self.gain, self.weight, self.max_ratio = _f(gain), _f(weight), _f(max_ratio)

    def params(self) -> dict:
        return {"type": "velocity_cap", "limit": self.limit.tolist(), "gain": self.gain, "weight": self.weight,
                "max_ratio": self.max_ratio}

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> NaturalRMP:
        m = y.shape[-1]
        z2 = (yd / self.limit.to(y.dtype)) ** 2
        b = z2 / (1.0 - z2).clamp_min(1.0 - self.max_ratio**2)
        eye = torch.eye(m, dtype=y.dtype, device=y.device).expand(y.shape[0], m, m)
        return NaturalRMP(-(self.weight * self.gain) * b * yd, self.weight * eye)

    def potential(self, y: torch.Tensor) -> torch.Tensor:
        return y.new_zeros(y.shape[0])

    def energy(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        return 0.5 * self.weight * (yd * yd).sum(-1)


# ---------------------------------------------------------------------------------------------
# learned leaf


class LearnedAdapter:
    """Wraps :class:`rmpcli.rmp.learned.LearnedLeaf` (canonical (a, M)) as a natural RMP (M a, M).

    The learned leaf is already in form (1) with a position-only metric (ξ_M included, B = γ_d M).
    Its tensors must have the dtype of the states it is evaluated on.
    """

    def __init__(self, leaf: LearnedLeaf) -> None:
        self.leaf = leaf

    def params(self) -> dict:
        pot = self.leaf.potential
        return {"type": "learned", "gain": float(self.leaf.gain), "damping": float(self.leaf.damping),
                "dim": int(pot.dim), "n_centers": int(pot.centers.shape[0]), "has_metric": self.leaf.metric is not None}

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> NaturalRMP:
        a, M = self.leaf.accel_and_metric(y, yd)
        return NaturalRMP((M @ a[..., None])[..., 0], M)

    def potential(self, y: torch.Tensor) -> torch.Tensor:
        return self.leaf.gain * self.leaf.potential.value(y)

    def energy(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        return self.leaf.energy(y, yd)


LEAF_TYPES: dict[str, type] = {
    "goal_attractor": GoalAttractor,
    "joint_limit": JointLimit,
    "collision": CollisionAvoidance,
    "damping": Damping,
    "velocity_cap": VelocityCap,
    "learned": LearnedAdapter,
}


def leaf_from_params(p: dict):
    """Build a hand-designed leaf from its ``params()`` dict (learned leaves need their artifacts)."""
    kw = dict(p)
    kind = kw.pop("type")
    if kind not in LEAF_TYPES:
        raise ValueError(f"unknown leaf type {kind!r}; known: {sorted(LEAF_TYPES)}")
    if kind == "learned":
        raise ValueError("learned leaves are built from their fitted artifacts, not from params()")
    return LEAF_TYPES[kind](**kw)
