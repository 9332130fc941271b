"""The hand-designed leaves of :mod:`rmpcli.engine.leaves` in torch, batched, for training through the tree:
each mirrors its engine kernel term for term, has no trainable parameter and is differentiable in the state
(the fine-tune's rollouts need that)."""

from __future__ import annotations

import torch

from rmpcli.engine.leaves import (
    BAR_DA,
    BAR_DAMP,
    BAR_DMIN,
    BAR_EPS,
    BAR_GAIN,
    BAR_V0,
    BAR_W,
    BOX,
    CAPSULE,
    CYLINDER,
    GOAL_ALPHA,
    GOAL_C,
    GOAL_DAMP,
    GOAL_ELL,
    GOAL_EPS,
    GOAL_GAIN,
    PLANE,
    SPHERE,
)

Tensor = torch.Tensor
TINY = 2.2250738585072014e-308  # the engine's floor under a squared norm


def goal(v: Tensor, yd: Tensor, p: Tensor) -> tuple[Tensor, Tensor]:
    """Goal attractor (:func:`rmpcli.engine.leaves.goal_row`) at v = y − goal, ẏ (B, 3) (B states; m, m/s):
    f (B, 3), M (B, 3, 3)."""
    gain, alpha, damp = p[GOAL_GAIN], p[GOAL_ALPHA], p[GOAL_DAMP]
    c, ell2, eps = p[GOAL_C], p[GOAL_ELL] ** 2, p[GOAL_EPS]
    s = (v * v).sum(-1, keepdim=True)
    vy = (v * yd).sum(-1, keepdim=True)
    yy = (yd * yd).sum(-1, keepdim=True)
    gam = c / (ell2 + s)
    iso = ell2 * gam + eps
    r = torch.sqrt(s).clamp_min(1e-30)
    coef = gain * (c + eps) * torch.tanh(alpha * r) / r
    g2c = gam * gam / c if float(c) != 0.0 else torch.zeros_like(gam)
    a1 = -2.0 * ell2 * g2c * vy
    a2 = gam * yy + ell2 * g2c * yy - g2c * vy * vy
    myd = iso * yd + gam * vy * v
    f = -coef * v - damp * myd - (a1 * yd + a2 * v)
    M = gam[..., None] * v[:, :, None] * v[:, None, :] + iso[..., None] * torch.eye(3, dtype=v.dtype)
    return f, M


def barrier(s: Tensor, sd: Tensor, p: Tensor) -> tuple[Tensor, Tensor]:
    """The 1-D barrier GDS (:func:`rmpcli.engine.leaves.barrier_1d`) at clearances ``s`` and rates ``sd``
    (any shape): f, M of that shape."""
    da, dmin = p[BAR_DA], p[BAR_DMIN]
    sc = torch.clamp(s, min=float(dmin))
    inv = da / sc
    h = torch.clamp(inv - 1.0, min=0.0)
    dh = torch.where(h > 0.0, -(inv / sc), torch.zeros_like(h))
    h = h + dh * (s - sc)
    v2 = p[BAR_V0] * p[BAR_V0]
    neg = torch.clamp(sd, max=0.0)
    n2 = neg * neg
    den = 1.0 / (n2 + v2)
    u = p[BAR_EPS] + n2 * den
    w = p[BAR_W] * h * h
    G = w * u
    M = w * (u + n2 * v2 * den * den)
    f = -p[BAR_GAIN] * da * h * dh - p[BAR_DAMP] * G * sd - p[BAR_W] * h * dh * u * sd * sd
    return f, M


def joint_limit(q: Tensor, qd: Tensor, lower: Tensor, upper: Tensor, p: Tensor) -> tuple[Tensor, Tensor]:
    """Both barriers per joint at ``q``, ``qd`` (B, n) rad, rad/s (B states), limits (n,) rad: f (B, n), the
    metric's diagonal (B, n)."""
    f1, m1 = barrier(q - lower, qd, p)
    f2, m2 = barrier(upper - q, -qd, p)
    return f1 - f2, m1 + m2


def damping(qd: Tensor, p: Tensor) -> tuple[Tensor, Tensor]:
    """M = weight·I, f = −gain·weight·q̇ at ``qd`` (B, n) rad/s: f (B, n), diagonal (B, n)."""
    gain, weight = p[0], p[1]
    return -gain * weight * qd, weight * torch.ones_like(qd)


def velocity_cap(qd: Tensor, limit: Tensor, p: Tensor) -> tuple[Tensor, Tensor]:
    """f_i = −weight·gain·b(z_i)·q̇_i with z = |q̇_i|/limit_i (:func:`~rmpcli.engine.leaves.velocity_cap_row`),
    ``qd`` (B, n) rad/s, ``limit`` (n,) rad/s: f (B, n), diagonal (B, n)."""
    gain, weight, max_ratio = p[0], p[1], p[2]
    z2 = (qd / limit) ** 2
    b = z2 / torch.clamp(1.0 - z2, min=float(1.0 - max_ratio * max_ratio))
    return -weight * gain * b * qd, weight * torch.ones_like(qd)


