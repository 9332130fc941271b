"""Small dense linear algebra for RMPflow's root: q̈ = M^† f (one row at a time, in place; method: :func:`resolve_row`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from rmpcli.engine._jit import njit

EPS64 = float(np.finfo(np.float64).eps)


@njit
def cholesky_solve_row(f: np.ndarray, M: np.ndarray, tol: float, low: np.ndarray, out: np.ndarray) -> bool:
    """Solve M out = f by Cholesky into ``out``; False (out untouched) if M is not safely PD.

    ``low`` (n, n) scratch for the factor."""
    n = M.shape[0]
    dmax = 0.0
    dmin = np.inf
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        low[j, j] = d
        dmax = max(dmax, s)
        dmin = min(dmin, s)
        for i in range(j + 1, n):
            s2 = M[i, j]
            for k in range(j):
                s2 -= low[i, k] * low[j, k]
            low[i, j] = s2 / d
    if not dmin > tol * dmax:
        return False
    y = np.empty(n)
    for i in range(n):
        s = f[i]
        for k in range(i):
            s -= low[i, k] * y[k]
        y[i] = s / low[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= low[k, i] * out[k]
        out[i] = s / low[i, i]
    return True


@njit
def resolve_row(f: np.ndarray, M: np.ndarray, rcond: float, out: np.ndarray) -> None:
    """out = M^† f: ``f`` (n,), ``M`` (n, n) symmetric positive semi-definite, ``out`` (n,).

    A Cholesky factorisation is used when every pivot is positive and the smallest squared
    pivot L_ii² exceeds ``tol`` × the largest, ``tol = max(rcond, n·eps)``; otherwise the
    Moore–Penrose pseudo-inverse with the same relative cutoff on the singular values (the
    minimum-norm least-squares solution, e.g. for a joint no leaf constrains). Non-finite ``f`` or
    ``M`` give a NaN row.
    """
    n = M.shape[0]
    tol = max(rcond, n * 2.220446049250313e-16)
    for i in range(n):
        if not np.isfinite(f[i]):
            out[:] = np.nan
            return
        for j in range(n):
            if not np.isfinite(M[i, j]):
                out[:] = np.nan
                return
    low = np.zeros((n, n))
    if cholesky_solve_row(f, M, tol, low, out):
        return
    pinv = np.linalg.pinv(M, rcond=tol)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += pinv[i, j] * f[j]
        out[i] = s


@njit
def resolve_batch(F: np.ndarray, Ms: np.ndarray, rcond: float) -> np.ndarray:
    """Q̈ (B, n) = M_b^† f_b per row for F (B, n), Ms (B, n, n)."""
    b, n = F.shape
    out = np.empty((b, n))
    for r in range(b):
        resolve_row(F[r], Ms[r], rcond, out[r])
    return out


def resolve(f: ArrayLike, M: ArrayLike, rcond: float = 1e-10) -> np.ndarray:
    """a = M^† f for ``f`` (B, n), ``M`` (B, n, n) (float64 numpy), see :func:`resolve_row`."""
    f = np.ascontiguousarray(f, dtype=np.float64)
    M = np.ascontiguousarray(M, dtype=np.float64)
    return resolve_batch(f, M, float(rcond))
