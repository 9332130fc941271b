"""RMP algebra (METHOD.md §1–2): natural/canonical forms, pullback, combine, resolve.

Conventions (every function is batched, batch first; float32 and float64 both work, the
result has the inputs' dtype):

- ``B`` batch size, ``n`` the parent (e.g. root/joint) dimension, ``m`` the child dimension.
- Natural RMP ``(f, M)``: force ``f`` (B, n) and metric ``M`` (B, n, n), symmetric positive
  semi-definite. ``f = M a``; ``f`` has units of metric × (parent units)/s².
- Canonical RMP ``(a, M)``: acceleration ``a`` (B, n) in parent units/s².
- Task-map Jacobian ``J`` (B, m, n) = ∂y/∂x (child units per parent unit), and the curvature
  term ``jdot_xd`` (B, m) = J̇(x, ẋ) ẋ in child units/s².

All frames are the parent's coordinates of the edge being pulled back; nothing here knows
about Cartesian frames.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import torch


class NaturalRMP(NamedTuple):
    """``f`` (B, n) force, ``M`` (B, n, n) metric (natural form, f = M a)."""

    f: torch.Tensor
    M: torch.Tensor

    def to_canonical(self, rcond: float = 1e-10) -> CanonicalRMP:
        return CanonicalRMP(resolve(self.f, self.M, rcond), self.M)


class CanonicalRMP(NamedTuple):
    """``a`` (B, n) acceleration, ``M`` (B, n, n) metric (canonical form)."""

    a: torch.Tensor
    M: torch.Tensor

    def to_natural(self) -> NaturalRMP:
        return NaturalRMP(torch.einsum("bij,bj->bi", self.M, self.a), self.M)


def pullback(
    f: torch.Tensor, M: torch.Tensor, J: torch.Tensor, jdot_xd: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pull a child natural RMP back through one edge.

    ``f`` (B, m), ``M`` (B, m, m) child RMP; ``J`` (B, m, n); ``jdot_xd`` (B, m) = J̇ ẋ.
    Returns ``(Jᵀ (f − M J̇ẋ)`` (B, n), ``Jᵀ M J`` (B, n, n)).
    """
    g = f - (M @ jdot_xd[..., None])[..., 0]  # (B, m)
    jt = J.transpose(-1, -2)  # (B, n, m)
    f_parent = (jt @ g[..., None])[..., 0]
    m_parent = jt @ (M @ J)
    return f_parent, m_parent


def combine(rmps: Iterable[tuple[torch.Tensor, torch.Tensor]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Sum natural RMPs on the same space: ``(Σ f_k`` (B, n), ``Σ M_k`` (B, n, n))."""
    items = list(rmps)
    if not items:
        raise ValueError("combine() needs at least one RMP")
    f_tot, m_tot = items[0]
    for f, M in items[1:]:
        f_tot = f_tot + f
        m_tot = m_tot + M
    return f_tot, m_tot


def _cutoff(rcond: float, n: int, dtype: torch.dtype) -> float:
    """Relative singular-value cutoff: ``rcond``, but never below n·eps of the dtype."""
    return max(float(rcond), n * torch.finfo(dtype).eps)


def resolve(f: torch.Tensor, M: torch.Tensor, rcond: float = 1e-10) -> torch.Tensor:
    """a = M^† f, (B, n), per batch element.

    Fast path: a batched Cholesky solve, used for every element whose metric factors and is
    not numerically singular (smallest Cholesky pivot L_ii² above ``tol`` × the largest, with
    ``tol = max(rcond, n·eps(dtype))``). The other elements (e.g. a joint that no leaf
    constrains) fall back to the Moore–Penrose pseudo-inverse with the same relative cutoff on
    the eigenvalues, which gives the minimum-norm least-squares solution. ``f`` (B, n) and
    ``M`` (B, n, n) symmetric positive semi-definite. Elements with non-finite ``f`` or ``M``
    come back as NaN rows (the others are still solved).
    """
    n = M.shape[-1]
    tol = _cutoff(rcond, n, M.dtype)
    low, info = torch.linalg.cholesky_ex(M)
    piv = torch.diagonal(low, dim1=-2, dim2=-1) ** 2  # (B, n)
    good = (info == 0) & (piv.amin(-1) > tol * piv.amax(-1))
    if bool(good.all()):
        return torch.cholesky_solve(f[..., None], low)[..., 0]
    out = torch.full_like(f, float("nan"))  # non-finite inputs give NaN rows, not an exception
    if bool(good.any()):
        out[good] = torch.cholesky_solve(f[good][..., None], low[good])[..., 0]
    bad = ~good & torch.isfinite(M).all(-1).all(-1) & torch.isfinite(f).all(-1)
    if bool(bad.any()):
        pinv = torch.linalg.pinv(M[bad], rtol=tol, hermitian=True)
        out[bad] = (pinv @ f[bad][..., None])[..., 0]
    return out


def pushforward(taskmap, x: torch.Tensor, xd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Child state ``(y, ẏ) = (ψ(x), J(x) ẋ)``, each (B, m), from a :class:`TaskMap`."""
    y, yd, _, _ = taskmap(x, xd)
    return y, yd
