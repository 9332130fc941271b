"""The path loss of the metric (``metric.loss=path``): fine-tune M so that rollouts of the field −M⁻¹∇Φ,
shot from points along the demos, stay on the demos."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from rmpcli.errors import FitError
from rmpcli.learn.metric import Adam, CholeskyMetric, flushed_denormals


@dataclass(frozen=True)
class PathSettings:
    """``metric.path`` (dimensionless fractions of the mean demo length L unless noted)."""

    updates: int = 100  # Adam updates of the fine-tune
    lr: float = 1e-3  # its learning rate
    window: float = 0.25  # arc length of each window / L
    step: float = 0.015  # Euler step of the windows' rollouts / L
    starts_per_demo: int = 12  # windows per demonstration, evenly spaced along it
    direction_weight: float = 0.01  # weight of the direction loss against the path error / L


@dataclass
class PathFit:
    loss_history: np.ndarray  # (updates,) total loss (dimensionless)
    path_error_history: np.ndarray  # (updates,) mean distance of the windows to their demo, subtask units
    train_time_s: float
    n_windows: int
    n_steps: int  # Euler steps per window


def potential_grad(x: torch.Tensor, centers: torch.Tensor, biases: torch.Tensor, tilt: torch.Tensor,
                   sigma: float, eta: float) -> torch.Tensor:
    """∇Φ (B, m) at ``x`` (B, m) in torch (differentiable in x): the potential of
    :mod:`rmpcli.learn.potential` with ``centers`` (T, m), ``biases`` (T,), ``tilt`` (m,). Tested against the
    engine's (:mod:`rmpcli.engine.potential`) and against finite differences of Φ."""
    d = x[:, None, :] - centers[None]  # (B, T, m)
    r2 = (d * d).sum(-1)
    k = 0.5 / (sigma * sigma)
    w = torch.softmax(-k * r2, dim=1)  # (B, T), the kernel weights normalised
    # r floored at 1e-4 σ: at a centre, tanh(ηr)/r and its derivative are 0/0 in float32 (r² underflows)
    r = torch.sqrt(r2 + (1e-4 * sigma) ** 2)
    er = eta * r
    phi = torch.logaddexp(er, -er) / eta + biases[None]  # φ⊥ + φ0, (B, T)
    coef = torch.tanh(er) / r  # dφ⊥/dr / r
    sd = torch.einsum("bt,btm->bm", w, d)
    scd = torch.einsum("bt,btm->bm", w * coef, d)
    spd = torch.einsum("bt,btm->bm", w * phi, d)
    pbar = (w * phi).sum(1, keepdim=True)
    return scd + (pbar * sd - spd) * (2.0 * k) - tilt[None]


def shoot(model: CholeskyMetric, starts: torch.Tensor, grad_fn: Callable[[torch.Tensor], torch.Tensor], h: float,
          n_steps: int) -> torch.Tensor:
    """Euler rollouts of ẋ = −M⁻¹∇Φ, its norm capped at 1, with step ``h`` (subtask units of
    nominal arc length) from ``starts`` (B, m): the visited points (n_steps, B, m), the starts
    excluded."""
    xk = starts
    out = []
    for _ in range(n_steps):
        f = -model.solve_raw(model.raw_outputs(xk), grad_fn(xk))
        # the speed capped at 1 (the demos' unit direction): where M is nearly singular |f| can reach 1/eps,
        # and explicit Euler steps of 1000 h left the demos' box (LASA Sine: a mean path error of 0.95 m)
        xk = xk + h * f / torch.clamp(torch.linalg.vector_norm(f, dim=-1, keepdim=True), min=1.0)
        out.append(xk)
    return torch.stack(out)


def segment_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance of each point ``p`` (S, B, m) to the nearest of the segments a→b (B, T-1, m) of its
    row's polyline: (S, B)."""
    ab = b - a  # (B, T-1, m)
    ap = p[:, :, None, :] - a[None]  # (S, B, T-1, m)
    t = ((ap * ab[None]).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-30)[None]).clamp(0.0, 1.0)
    diff = ap - t[..., None] * ab[None]
    return torch.sqrt((diff * diff).sum(-1) + 1e-20).min(-1).values


def window_starts(x: np.ndarray, offsets: np.ndarray, per_demo: int) -> tuple[np.ndarray, np.ndarray]:
    """``per_demo`` start points evenly spaced in index along each demo (the goal end excluded),
    (B, m), and the demo each belongs to, (B,)."""
    starts, owner = [], []
    for k in range(len(offsets) - 1):
        lo, hi = int(offsets[k]), int(offsets[k + 1])
        idx = np.unique(np.linspace(lo, hi - 2, per_demo).round().astype(int))
        starts.append(x[idx])
        owner.append(np.full(len(idx), k))
    return np.concatenate(starts), np.concatenate(owner)


