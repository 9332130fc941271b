"""The learned leaf RMP in the stable form (1) of METHOD.md.

    a = M(x)⁻¹ ( -k ∇Φ(x) - B(x) ẋ - ξ_M(x, ẋ) ),  B = γ_d M   =>   a = -M⁻¹(k∇Φ + ξ_M) - γ_d ẋ

Shapes: ``x``, ``xd`` (B, m) subtask position (units) and velocity (units/s); returns the
acceleration (B, m) in units/s² and the metric M (B, m, m). ``gain`` k (units/s²) scales the
dimensionless potential gradient into an acceleration; ``damping`` γ_d is in 1/s. The
terminal speed along the demonstration is ≈ k/γ_d, so ``k = γ_d · v_demo`` reproduces the
demonstrations' mean speed (timing itself is not learned).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from rmpcli.learn.metric import CholeskyMetric, curvature, metric_from_cholesky, solve_metric
from rmpcli.learn.potential import Potential


@dataclass
class LearnedLeaf:
    potential: Potential
    metric: CholeskyMetric | None  # None = identity metric (potential-only ablation)
    gain: float
    damping: float

    def accel_and_metric(self, x: torch.Tensor, xd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        g = self.gain * self.potential.grad(x)
        if self.metric is None:
            eye = torch.eye(x.shape[1], dtype=x.dtype).expand(x.shape[0], -1, -1)
            return -g - self.damping * xd, eye
        low, dlow = self.metric.with_jacobian(x)
        xi = curvature(low, dlow, xd)
        a = -solve_metric(low, g + xi) - self.damping * xd
        return a, metric_from_cholesky(low)

    def accel(self, x: torch.Tensor, xd: torch.Tensor) -> torch.Tensor:
        return self.accel_and_metric(x, xd)[0]

    def energy(self, x: torch.Tensor, xd: torch.Tensor) -> torch.Tensor:
        """Lyapunov function ½ ẋᵀ M ẋ + k Φ(x), (B,); non-increasing along solutions of (1)."""
        pot = self.gain * self.potential.value(x)
        if self.metric is None:
            return 0.5 * (xd * xd).sum(-1) + pot
        low = self.metric(x)
        y = torch.einsum("bji,bj->bi", low, xd)
        return 0.5 * (y * y).sum(-1) + pot
