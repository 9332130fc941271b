"""The learned Riemannian metric M(x) = L(x) L(x)ᵀ (docs/method.md §3, paper Fig. 2) and its fit to eq. (8),
in torch (float32); after training, :mod:`rmpcli.engine.metric` evaluates the stored weights (float64)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn


class CholeskyMetric(nn.Module):
    """x -> L(x), lower triangular with positive diagonal (batched), M = L Lᵀ.

    Shapes: ``x`` (B, m) subtask coordinates (units of the subtask, m or mm); ``L`` (B, m, m)
    lower triangular with diagonal |·| + ε > 0, so M is positive definite everywhere;
    ``dL`` (B, m, m, m) with ``dL[b, i, j, k] = ∂L_ij/∂x_k`` (per subtask unit).

    The network is x -> clamp((x - shift)/scale, ±input_clamp) -> Linear(m,128) -> ReLU ->
    Linear(128,64) -> ReLU -> Linear(64, m + m(m-1)/2). The input normalisation constants are
    fixed from the training data (the data spans [-1, 1]) and saved with the weights. The clamp
    makes M constant outside a box around the data: a ReLU network's outputs grow linearly far
    away, which without it makes M nearly singular there and the rollouts explode; with the clamp
    M is bounded and uniformly positive definite on all of R^m, so sampling the clamp box certifies
    the whole space. The last layer's diagonal biases start at 1 - ε so that training starts from
    M ≈ I (the unwarped potential field).

    Only training uses this module (torch autograd); every evaluation after it — L, M, the curvature
    term ξ_M, the certificate's eigenvalues — runs in :mod:`rmpcli.engine.metric`, the one
    implementation. The tests check the engine's L against this forward pass and its ξ_M against
    finite differences.
    """

    shift: torch.Tensor
    scale: torch.Tensor
    off_rows: torch.Tensor
    off_cols: torch.Tensor

    def __init__(
        self,
        dim: int,
        hidden: tuple[int, ...] = (128, 64),
        eps: float = 1e-3,
        shift: np.ndarray | None = None,
        scale: float = 1.0,
        input_clamp: float = 1.5,
    ) -> None:
        super().__init__()
        self.dim = dim
        self.input_clamp = float(input_clamp)
        self.hidden = tuple(int(h) for h in hidden)
        self.eps = float(eps)
        self.n_off = dim * (dim - 1) // 2
        sizes = (dim, *self.hidden, dim + self.n_off)
        self.layers: list[nn.Linear] = nn.ModuleList(  # type: ignore[assignment]
            nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True)
        )
        self.register_buffer("shift", torch.as_tensor(np.zeros(dim) if shift is None else shift).float())
        self.register_buffer("scale", torch.tensor(float(scale)))
        rows, cols = torch.tril_indices(dim, dim, offset=-1)
        self.register_buffer("off_rows", rows)
        self.register_buffer("off_cols", cols)
        with torch.no_grad():
            last = self.layers[-1]
            last.weight.mul_(0.1)
            last.bias.zero_()
            last.bias[:dim] = 1.0 - self.eps

    def architecture(self) -> dict:
        return {"type": "cholesky_mlp", "dim": self.dim, "hidden": list(self.hidden),
                "activation": "relu", "eps": self.eps, "diag": "abs_plus_eps", "input_clamp": self.input_clamp}

    def _raw(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        z = (x - self.shift) / self.scale
        c = self.input_clamp
        h = z.clamp(-c, c)
        masks = [(z.abs() < c)]  # input mask: the clamp's derivative
        for layer in self.layers[:-1]:
            pre = layer(h)
            mask = pre > 0
            masks.append(mask)
            h = pre * mask
        return self.layers[-1](h), masks

    def _assemble(self, out: torch.Tensor) -> torch.Tensor:
        b, m = out.shape[0], self.dim
        low = out.new_zeros(b, m, m)
        idx = torch.arange(m, device=out.device)
        low[:, idx, idx] = out[:, :m].abs() + self.eps
        low[:, self.off_rows, self.off_cols] = out[:, m:]
        return low

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """L(x), (B, m, m)."""
        out, _ = self._raw(x)
        return self._assemble(out)

    def raw_outputs(self, x: torch.Tensor) -> torch.Tensor:
        """The network's raw outputs (B, m + m(m-1)/2) — diagonal entries first, then the
        strictly-lower ones in ``tril_indices`` order — (the training path)."""
        h = ((x - self.shift) / self.scale).clamp(-self.input_clamp, self.input_clamp)
        for layer in self.layers[:-1]:
            h = torch.relu(layer(h))
        return self.layers[-1](h)

    def solve_raw(self, out: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
        """M⁻¹ rhs (B, m) from :meth:`raw_outputs` by forward and back substitution on the
        entries of L directly (no assembled (B, m, m) tensor, no batched triangular solve: for
        the small m of subtask spaces this is ~25 % of a training step less). Equal to
        a triangular solve with ``self(x)`` to rounding."""
        m = self.dim
        d = out[:, :m].abs() + self.eps
        low = {(int(r), int(c)): out[:, m + k] for k, (r, c) in enumerate(zip(self.off_rows, self.off_cols,
                                                                              strict=True))}
        y: list[torch.Tensor] = []
        for i in range(m):  # L y = rhs
            acc = rhs[:, i]
            for j in range(i):
                acc = acc - low[(i, j)] * y[j]
            y.append(acc / d[:, i])
        sol: list[torch.Tensor] = [rhs[:, 0]] * m
        for i in reversed(range(m)):  # Lᵀ x = y
            acc = y[i]
            for j in range(i + 1, m):
                acc = acc - low[(j, i)] * sol[j]
            sol[i] = acc / d[:, i]
        return torch.stack(sol, -1)

@dataclass
class MetricFit:
    model: CholeskyMetric
    loss_history: np.ndarray  # (n_updates,)
    train_time_s: float
    final_loss: float
    n_points: int
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Training:
    """How the metric network of :func:`fit_metric` is trained (the ``metric`` config section's values)."""

    hidden: tuple[int, ...] = (128, 64)  # hidden layer widths of the Cholesky MLP
    eps: float = 1e-3  # M = L Lᵀ + eps·I: the smallest eigenvalue's floor (subtask unit⁻² scaled)
    lr: float = 5e-3  # Adam's learning rate
    weight_decay: float = 3e-5  # Adam's L2 weight decay
    n_updates: int = 1000  # full-batch updates
    criterion: str = "l2"  # the penalty on the direction error: l2 or smooth_l1
    seed: int = 0  # torch's seed for the initial weights


def fit_metric(x: np.ndarray, u: np.ndarray, grad_phi: np.ndarray, training: Training = Training(),  # noqa: B008
               progress: Callable[[int, float], None] | None = None) -> MetricFit:
    """Fit M so that -M(x)⁻¹ ∇Φ(x) matches the unit directions u (eq. 8), full batch Adam.

    ``x`` (N, m) all demonstrations' points, ``u`` (N, m) unit directions, ``grad_phi`` (N, m)
    the fitted potential's gradient there (precomputed: Φ is fixed during this fit);
    ``progress``: optional callable(step, loss) for a progress bar.
    """
    with flushed_denormals():
        torch.manual_seed(training.seed)
        shift = x.mean(axis=0)
        scale = float(np.abs(x - shift).max()) or 1.0
        model = CholeskyMetric(x.shape[1], training.hidden, training.eps, shift, scale)
        objective = direction_objective(model, x, u, grad_phi, training.criterion)
        opt = Adam(list(model.parameters()), lr=training.lr, weight_decay=training.weight_decay)
        hist = np.empty(training.n_updates)
        t0 = time.perf_counter()
        for step in range(training.n_updates):
            opt.zero_grad()
            val = objective()
            val.backward()
            opt.step()
            hist[step] = float(val.detach())
            if progress is not None:
                progress(step, hist[step])
        dt = time.perf_counter() - t0
    return MetricFit(model.eval(), hist, dt, float(hist[-1]) if training.n_updates else float("nan"), len(x))


@contextmanager
def flushed_denormals() -> Iterator[None]:
    """Denormal floats flushed to zero while training: weight decay drives the weights of dead
    ReLU units towards zero, and once they are subnormal each update ran 6-8x slower on x86
    (measured: 1.5 s -> 11 s per 500 updates after ~2000 updates). torch's default (keep
    denormals) is set again afterwards."""
    flushed = torch.set_flush_denormal(True)
    try:
        yield
    finally:
        if flushed:
            torch.set_flush_denormal(False)


def direction_objective(model: CholeskyMetric, x: np.ndarray, u: np.ndarray, grad_phi: np.ndarray,
                        criterion: str) -> Callable[[], torch.Tensor]:
    """The direction loss of eq. (8) of ``model`` on the points ``x`` (N, m) with directions ``u``
    and potential gradients ``grad_phi`` (N, m): a callable giving the scalar loss (dimensionless)."""
    xt = torch.as_tensor(x, dtype=torch.float32)
    ut = torch.as_tensor(u, dtype=torch.float32)
    gt = torch.as_tensor(grad_phi, dtype=torch.float32)
    if criterion == "l2":
        def crit(p: torch.Tensor) -> torch.Tensor:
            return ((p - ut) ** 2).sum(-1).mean()
    elif criterion == "smooth_l1":
        def crit(p: torch.Tensor) -> torch.Tensor:
            return nn.functional.smooth_l1_loss(p, ut, reduction="none", beta=0.1).sum(-1).mean()
    else:  # validated by the config layer; kept as a guard for API users
        raise ValueError(f"unknown criterion {criterion!r}")

    def objective() -> torch.Tensor:
        return crit(-model.solve_raw(model.raw_outputs(xt), gt))
    return objective


class Adam:
    """Adam (Kingma & Ba 2015) with L2 weight decay, computed with the operations, in the order,
    of ``torch.optim.Adam`` on CPU tensors (its single-tensor path), so the updates are the same
    floats (``tests/unit/test_metric.py`` compares 50 updates bit for bit).

    Written here because constructing ``torch.optim.Adam`` imports ``torch._dynamo`` (1.1-1.6 s,
    measured: 5-8 % of ``rmp run task=drawer_closing``) and its step wrapper costs ~0.5 ms per
    update, a quarter of each full-batch update of the metric fit.
    """

    def __init__(self, params: list[torch.Tensor], lr: float, weight_decay: float = 0.0,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.params = params
        self.lr, self.weight_decay, self.eps = float(lr), float(weight_decay), float(eps)
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.exp_avg = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in params]
        self.exp_avg_sq = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in params]
        self.steps = 0

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        self.steps += 1
        step = float(self.steps)  # torch keeps the count in a float32 tensor and reads it as a float
        bias_correction1 = 1 - self.beta1**step
        bias_correction2_sqrt = (1 - self.beta2**step) ** 0.5
        step_size = self.lr / bias_correction1
        for p, m, v in zip(self.params, self.exp_avg, self.exp_avg_sq, strict=True):
            if p.grad is None:
                continue
            grad = p.grad
            if self.weight_decay != 0:
                grad = grad.add(p, alpha=self.weight_decay)
            m.lerp_(grad, 1 - self.beta1)
            v.mul_(self.beta2).addcmul_(grad, grad, value=1 - self.beta2)
            denom = (v.sqrt() / bias_correction2_sqrt).add_(self.eps)
            p.addcdiv_(m, denom, value=-step_size)


