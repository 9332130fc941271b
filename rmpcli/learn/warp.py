"""Fitting the residual warp ψ(y) = y + δ(y) of a learned leaf (``metric.warp.type=residual``), δ(0) = 0, and
its invertibility certificate: ψ maps the recorded demos onto the goal-shifted ones the leaf learned."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmpcli.engine.warp import displacement_batch, max_slope
from rmpcli.errors import FitError

LIP_LIMIT = 0.9  # certificate: sampled ‖∇δ‖₂ below this (ψ invertible needs < 1; the margin covers between samples)
MAX_REFITS = 4


@dataclass
class WarpFit:
    """A fitted warp: ``centers`` (K, m), ``weights`` (K, m) (subtask unit), ``length`` ℓ (same unit)
    and its record (``info``: residuals in the subtask unit, the slope bound used, the certificate)."""

    centers: np.ndarray
    weights: np.ndarray
    length: float
    info: dict


def _arc_fraction(p: np.ndarray) -> np.ndarray:
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    return s / max(s[-1], 1e-300)


def _kernel(X: np.ndarray, C: np.ndarray, ell: float) -> np.ndarray:
    return np.exp(-((X[:, None, :] - C[None]) ** 2).sum(-1) / (2.0 * ell * ell))


def _kernel_grad(X: np.ndarray, C: np.ndarray, ell: float) -> np.ndarray:
    """(n, m, K): ∂k_c/∂x_i at each row."""
    diff = X[:, None, :] - C[None]
    k = np.exp(-(diff ** 2).sum(-1) / (2.0 * ell * ell))
    return -(diff * k[..., None]).transpose(0, 2, 1) / (ell * ell)


def targets(paths: list[np.ndarray], offsets: np.ndarray, ramp: float) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, m), wanted δ (N, m)): each recorded demo r_k = x_k + d_k (``paths`` x_k in the
    training frame, ending at the origin; ``offsets`` d_k (K, m)) with δ = −d_k(1 − τⁿ)."""
    pts = [p + offsets[k] for k, p in enumerate(paths)]
    want = [-offsets[k][None] * (1.0 - _arc_fraction(p)[:, None] ** ramp) for k, p in enumerate(pts)]
    return np.concatenate(pts), np.concatenate(want)


def _solve(A: np.ndarray, D: np.ndarray, anchor: np.ndarray, Gc: np.ndarray, slope: float, ridge: float) -> np.ndarray:
    import osqp
    import scipy.sparse as sp

    K = A.shape[1]
    AtA = A.T @ A
    H = sp.csc_matrix(2.0 * (AtA + ridge * np.trace(AtA) / K * np.eye(K)))
    Acon = sp.csc_matrix(np.vstack([anchor, Gc]))
    lo = np.r_[0.0, np.full(len(Gc), -slope)]
    hi = np.r_[0.0, np.full(len(Gc), slope)]
    W = np.zeros((K, D.shape[1]))
    for j in range(D.shape[1]):
        solver = osqp.OSQP()
        # polish re-solves the detected active set exactly: 1e-5 gives the 1e-7 answer here in half the time
        solver.setup(H, -2.0 * A.T @ D[:, j], Acon, lo, hi, verbose=False, eps_abs=1e-5, eps_rel=1e-5,
                     max_iter=10000, polish=True)
        res = solver.solve(raise_error=False)
        if res.x is None or not np.isfinite(res.x).all():
            raise FitError(f"fit-metric: the residual warp's QP failed (OSQP: {res.info.status}); "
                           "try a larger metric.warp.length or metric.warp.ramp")
        W[:, j] = res.x  # an inexact solve only loosens the slope bound a little: certify() has the last word
    # δ(0) = 0 exactly (the goal stays the goal): the least change of W that meets the anchor
    W -= np.outer(anchor[0], anchor[0] @ W) / float(anchor[0] @ anchor[0])
    return W


