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


def _g1_and_derivative(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """g(u) = (1 − e^{−u})/u and g'(u) = (e^{−u}(1 + u) − 1)/u², accurate down to u = 0.

    The closed form of g' cancels catastrophically for small u; there a Taylor series
    g'(u) = Σ_{k≥1} (−1)^k k u^{k−1}/(k+1)! (terms to k = 9) is used.
    """
    small = 0.5 if u.dtype == torch.float32 else 0.1
    is_small = u < small
    pos = u > 0
    u_pos = torch.where(pos, u, torch.ones_like(u))
    g = torch.where(pos, -torch.expm1(-u_pos) / u_pos, torch.ones_like(u))
    us = torch.where(is_small, torch.ones_like(u), u)
    gp_exact = (torch.exp(-us) * (1.0 + us) - 1.0) / (us * us)
    series = torch.zeros_like(u)
    for k in range(9, 0, -1):  # Horner: Σ c_k u^{k-1}
        series = series * u + ((-1) ** k) * k / math.factorial(k + 1)
    return g, torch.where(is_small, series, gp_exact)


class GoalAttractor:
    """RMPflow's goal attractor in stable form (1): pulls y to ``goal`` (default the origin).

    Potential Φ(y) = gain·(metric_scalar + min_metric)·(1/alpha)·log cosh(alpha‖y − goal‖),
    whose gradient is the soft-normalised direction to the goal,
    ∇Φ = gain·(c + ε)·s(‖y‖)·y/‖y‖ with s(r) = tanh(alpha r) = (1 − e^{−2αr})/(1 + e^{−2αr}).

    Metric (position-only, smooth, positive definite):
        M(y) = c·[(1 − β) û ûᵀ + β I] + min_metric·I,   β = exp(−‖y‖²/(2·metric_length²)),
    i.e. directional (c·û ûᵀ) far from the goal, isotropic c·I near it, floor min_metric·I.
    M's eigenvalue along û is always c + min_metric, so with ẏ = 0 the acceleration is
    exactly a = −gain·s(‖y‖)·û: ``gain`` is the far-field acceleration.

    Force: f = −∇Φ − damping·M ẏ − ξ_M (B = damping·M, as the learned leaves), ξ_M by eq. (2)
    in closed form. Canonically a = −gain·s·û − damping·ẏ − M⁻¹ ξ_M.

    Parameters: ``gain`` (units/s²) far-field acceleration; ``alpha`` (1/units) soft-normalisation
    sharpness (s ≈ 1 beyond ~2/alpha); ``damping`` (1/s) — terminal speed ≈ gain/damping;
    ``metric_scalar`` c (dimensionless priority); ``metric_length`` (units) the radius of the
    isotropic region; ``min_metric`` (dimensionless) metric floor; ``goal`` (m,) or None.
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

    def _grad_potential(self, v: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
        ar = self.alpha * r
        small = ar < 1e-4
        safe = torch.where(small, torch.ones_like(r), r)
        coef = torch.where(small, self.alpha * (1.0 - ar * ar / 3.0), torch.tanh(self.alpha * safe) / safe)
        return (self.gain * (self.metric_scalar + self.min_metric)) * coef[..., None] * v

    def _metric_terms(self, v: torch.Tensor):
        s = (v * v).sum(-1)  # ‖y‖², (B,)
        two_s2 = 2.0 * self.metric_length**2
        beta = torch.exp(-s / two_s2)
        g, gp = _g1_and_derivative(s / two_s2)
        gamma = g / two_s2  # (1 − β)/‖y‖²
        dgamma = gp / (two_s2 * two_s2)  # dγ/d(‖y‖²)
        dbeta = -beta / two_s2  # dβ/d(‖y‖²)
        return s, beta, dbeta, gamma, dgamma

    def metric(self, y: torch.Tensor) -> torch.Tensor:
        """M(y), (B, m, m)."""
        v = self._rel(y)
        _, beta, _, gamma, _ = self._metric_terms(v)
        c, m = self.metric_scalar, v.shape[-1]
        eye = torch.eye(m, dtype=v.dtype, device=v.device)
        return (c * beta + self.min_metric)[:, None, None] * eye + (c * gamma)[:, None, None] * (v[:, :, None] * v[:, None, :])

    def curvature(self, y: torch.Tensor, yd: torch.Tensor) -> torch.Tensor:
        """ξ_M(y, ẏ) of eq. (2), (B, m). With M = c(β I + γ y yᵀ) + εI, β, γ functions of ‖y‖²:
        ξ = c[2β'(y·ẏ) ẏ + (γ‖ẏ‖² − β'‖ẏ‖² + γ'(y·ẏ)²) y]."""
        v = self._rel(y)
        _, _, dbeta, gamma, dgamma = self._metric_terms(v)
        return self._xi(v, yd, dbeta, gamma, dgamma)

    def _xi(self, v, yd, dbeta, gamma, dgamma):
        vy = (v * yd).sum(-1)
        yy = (yd * yd).sum(-1)
        c = self.metric_scalar
        return c * ((2.0 * dbeta * vy)[:, None] * yd + (gamma * yy - dbeta * yy + dgamma * vy * vy)[:, None] * v)

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> NaturalRMP:
        v = self._rel(y)
        s, beta, dbeta, gamma, dgamma = self._metric_terms(v)
        c, m = self.metric_scalar, v.shape[-1]
        eye = torch.eye(m, dtype=v.dtype, device=v.device)
        vvt = v[:, :, None] * v[:, None, :]
        M = (c * beta + self.min_metric)[:, None, None] * eye + (c * gamma)[:, None, None] * vvt
        # M ẏ without the matmul: (cβ + ε) ẏ + cγ (y·ẏ) y
        vy = (v * yd).sum(-1)
        m_yd = (c * beta + self.min_metric)[:, None] * yd + (c * gamma * vy)[:, None] * v
        r = torch.sqrt(s)
        f = -self._grad_potential(v, r) - self.damping * m_yd - self._xi(v, yd, dbeta, gamma, dgamma)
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
        da, smin = self.active_distance, self.min_distance
        sc = s.clamp_min(smin)
        inside = s < da
        h = torch.where(inside, da / sc - 1.0, torch.zeros_like(s))
        dh = torch.where(inside, -da / (sc * sc), torch.zeros_like(s))
        h = torch.where(s < smin, (da / smin - 1.0) - da / smin**2 * (s - smin), h)
        return h, dh

    def potential_1d(self, s: torch.Tensor) -> torch.Tensor:
        h, _ = self._h(s)
        return 0.5 * self.gain * self.active_distance * h * h

    def _switch(self, sd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        v2 = self.switch_velocity**2
        neg = sd < 0
        den = sd * sd + v2
        sig = torch.where(neg, sd * sd / den, torch.zeros_like(sd))
        dsig = torch.where(neg, 2.0 * sd * v2 / (den * den), torch.zeros_like(sd))
        return sig, dsig

    def rmp_1d(self, s: torch.Tensor, sd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Elementwise (f, M, energy) in the clearance coordinate, each shaped like ``s``."""
        h, dh = self._h(s)
        sig, dsig = self._switch(sd)
        w = self.weight * h * h
        dw = 2.0 * self.weight * h * dh
        u = self.epsilon + sig
        G = w * u
        M = w * (u + 0.5 * sd * dsig)
        xi = 0.5 * dw * u * sd * sd
        dphi = self.gain * self.active_distance * h * dh
        f = -dphi - self.damping * G * sd - xi
        energy = 0.5 * G * sd * sd + 0.5 * self.gain * self.active_distance * h * h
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
        lo, up = self.lower.to(y.dtype), self.upper.to(y.dtype)
        return y - lo, up - y

    def potential(self, y: torch.Tensor) -> torch.Tensor:
        sl, su = self._sides(y)
        return (self.potential_1d(sl) + self.potential_1d(su)).sum(-1)

    def _both(self, y, yd):
        sl, su = self._sides(y)
        fl, ml, el = self.rmp_1d(sl, yd)
        fu, mu, eu = self.rmp_1d(su, -yd)
        return fl - fu, ml + mu, (el + eu).sum(-1)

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