def fine_tune(model: CholeskyMetric, x: np.ndarray, offsets: np.ndarray, direction: Callable[[], torch.Tensor],
              potential: Any, settings: PathSettings, weight_decay: float,
              progress: Callable[[int, float], None] | None = None) -> PathFit:
    """Fine-tune ``model`` in place on the path loss; ``direction()`` the direction loss of
    eq. (8) on the training points (a scalar tensor), ``potential`` the fitted
    :class:`~rmpcli.learn.potential.Potential`. Float32, like the direction fit. ``x`` (N, m) demo points in
    the subtask frame (subtask units), ``offsets`` (K + 1,) ragged offsets of the K demos.

    The direction loss of eq. (8) matches −M⁻¹∇Φ to the demonstrated direction at the demonstrated points
    only; a rollout that leaves them meets a field nobody fitted, and the error compounds along the path.
    This loss rolls the field out instead (multiple shooting) and penalises where the rollouts go:

    - **Windows.** From ``starts_per_demo`` points evenly spaced along each demonstration (starts (B, m)),
      the first-order field ẋ = −M(x)⁻¹∇Φ(x) (the quasi-steady motion of system (1) with B = γM:
      γMẋ ≈ −k∇Φ, at the speed k/γ; its norm capped at 1, the demos' unit speed) is integrated by explicit
      Euler (:func:`shoot`, paths (S, B, m)) with a step of ``step`` × the mean demo length L, for
      ``window`` × L of (nominal) arc length, differentiably in the metric's weights (autograd).
    - **Path error.** Each rolled-out point's distance to the nearest segment of *its own* demonstration's
      polyline (time-free: the demo's timing plays no part), averaged over the points of every window, in
      subtask units; the loss divides it by L (dimensionless).
    - **Regulariser.** The direction loss on every demo point, weighted by ``direction_weight``: the field
      keeps its unit speed along the demos, so that a rollout cannot lower the path error by stalling.

    The potential is fixed (fitted before); only the metric changes, so the stability argument of
    system (1) holds for any result: M stays positive definite by construction, and the certificate
    checks it."""
    dtype = torch.float32
    lengths = [np.linalg.norm(np.diff(x[offsets[k]:offsets[k + 1]], axis=0), axis=1).sum()
               for k in range(len(offsets) - 1)]
    length = float(np.mean(lengths)) or 1.0
    h = settings.step * length
    n_steps = max(1, int(round(settings.window / settings.step)))
    starts, owner = window_starts(x, offsets, settings.starts_per_demo)
    longest = int(np.max(np.diff(offsets)))
    # every demo's polyline padded to the longest by repeating its end (zero-length segments)
    poly = np.stack([np.concatenate([x[lo:hi], np.repeat(x[hi - 1][None], longest - (hi - lo), 0)])
                     for lo, hi in zip(offsets[:-1], offsets[1:], strict=True)])
    own = torch.as_tensor(poly[owner], dtype=dtype)
    seg_a, seg_b = own[:, :-1], own[:, 1:]
    x0 = torch.as_tensor(starts, dtype=dtype)
    C = torch.as_tensor(potential.centers, dtype=dtype)
    bias = torch.as_tensor(potential.biases, dtype=dtype)
    tilt = torch.as_tensor(potential.tilt, dtype=dtype)

    def grad_fn(xk: torch.Tensor) -> torch.Tensor:
        return potential_grad(xk, C, bias, tilt, potential.sigma, potential.eta)

    opt = Adam(list(model.parameters()), lr=settings.lr, weight_decay=weight_decay)
    hist = np.empty(settings.updates)
    err = np.empty(settings.updates)
    t0 = time.perf_counter()
    with flushed_denormals():
        for step in range(settings.updates):
            opt.zero_grad()
            dist = segment_distance(shoot(model, x0, grad_fn, h, n_steps), seg_a, seg_b).mean()
            loss = dist / length + settings.direction_weight * direction()
            if not torch.isfinite(loss):
                raise FitError(f"fit-metric: the path fine-tune diverged at update {step} (loss {float(loss)}); "
                               f"lower metric.path.lr={settings.lr:g} or metric.path.step={settings.step:g}")
            loss.backward()
            opt.step()
            hist[step] = float(loss.detach())
            err[step] = float(dist.detach())
            if progress is not None:
                progress(step, hist[step])
    model.eval()
    return PathFit(hist, err, time.perf_counter() - t0, len(starts), n_steps)