def certify(C: np.ndarray, W: np.ndarray, ell: float, points: np.ndarray) -> dict:
    """The warp's invertibility certificate: {value, limit, passed, tail_bound, n_points}; ``C``, ``W`` (K, m),
    ``ell`` ℓ and ``points`` (N, m) the demo points, in the subtask unit.

    ``value``: the largest spectral norm of ∇δ on a grid of spacing ℓ/5 over the demos' box grown by 4ℓ (and
    at the demo points), below ``LIP_LIMIT``; beyond that box every centre is ≥ 4ℓ away and
    ‖∇δ‖ ≤ Σ_i‖W_i‖·4e⁻⁸/ℓ (``tail_bound``, also below the limit)."""
    lo, hi = points.min(0) - 4.0 * ell, points.max(0) + 4.0 * ell
    axes = [np.arange(lo[i], hi[i] + 1e-12, ell / 5.0) for i in range(points.shape[1])]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, points.shape[1])
    Cc, Wc = np.ascontiguousarray(C), np.ascontiguousarray(W)
    value = max(max_slope(np.ascontiguousarray(grid), Cc, Wc, ell), max_slope(np.ascontiguousarray(points), Cc, Wc,
                                                                              ell))
    tail = float(np.linalg.norm(W, axis=1).sum() * 4.0 * np.exp(-8.0) / ell)
    return {"value": float(value), "limit": LIP_LIMIT, "passed": bool(value < LIP_LIMIT and tail < LIP_LIMIT),
            "tail_bound": tail, "n_points": int(len(grid) + len(points))}


def fit_warp(paths: list[np.ndarray], offsets: np.ndarray, *, length: float, ramp: float, slope: float,
             centres_per_demo: int = 25, ridge: float = 1e-3) -> WarpFit:
    """Fit δ. ``paths``: the demos in the training frame (each (T_k, m), ending at the
    origin); ``offsets`` d_k (K, m): each demo's end point minus the mean end point; ``length``:
    ℓ as a fraction of the mean path length.

    Why: the leaves learn from demonstrations shifted so that each ends at the origin
    (``preprocess.goal_shift=per_demo``), but the robot has one goal, the demos' mean end point ē. A
    rollout from demo k's start therefore begins offset by d_k = e_k − ē from the start its leaf
    learned (docs/benchmarks/path_loss.md). ψ maps the recorded frame (relative to ē) onto the training
    frame: δ(r_k(τ)) ≈ −d_k·(1 − τⁿ) along demo k (r_k: the demo relative to ē, τ ∈ [0, 1] its arc-length
    fraction, n = ``ramp``), with δ(0) = 0 exactly, so the goal is unchanged and every demonstration ends at
    it in the image. The leaf's potential and metric are read at ψ(y) (:mod:`rmpcli.engine.warp`).

    The fit (all lengths in the subtask unit, m for the Panda):

    - centres c_i: ``centres_per_demo`` points evenly spaced along each recorded demo; ℓ = ``length``
      × the demos' mean path length;
    - min Σ‖δ(r) − target‖² + λ‖W‖² over W (K, m), λ = ``ridge`` × tr(AᵀA)/K, subject to δ(0) = 0 and
      |∂δ_j/∂y_i| ≤ ``slope`` at every other demo point: one OSQP quadratic programme per output
      coordinate (the problem separates);
    - the certificate (:func:`certify`). Where demonstrations cross each other with different offsets, no
      invertible map can serve both: the slope bound makes the fit compromise there. If the certificate
      fails, the fit is redone with the slope bound scaled down (up to ``MAX_REFITS`` times)."""
    offsets = np.asarray(offsets, dtype=np.float64)
    P, D = targets(paths, offsets, ramp)
    mean_len = float(np.mean([np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in paths]))
    ell = float(length) * mean_len
    step = max(1, int(round(np.mean([len(p) for p in paths]) / centres_per_demo)))
    C = np.ascontiguousarray(np.concatenate([(p + offsets[k])[::step] for k, p in enumerate(paths)]))
    A = _kernel(P, C, ell)
    anchor = _kernel(np.zeros((1, P.shape[1])), C, ell)
    Xc = P[::2]
    Gc = _kernel_grad(Xc, C, ell).reshape(-1, len(C))
    bound = float(slope)
    for attempt in range(MAX_REFITS + 1):
        W = _solve(A, D, anchor, Gc, bound, ridge)
        cert = certify(C, W, ell, P)
        if cert["passed"] or attempt == MAX_REFITS:
            break
        bound *= 0.85 * LIP_LIMIT / max(cert["value"], 1e-12)
    got, _ = displacement_batch(np.ascontiguousarray(P), C, np.ascontiguousarray(W), ell)
    err = np.linalg.norm(got - D, axis=1)
    first = np.cumsum([0] + [len(p) for p in paths])[:-1]
    info = {"type": "residual", "length": ell, "ramp": float(ramp), "slope_bound": bound, "n_centres": int(len(C)),
            "residual_mean": float(err.mean()), "residual_max": float(err.max()),
            "start_residual_max": float(err[first].max()), "offset_max": float(np.linalg.norm(offsets, axis=1).max()),
            "certificate": cert}
    return WarpFit(C, np.ascontiguousarray(W), ell, info)
