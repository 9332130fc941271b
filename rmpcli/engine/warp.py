"""The residual warp of a learned leaf: an invertible task map ψ(y) = y + δ(y) under its potential and metric,
δ a Gaussian RBF displacement field (:func:`_field`; why it keeps stability: :func:`warp_into`; fit:
:mod:`rmpcli.learn.warp`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from rmpcli.engine._jit import njit


@njit
def _field(y: np.ndarray, yd: np.ndarray, C: np.ndarray, W: np.ndarray, ell: float, delta: np.ndarray,
           Jd: np.ndarray, curv: np.ndarray) -> None:
    """δ(y) into ``delta`` (m,), ∇δ into ``Jd`` (m, m) ([j, i] = ∂δ_j/∂y_i) and ẏᵀ∇²δ_jẏ into
    ``curv`` (m,), each zeroed first: one pass over the centres, skipping those with k < 4e-18
    (below rounding against the identity).

    δ is a Gaussian RBF displacement field in the leaf's subtask space (m):

        δ(y) = Σ_i W_i k_i(y),  k_i(y) = exp(−‖y − c_i‖² / 2ℓ²),

    with centres ``C`` (K, m) m, weights ``W`` (K, m) m and length ``ell`` ℓ m. Its Jacobian and the
    curvature term of the pullback are closed-form:

        ∂δ_j/∂y = −Σ_i W_ij k_i (y − c_i)/ℓ²,
        ẏᵀ∇²δ_j ẏ = Σ_i W_ij k_i (((y − c_i)·ẏ)²/ℓ⁴ − ‖ẏ‖²/ℓ²).
    """
    m = y.shape[0]
    inv2 = 1.0 / (ell * ell)
    delta[:] = 0.0
    Jd[:, :] = 0.0
    curv[:] = 0.0
    yy = 0.0
    for i in range(m):
        yy += yd[i] * yd[i]
    d = np.empty(m)
    for c in range(C.shape[0]):
        r2 = 0.0
        dy = 0.0
        for i in range(m):
            d[i] = y[i] - C[c, i]
            r2 += d[i] * d[i]
            dy += d[i] * yd[i]
        e = -0.5 * r2 * inv2
        if e < -40.0:
            continue
        k = np.exp(e)
        h = k * (dy * dy * inv2 - yy) * inv2
        for j in range(m):
            wk = W[c, j] * k
            delta[j] += wk
            curv[j] += W[c, j] * h
            for i in range(m):
                Jd[j, i] -= wk * d[i] * inv2


@njit
def warp_into(y: np.ndarray, yd: np.ndarray, J: np.ndarray, hh: np.ndarray, C: np.ndarray, W: np.ndarray,
              ell: float) -> None:
    """Compose a leaf's task map with ψ, in place: y (m,) ← ψ(y), ẏ (m,) ← J_ψẏ, J (m, n) ← J_ψJ,
    hh (m,) ← J_ψ·hh + ẏᵀ∇²ψẏ (hh: the task map's J̇q̇ before the warp, ẏ the velocity before it).

    ψ is a diffeomorphism of R^m whenever the spectral norm of ∇δ stays below 1 everywhere (then ψ is
    injective — ‖ψ(a) − ψ(b)‖ ≥ (1 − Lip δ)‖a − b‖ — and, δ being bounded, onto), and its inverse is the
    fixed point of z ↦ y − δ(z) (:func:`inverse`). The leaf's RMP is evaluated at (ψ(y), J_ψẏ) and
    pulled back through J_ψ = I + ∇δ like any task map (docs/method.md §2): ψ changes where the leaf's
    potential and metric are read, not its stability (a pullback through a diffeomorphism is again
    a stable RMP, with the energy ½(J_ψẏ)ᵀM(J_ψẏ) + kΦ(ψ(y))).
    """
    m = y.shape[0]
    delta = np.empty(m)
    Jd = np.empty((m, m))
    curv = np.empty(m)
    _field(y, yd, C, W, ell, delta, Jd, curv)
    n = J.shape[1]
    Jn = np.empty((m, n))
    for j in range(m):
        for col in range(n):
            s = J[j, col]
            for i in range(m):
                s += Jd[j, i] * J[i, col]
            Jn[j, col] = s
    hn = np.empty(m)
    ydn = np.empty(m)
    for j in range(m):
        s = hh[j] + curv[j]
        v = yd[j]
        for i in range(m):
            s += Jd[j, i] * hh[i]
            v += Jd[j, i] * yd[i]
        hn[j] = s
        ydn[j] = v
    for j in range(m):
        y[j] += delta[j]
        yd[j] = ydn[j]
        hh[j] = hn[j]
        for col in range(n):
            J[j, col] = Jn[j, col]


@njit
def displacement_batch(Y: np.ndarray, C: np.ndarray, W: np.ndarray, ell: float) -> tuple[np.ndarray, np.ndarray]:
    """δ (B, m) and ∇δ (B, m, m) ([b, j, i] = ∂δ_j/∂y_i) at the rows of Y (B, m)."""
    B, m = Y.shape
    D = np.empty((B, m))
    G = np.empty((B, m, m))
    still = np.zeros(m)
    curv = np.empty(m)
    for b in range(B):
        _field(Y[b], still, C, W, ell, D[b], G[b], curv)
    return D, G


@njit
def max_slope(Y: np.ndarray, C: np.ndarray, W: np.ndarray, ell: float) -> float:
    """The largest spectral norm of ∇δ over the rows of Y (B, m) (the warp's sampled Lipschitz constant)."""
    _, G = displacement_batch(Y, C, W, ell)
    best = 0.0
    for b in range(Y.shape[0]):
        best = max(best, float(np.linalg.norm(G[b], 2)))
    return best


def apply(Y: ArrayLike, C: ArrayLike, W: ArrayLike, ell: float) -> np.ndarray:
    """ψ(Y) = Y + δ(Y), (B, m) (m)."""
    Y = np.ascontiguousarray(np.asarray(Y, dtype=np.float64).reshape(-1, np.asarray(C).shape[1]))
    D, _ = displacement_batch(Y, np.ascontiguousarray(C, dtype=np.float64), np.ascontiguousarray(W, np.float64),
                              float(ell))
    return Y + D


def inverse(Z: ArrayLike, C: ArrayLike, W: ArrayLike, ell: float, tol: float = 1e-12,
            max_iter: int = 200) -> np.ndarray:
    """ψ⁻¹(Z) (B, m) by the fixed point y ← Z − δ(y), a contraction when Lip δ < 1 (error shrinks
    by that factor per iteration); raises ValueError if it has not converged to ``tol`` (m)."""
    Z = np.ascontiguousarray(np.asarray(Z, dtype=np.float64).reshape(-1, np.asarray(C).shape[1]))
    C = np.ascontiguousarray(C, dtype=np.float64)
    W = np.ascontiguousarray(W, dtype=np.float64)
    Y = Z.copy()
    for _ in range(max_iter):
        D, _ = displacement_batch(Y, C, W, float(ell))
        Yn = Z - D
        step = float(np.abs(Yn - Y).max()) if len(Y) else 0.0
        Y = Yn
        if step < tol:
            return Y
    raise ValueError(f"warp inverse did not converge in {max_iter} iterations (last step {step:.3g} m): "
                     "the warp is not a contraction there")