def metric_to_arrays(model: CholeskyMetric) -> dict:
    """Weights as plain float32 arrays + the architecture dict (no pickles)."""
    layers = {
        f"{i:02d}": {"weight": lyr.weight.detach().cpu().numpy(), "bias": lyr.bias.detach().cpu().numpy()}
        for i, lyr in enumerate(model.layers)
    }
    return {"layers": layers, "shift": model.shift.cpu().numpy(), "scale": np.asarray(float(model.scale))}


def min_eigenvalue(metric: Any, points: np.ndarray) -> float:
    """Smallest eigenvalue of M over ``points`` (P, m); ``metric`` a
    :class:`~rmpcli.engine.metric.MetricPack` (the stored weights, evaluated in float64)."""
    return float(np.linalg.eigvalsh(metric.M(np.asarray(points, dtype=np.float64))).min())


def alignment_mask(grad: np.ndarray, u: np.ndarray, max_angle_deg: float) -> np.ndarray:
    """Training points to keep, (N,) bool: the angle between -∇Φ (``grad`` (N, m)) and the unit
    direction ``u`` (N, m) is below ``max_angle_deg`` (180: every point, as in the paper).

    −M⁻¹∇Φ is within 90° of −∇Φ for every positive-definite M, so a point whose direction is
    90° or more away cannot be fitted: its loss is least when −M⁻¹∇Φ shrinks toward zero, and
    training pushes M toward singular there, which can stall a rollout (LASA WShape).
    """
    if max_angle_deg >= 180.0:
        return np.ones(len(u), dtype=bool)
    norm = np.linalg.norm(grad, axis=1)
    cos = -(grad * u).sum(axis=1) / np.where(norm > 0, norm, 1.0)
    return (norm > 0) & (cos > np.cos(np.radians(max_angle_deg)))


def certification_points(x: np.ndarray, seed: int, n: int = 4000) -> np.ndarray:
    """Dense samples of the demos' bounding box grown by 50 %, and of a box 10x larger that
    contains the metric's input-clamp box (outside it M is constant), (2n, m)."""
    rng = np.random.default_rng(seed)
    lo, hi = x.min(0), x.max(0)
    mid, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1e-9)
    near = mid + rng.uniform(-1.5, 1.5, (n, x.shape[1])) * half
    far = mid + rng.uniform(-10, 10, (n, x.shape[1])) * half
    return np.concatenate([near, far])
