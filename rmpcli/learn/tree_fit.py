"""The joint fine-tune of a tree's learned leaves through RMPflow (``build_tree.fit``): their metric networks
(and warps), each first fitted alone, trained together so that the robot's motion from each demo's start follows
that demo."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from rmpcli.errors import FitError
from rmpcli.learn.metric import Adam, flushed_denormals
from rmpcli.learn.path import segment_distance
from rmpcli.learn.tree_torch import TorchTree


@dataclass(frozen=True)
class TreeFitSettings:
    """``build_tree.fit`` (see :func:`fine_tune`, :class:`_Rollouts`)."""

    updates: int = 0  # Adam updates (0: no fine-tune)
    lr: float = 3e-4  # Adam learning rate (on the network weights; the warp weights in m)
    dt: float = 0.05  # s, integration step of the training rollouts
    horizon: float = 1.0  # simulated time of the training rollouts / the longest demo's duration
    end_blend: float = 0.3  # the fraction of each demo's arc length over which its end offset is blended out
    warp: bool = False  # train the leaves' residual warps too (where the leaves have one)


@dataclass
class TreeFit:
    loss_history: np.ndarray  # (updates,) m, the loss of each update
    path_error_history: np.ndarray  # (updates,) m, the rollouts' mean distance to their demo's path
    train_time_s: float
    time_per_update_s: float
    n_rollouts: int
    n_steps: int  # steps per rollout
    metrics: dict  # leaf name -> its metric in the stored layout (TorchTree.metric_arrays)
    warps: dict  # leaf name -> its warp weights (K, 3) m (with ``warp``)
    best_update: int  # the update whose weights are returned: the lowest loss (evaluated before that update)


@dataclass(frozen=True)
class DemoPaths:
    """One demonstration as the fine-tune reads it: ``q`` (T, n) rad, ``t`` (T,) s, ``pose`` (4, 4)
    T_base_object, ``paths`` (G, T, 3) m: each learned leaf's control point in its leaf coordinates
    (object frame minus the leaf's goal shift, so the goal is the origin)."""

    q: np.ndarray
    t: np.ndarray
    pose: np.ndarray
    paths: np.ndarray


def blended(d: DemoPaths, fraction: float) -> DemoPaths:
    """``d`` with each path's end offset from its goal (the origin) removed over the last ``fraction`` of its
    arc length (a smoothstep ramp from 0 to the whole offset)."""
    if fraction <= 0:
        return d
    seg = np.linalg.norm(np.diff(d.paths, axis=1), axis=-1)
    cum = np.concatenate([np.zeros((len(d.paths), 1)), np.cumsum(seg, axis=1)], axis=1)
    u = np.clip((cum / np.maximum(cum[:, -1:], 1e-12) - (1.0 - fraction)) / fraction, 0.0, 1.0)
    w = u * u * (3.0 - 2.0 * u)  # (G, T)
    return replace(d, paths=d.paths - w[..., None] * d.paths[:, -1:, :])


class _Rollouts:
    """The training rollouts: starts, poses, the demos' paths padded to one length.

    From rest at every demonstration's start configuration (the joint-space recording's first sample), the
    whole tree (:class:`~rmpcli.learn.tree_torch.TorchTree`: forward kinematics, every leaf, the resolve) is
    rolled out for ``horizon`` × the longest demo's duration with the simulator's integrator (semi-implicit
    Euler; step ``dt`` s, every leaf at every step). The rollouts are differentiable in the trained weights
    (backpropagation through every step). Rollouts from the demo starts, not windows from states along the
    demos: see ``docs/benchmarks/tree_fit.md``.
    """

    def __init__(self, tree: TorchTree, demos: Sequence[DemoPaths], settings: TreeFitSettings) -> None:
        self.q0 = torch.as_tensor(np.stack([d.q[0] for d in demos]))
        poses = torch.as_tensor(np.stack([d.pose for d in demos]))
        self.R, self.t = poses[:, :3, :3], poses[:, :3, 3]
        longest = max(len(d.q) for d in demos)
        self.own = torch.as_tensor(np.stack([np.concatenate([np.moveaxis(d.paths, 0, 1), np.repeat(
            np.moveaxis(d.paths, 0, 1)[-1:], longest - len(d.q), 0)]) for d in demos]))  # (K, T, G, 3)
        self.points = [int(tree.lrn_i[g, 0]) for g in range(tree.lrn_i.shape[0])]
        self.offs = tree.lrn_f[:, 7:10]
        self.n_steps = max(1, int(round(settings.horizon * max(float(d.t[-1]) for d in demos) / settings.dt)))
        self.dt = float(settings.dt)

    def loss(self, tree: TorchTree) -> tuple[torch.Tensor, torch.Tensor]:
        """(loss, the rolled-out points' mean distance to their demo's path), m.

        For every learned leaf's control point, in the object frame: each rolled-out point's distance to the
        nearest segment of its demonstration's path, plus each demonstration point's distance to the rollout's
        path (time free; the second term makes stalling or cutting a corner cost), averaged over the points.
        The tree goes to one goal per leaf while each demonstration ended near it, so each demo's end offset
        from the goal is blended out over the last ``end_blend`` of its arc length (:func:`blended`)."""
        q, qd = self.q0, torch.zeros_like(self.q0)
        xs = []
        for _ in range(self.n_steps):
            qdd, X = tree.qdd_and_points(q, qd, self.R, self.t)
            xs.append(X[:, self.points])
            qd = qd + self.dt * qdd
            q = q + self.dt * qd
        Y = torch.einsum("bij,sbgi->sbgj", self.R, torch.stack(xs) - self.t[None, :, None]) - self.offs[None, None]
        out, cover = [], []
        for g in range(len(self.points)):
            own = self.own[:, :, g]  # (K, T, 3)
            out.append(segment_distance(Y[:, :, g], own[:, :-1], own[:, 1:]).mean())
            path = Y[:, :, g].transpose(0, 1)  # (K, S, 3)
            cover.append(segment_distance(own.transpose(0, 1), path[:, :-1], path[:, 1:]).mean())
        dist = torch.stack(out).mean()
        return dist + torch.stack(cover).mean(), dist


def _pin_warps(tree: TorchTree) -> None:
    """Each trained warp's displacement at the goal (the origin) set back to zero: the smallest change of its
    weights W (K, 3) that does it, W −= k₀ δ(0)ᵀ / |k₀|² with k₀ = the kernels at the origin."""
    with torch.no_grad():
        for grp in tree.groups:
            if not grp["warp"]:
                continue
            for i, g in enumerate(grp["leaves"]):
                C, ell = grp["wc"][i], grp["ell"][i]
                k0 = torch.exp(-0.5 * (C * C).sum(-1) / (ell * ell))  # (K,)
                W = tree.warp_w[g]
                W -= k0[:, None] * (k0 @ W)[None] / (k0 @ k0).clamp_min(1e-300)


def fine_tune(tree: TorchTree, demos: Sequence[DemoPaths], settings: TreeFitSettings,
              progress: Callable[[int, float], None] | None = None) -> TreeFit:
    """Fine-tune ``tree``'s metric weights (and, with ``warp``, its residual warps) in place on the loss of the
    rollouts (:class:`_Rollouts`); FitError if the loss diverges.

    The weights returned are those of the lowest loss seen. The potentials are fixed and the metrics stay
    positive definite by construction, so every leaf keeps its stability argument; a warp's displacement is
    pinned to zero at the goal after every update (the equilibrium stays where it was). The caller
    (:mod:`rmpcli.learn.tree_tune`) checks the certificates again on the result."""
    roll = _Rollouts(tree, [blended(d, settings.end_blend) for d in demos], settings)
    for w in tree.warp_w:
        w.requires_grad_(bool(settings.warp and w.numel()))
    params: list[torch.Tensor] = [p for p in tree.parameters() if p.requires_grad]
    opt = Adam(params, lr=settings.lr)
    hist = np.empty(settings.updates)
    err = np.empty(settings.updates)
    best: tuple[float, int, list[torch.Tensor]] | None = None  # the lowest loss seen, its update, its weights
    t0 = time.perf_counter()
    with flushed_denormals():
        for step in range(settings.updates):
            opt.zero_grad()
            loss, dist = roll.loss(tree)
            if not torch.isfinite(loss):
                raise FitError(f"build-tree: the fine-tune through the tree diverged at update {step} (loss "
                               f"{float(loss)}); lower build_tree.fit.lr={settings.lr:g} or "
                               f"build_tree.fit.dt={settings.dt:g}")
            value = float(loss.detach())
            if best is None or value < best[0]:
                best = (value, step, [p.detach().clone() for p in params])
            loss.backward()
            opt.step()
            if settings.warp:
                _pin_warps(tree)
            hist[step] = float(loss.detach())
            err[step] = float(dist.detach())
            if progress is not None:
                progress(step, hist[step])
    spent = time.perf_counter() - t0
    if best is not None:  # the weights of the lowest loss seen (a fine-tune that drifts up late keeps its best)
        with torch.no_grad():
            for p, b in zip(params, best[2], strict=True):
                p.copy_(b)
    names = [n for n, k in zip(tree.program.names, tree.kinds, strict=True) if k == "learned"]
    metrics = {names[g]: tree.metric_arrays(g) for g in range(len(names)) if tree.lrn_i[g, 5]}
    warps = {names[g]: tree.warp_weights(g) for g in range(len(names)) if settings.warp and tree.has_warp[g]}
    return TreeFit(hist, err, spent, spent / max(settings.updates, 1), len(roll.q0), roll.n_steps, metrics, warps,
                   -1 if best is None else best[1])
