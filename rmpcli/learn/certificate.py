"""Stability certificate of a learned leaf: the energy of system (1) must not increase.

For the learned leaf a = -M⁻¹(k∇Φ + ξ_M) - γ ẋ the energy E(x, ẋ) = ½ ẋᵀM(x)ẋ + kΦ(x)
obeys, exactly, dE/dt = -γ ẋᵀMẋ ≤ 0 (METHOD.md §1). The check rolls the leaf out from
sampled starts and, at every recorded state, computes dE/dt = ∇ₓE·ẋ + ∇ẋE·ẍ by automatic
differentiation of E (independently of the analytic ξ_M and ∇Φ the dynamics use). Any
inconsistency between Φ, M, ξ_M and the dynamics — a wrong curvature term, a gradient that
is not Φ's, an indefinite metric — shows up as dE/dt > 0 somewhere.

Value reported: max over states of dE/dt, divided by the largest dissipation γ ẋᵀMẋ seen
(dimensionless; ≤ 0 up to rounding for a correct leaf). Shapes: ``starts`` (N, m) in the
subtask unit; ``dt`` s.
"""

from __future__ import annotations

import numpy as np
import torch

from rmpcli.rmp.learned import LearnedLeaf
from rmpcli.sim.point import rollout

#: the largest relative dE/dt accepted (rounding only: a correct leaf gives ≤ ~1e-12)
ENERGY_RATE_LIMIT = 1e-6


def energy_rate_check(leaf: LearnedLeaf, starts: np.ndarray, dt: float = 0.01, n_steps: int = 300,
                      record_every: int = 3, max_halvings: int = 3) -> dict:
    """{value, limit, passed, n_states}: the relative max dE/dt along rollouts from ``starts``.

    The rollouts use the energy-guarded integrator (at most ``max_halvings`` step halvings) only
    to visit plausible states; dE/dt itself is evaluated analytically at each of them."""
    ro = rollout(leaf.accel, starts, dt=dt, n_steps=n_steps, energy=leaf.energy, record_every=record_every,
                 max_halvings=max_halvings)
    x = torch.as_tensor(ro.x.reshape(-1, ro.x.shape[-1]), dtype=torch.float64)
    xd = torch.as_tensor(ro.xd.reshape(-1, ro.xd.shape[-1]), dtype=torch.float64)
    keep = torch.isfinite(x).all(1) & torch.isfinite(xd).all(1) & (xd.abs().sum(1) > 0)
    x, xd = x[keep].clone().requires_grad_(True), xd[keep].clone().requires_grad_(True)
    if x.shape[0] == 0:
        return {"value": 0.0, "limit": ENERGY_RATE_LIMIT, "passed": True, "n_states": 0}
    with torch.enable_grad():
        e = leaf.energy(x, xd).sum()
        gx, gxd = torch.autograd.grad(e, (x, xd))
    with torch.no_grad():
        a, M = leaf.accel_and_metric(x, xd)
        rate = (gx * xd).sum(-1) + (gxd * a).sum(-1)  # dE/dt, (S,)
        diss = leaf.damping * torch.einsum("bi,bij,bj->b", xd, M, xd)
        value = float(rate.max() / diss.max().clamp_min(torch.finfo(torch.float64).tiny))
    return {"value": value, "limit": ENERGY_RATE_LIMIT, "passed": bool(value <= ENERGY_RATE_LIMIT),
            "n_states": int(x.shape[0])}