def posture(q: Tensor, qd: Tensor, target: Tensor, p: Tensor) -> tuple[Tensor, Tensor]:
    """f = −weight·(gain·(q − q*) + damping·q̇), M = weight·I at ``q``, ``qd`` (B, n) rad, rad/s, q* ``target``
    (n,) rad: f (B, n), diagonal (B, n)."""
    gain, damp, weight = p[0], p[1], p[2]
    return -weight * (gain * (q - target) + damp * qd), weight * torch.ones_like(qd)


def _norm(v: Tensor) -> Tensor:
    return torch.sqrt(torch.clamp((v * v).sum(-1), min=TINY))


def _dot(a: Tensor, b: Tensor) -> Tensor:
    return (a * b).sum(-1)


def obstacle_distance(shape: int, p: Tensor, x: Tensor, xd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """(d, ∇d, ẋᵀ∇²dẋ) of points ``x`` (..., 3) m moving at ``xd`` (..., 3) m/s
    (:func:`rmpcli.engine.leaves.obstacle_distance`; the closest feature's where only piecewise smooth)."""
    if shape == SPHERE:
        v = x - p[0:3]
        r = _norm(v)
        g = v / r[..., None]
        ud = _dot(g, xd)
        return r - p[3], g, (_dot(xd, xd) - ud * ud) / r
    if shape == CAPSULE:
        e = p[3:6] - p[0:3]
        ell2 = torch.clamp(_dot(e, e), min=TINY)
        rel = x - p[0:3]
        s_raw = _dot(rel, e) / ell2
        s = torch.clamp(s_raw, 0.0, 1.0)
        v = rel - s[..., None] * e
        r = _norm(v)
        g = v / r[..., None]
        eh = e / torch.sqrt(ell2)
        inside = ((s_raw > 0.0) & (s_raw < 1.0))[..., None]
        xe = torch.where(inside, xd - _dot(xd, eh)[..., None] * eh, xd)
        ud = _dot(g, xd)
        return r - p[6], g, (_dot(xe, xe) - ud * ud) / r
    if shape == PLANE:
        n = p[3:6].expand_as(x)
        return _dot(n, x - p[0:3]), n, torch.zeros_like(x[..., 0])
    if shape == CYLINDER:
        return _cylinder(p, x, xd)
    if shape == BOX:
        return _box(p, x, xd)
    raise ValueError(f"obstacle shape code {shape} has no torch distance")


def _cylinder(p: Tensor, x: Tensor, xd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    ax = p[3:6]
    v = x - p[0:3]
    a = _dot(v, ax.expand_as(v))
    wv = v - a[..., None] * ax
    rho = _norm(wv)
    w = wv / rho[..., None]
    sg = torch.where(a < 0.0, -torch.ones_like(a), torch.ones_like(a))
    dr = rho - p[6]
    da = torch.abs(a) - p[7]
    w_xd = _dot(w, xd)
    a_xd = _dot(ax.expand_as(xd), xd)
    p_xd2 = _dot(xd, xd) - a_xd * a_xd
    rim = (dr > 0.0) & (da > 0.0)
    d_rim = torch.sqrt(torch.clamp(dr * dr + da * da, min=TINY))
    g_rim = (dr[..., None] * w + (da * sg)[..., None] * ax) / d_rim[..., None]
    f_curv = w_xd * w_xd + a_xd * a_xd + dr * (p_xd2 - w_xd * w_xd) / rho
    c_rim = (f_curv - _dot(g_rim, xd) ** 2) / d_rim
    side = (~rim) & (dr >= da)
    g_cap = sg[..., None] * ax
    d = torch.where(rim, d_rim, torch.where(side, dr, da))
    g = torch.where(rim[..., None], g_rim, torch.where(side[..., None], w, g_cap))
    c = torch.where(rim, c_rim, torch.where(side, (p_xd2 - w_xd * w_xd) / rho, torch.zeros_like(rho)))
    return d, g, c


def _box(p: Tensor, x: Tensor, xd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    R = p[6:15].reshape(3, 3)  # row-major; columns = the box axes in the base frame
    pl = (x - p[0:3]) @ R  # local coordinates Rᵀ(x − c)
    pd = xd @ R
    sgn = torch.where(pl < 0.0, -torch.ones_like(pl), torch.ones_like(pl))
    q = torch.abs(pl) - p[3:6]
    outside = (q > 0.0).any(-1)
    qp = torch.clamp(q, min=0.0)
    d_out = _norm(qp)
    g_out = sgn * qp / d_out[..., None]
    s = (torch.where(q > 0.0, pd * pd, torch.zeros_like(pd))).sum(-1)
    c_out = (s - _dot(g_out, pd) ** 2) / d_out
    k = torch.argmax(q, dim=-1, keepdim=True)  # the engine keeps the first of equal maxima, as argmax does
    d_in = torch.gather(q, -1, k)[..., 0]
    g_in = torch.zeros_like(q).scatter(-1, k, torch.gather(sgn, -1, k))
    d = torch.where(outside, d_out, d_in)
    gl = torch.where(outside[..., None], g_out, g_in)
    c = torch.where(outside, c_out, torch.zeros_like(d_out))
    return d, gl @ R.T, c
