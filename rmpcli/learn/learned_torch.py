"""Every learned leaf of a tree at once, in torch, for the training tree (:mod:`rmpcli.learn.tree_torch`) when
they share one shape (metric layers, numbers of potential and warp centres): one batched product per layer, not
one per leaf. The engine's formulas (:mod:`rmpcli.engine.potential`, ``.metric``, ``.warp``)."""

from __future__ import annotations

import torch

Tensor = torch.Tensor


def potential_grad(y: Tensor, C: Tensor, bias: Tensor, tilt: Tensor, sigma: Tensor, eta: Tensor) -> Tensor:
    """∇Φ (B, G, 3) at ``y`` (B, G, 3) leaf coordinates m (B states, G leaves); ``C`` (G, T, 3) m (T centres),
    ``bias`` (G, T) m, ``tilt`` (G, 3), ``sigma``, ``eta`` (G,)."""
    k = (0.5 / (sigma * sigma))[None, :, None]
    et = eta[None, :, None]
    d = y[:, :, None, :] - C[None]  # (B, G, T, 3)
    r2 = (d * d).sum(-1)
    w = torch.softmax(-k * r2, dim=2)
    r = torch.sqrt(r2 + 1e-300)
    er = et * r
    u = torch.exp(-2.0 * er)
    phi = r + torch.log1p(u) / et + bias[None]
    coef = torch.where(er < 1e-4, et * (1.0 - er * er / 3.0), (1.0 - u) / ((1.0 + u) * r))
    sd = torch.einsum("bgt,bgtm->bgm", w, d)
    scd = torch.einsum("bgt,bgtm->bgm", w * coef, d)
    spd = torch.einsum("bgt,bgtm->bgm", w * phi, d)
    pbar = (w * phi).sum(2, keepdim=True)
    return scd + (pbar * sd - spd) * (2.0 * k) - tilt[None]


def _lower(diag: Tensor, off: Tensor, m: int) -> Tensor:
    """(…, m, m) lower triangular from its diagonal (…, m) and strictly lower entries (…, m(m−1)/2) in row-major
    order (1,0), (2,0), (2,1), … (``torch.tril_indices``)."""
    zero = torch.zeros_like(diag[..., 0])
    rows, k = [], 0
    for i in range(m):
        row = []
        for c in range(m):
            if c < i:
                row.append(off[..., k])
                k += 1
            else:
                row.append(diag[..., i] if c == i else zero)
        rows.append(torch.stack(row, -1))
    return torch.stack(rows, -2)


def metric(y: Tensor, yd: Tensor, layers: list[tuple[Tensor, Tensor]], shift: Tensor, scale: Tensor, clamp: Tensor,
           eps: Tensor) -> tuple[Tensor, Tensor]:
    """L (B, G, m, m) and ξ_M (B, G, m) at ``y``, ``yd`` (B, G, m) leaf coordinates (m, m/s; B states, G leaves):
    ``layers`` [(Wᵀ (G, n_in, n_out), bias (G, n_out))], ``shift`` (G, m), ``scale``, ``clamp``, ``eps`` (G,)
    (the engine's forward pass with one tangent, then its reverse pass)."""
    m = y.shape[-1]
    z = (y - shift[None]) / scale[None, :, None]
    c = clamp[None, :, None]
    live = [(torch.abs(z) < c).to(y.dtype)]
    h = torch.maximum(torch.minimum(z, c), -c)
    t = live[0] * yd / scale[None, :, None]
    for li, (WT, b) in enumerate(layers):
        h = torch.einsum("bgi,gio->bgo", h, WT) + b[None]
        t = torch.einsum("bgi,gio->bgo", t, WT)
        if li < len(layers) - 1:
            on = (h > 0.0).to(y.dtype)
            live.append(on)
            h = h * on
            t = t * on
    sg = torch.sign(h[..., :m])
    L = _lower(torch.abs(h[..., :m]) + eps[None, :, None], h[..., m:], m)
    Ld = _lower(sg * t[..., :m], t[..., m:], m)
    u = (L * yd[..., None]).sum(-2)  # Lᵀẏ
    u2 = (Ld * yd[..., None]).sum(-2)
    xi = (Ld @ u[..., None])[..., 0] + (L @ u2[..., None])[..., 0]
    rows, cols = torch.tril_indices(m, m, -1)
    G = torch.cat([sg * yd * u, yd[..., rows] * u[..., cols]], -1)
    for li in range(len(layers) - 1, -1, -1):
        G = torch.einsum("bgo,gio->bgi", G, layers[li][0]) * live[li]
    return L, xi - G / scale[None, :, None]


def warp(y: Tensor, yd: Tensor, J: Tensor, hh: Tensor, C: Tensor, W: Tensor, ell: Tensor
         ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """(ψ(y), J_ψẏ, J_ψJ, J_ψ·hh + ẏᵀ∇²ψẏ) at ``y``, ``yd`` (B, G, 3) leaf coordinates (m, m/s; B states,
    G leaves) with ``C``, ``W`` (G, K, 3) m (K warp centres), ``ell`` (G,) m; ``J`` (B, G, 3, n)."""
    inv2 = (1.0 / (ell * ell))[None, :, None]
    d = y[:, :, None, :] - C[None]  # (B, G, K, 3)
    kern = torch.exp(-0.5 * (d * d).sum(-1) * inv2)  # (B, G, K)
    dy = (d * yd[:, :, None, :]).sum(-1)
    yy = (yd * yd).sum(-1, keepdim=True)
    delta = torch.einsum("bgk,gkj->bgj", kern, W)
    Jd = -torch.einsum("bgk,gkj,bgki->bgji", kern, W, d) * inv2[..., None]
    curv = torch.einsum("bgk,gkj->bgj", kern * (dy * dy * inv2 - yy) * inv2, W)
    Jp = torch.eye(3, dtype=y.dtype) + Jd
    return y + delta, (Jp @ yd[..., None])[..., 0], Jp @ J, (Jp @ hh[..., None])[..., 0] + curv
