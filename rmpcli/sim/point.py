"""Point-robot rollouts: the root is the subtask space itself (identity task map).

Integrates ẍ = a(x, ẋ) with semi-implicit (symplectic) Euler at a fixed step ``dt`` (s),
batched over starts. When an energy function is given, a step that would *increase* the
energy (impossible for the continuous system (1), so pure discretisation error — it shows
where a learned metric varies fast, e.g. across ReLU kinks) is redone as two half steps,
recursively up to ``max_halvings`` times, for just the rollouts that need it.
Shapes: ``x0`` (B, m) start positions (subtask units), returns
``t`` (S+1,) s and ``x`` (S+1, B, m), ``xd`` (S+1, B, m) units/s, ``energy`` (S+1, B).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class PointRollout:
    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    energy: np.ndarray
    stop_reason: list[str]


def rollout(
    accel: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    x0: np.ndarray,
    *,
    dt: float,
    n_steps: int,
    energy: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
    record_every: int = 1,
    diverge_radius: float = float("inf"),
    progress: Callable[[int], None] | None = None,
    max_halvings: int = 8,
) -> PointRollout:
    """Roll out from rest at ``x0``. A rollout whose state becomes non-finite or leaves the
    ball of ``diverge_radius`` is frozen at its last finite state and marked ``diverged``."""
    x = torch.as_tensor(x0, dtype=torch.float64).clone()
    xd = torch.zeros_like(x)
    n_rec = n_steps // record_every + 1
    xs = np.empty((n_rec, *x.shape))
    xds = np.empty_like(xs)
    es = np.full((n_rec, x.shape[0]), np.nan)
    alive = torch.ones(x.shape[0], dtype=torch.bool)
    reason = ["timeout"] * x.shape[0]

    def record(k: int) -> None:
        xs[k], xds[k] = x.numpy(), xd.numpy()
        if energy is not None:
            es[k] = energy(x, xd).numpy()

    with torch.no_grad():
        record(0)
        for step in range(1, n_steps + 1):
            if energy is None:
                xd_new = xd + dt * accel(x, xd)
                x_new = x + dt * xd_new
            else:
                x_new, xd_new = _guarded_step(accel, energy, x, xd, dt, max_halvings)
            bad = ~torch.isfinite(x_new).all(1) | ~torch.isfinite(xd_new).all(1)
            bad |= x_new.norm(dim=1) > diverge_radius
            newly = bad & alive
            for i in torch.nonzero(newly).flatten().tolist():
                reason[i] = "diverged"
            alive &= ~bad
            keep = alive[:, None]
            x = torch.where(keep, x_new, x)
            xd = torch.where(keep, xd_new, torch.zeros_like(xd))
            if step % record_every == 0:
                record(step // record_every)
            if progress is not None:
                progress(step)
    t = np.arange(n_rec) * dt * record_every
    return PointRollout(t, xs, xds, es, reason)


def _euler(accel, x: torch.Tensor, xd: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    xd_new = xd + dt * accel(x, xd)
    return x + dt * xd_new, xd_new


def _guarded_step(accel, energy, x, xd, dt, depth):
    """One step of size dt; rows whose energy would rise are redone as two half steps."""
    e0 = energy(x, xd)
    x1, xd1 = _euler(accel, x, xd, dt)
    if depth <= 0:
        return x1, xd1
    e1 = energy(x1, xd1)
    bad = ~(e1 <= e0 + 1e-12 * e0.abs().clamp(min=1.0))
    if bad.any():
        xb, xdb = _guarded_step(accel, energy, x[bad], xd[bad], dt / 2, depth - 1)
        xb, xdb = _guarded_step(accel, energy, xb, xdb, dt / 2, depth - 1)
        x1, xd1 = x1.clone(), xd1.clone()
        x1[bad], xd1[bad] = xb, xdb
    return x1, xd1
