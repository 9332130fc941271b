"""Task maps ψ: parent (x, ẋ) -> child (y, ẏ, J, J̇ẋ), batched (METHOD.md §2 pushforward).

Every map is a callable ``tm(x, xd) -> MapOutput(y, yd, J, jdot_xd)`` with

- ``x``, ``xd`` (B, n): parent position and velocity (parent units, units/s);
- ``y``, ``yd`` (B, m): child position ψ(x) and velocity J ẋ;
- ``J`` (B, m, n): ∂ψ/∂x;
- ``jdot_xd`` (B, m): J̇(x, ẋ) ẋ = Σ_jk ∂²ψ/∂x_j∂x_k ẋ_j ẋ_k (child units/s²).

Maps take the dtype of ``x`` (float32 or float64); parameters are stored in float64 and cast.

Batched parameters. Where a map's parameter may be batched (a pose ``R`` (B, 3, 3), an obstacle
centre (B, 3)), its leading dimension Bp must equal the number of rows of ``x`` or divide it:
rows are then taken in consecutive groups, row r using parameter r // (rows / Bp). The tree
folds K points of one batch element into rows b·K + k, so a per-batch-element pose works
there too.

Frames. :class:`RigidTransform` and the obstacles take points in the robot's *base* frame
(metres); rotation matrices have the frame's axes as columns, expressed in the base frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Protocol, runtime_checkable

import torch


class MapOutput(NamedTuple):
    y: torch.Tensor  # (B, m)
    yd: torch.Tensor  # (B, m)
    J: torch.Tensor  # (B, m, n)
    jdot_xd: torch.Tensor  # (B, m)


@runtime_checkable
class TaskMap(Protocol):
    def __call__(self, x: torch.Tensor, xd: torch.Tensor) -> MapOutput: ...


def _t(v) -> torch.Tensor:
    """Store a parameter as a float64 tensor (tensors keep their dtype until cast at call time)."""
    if isinstance(v, torch.Tensor):
        return v.detach()
    return torch.as_tensor(v, dtype=torch.float64)


def _rows(p: torch.Tensor, rows: int, core_ndim: int, dtype: torch.dtype) -> torch.Tensor:
    """Cast ``p`` and, if it is batched (ndim > core_ndim), match it to ``rows`` rows."""
    p = p.to(dtype)
    if p.dim() == core_ndim or p.shape[0] == rows:
        return p
    bp = p.shape[0]
    if rows % bp:
        raise ValueError(f"batched parameter with {bp} rows cannot serve {rows} rows")
    return p.repeat_interleave(rows // bp, dim=0)


def _safe_norm(v: torch.Tensor) -> torch.Tensor:
    """‖v‖ over the last axis, bounded away from 0 by the dtype's tiny (no NaN gradients)."""
    return torch.sqrt((v * v).sum(-1).clamp_min(torch.finfo(v.dtype).tiny))


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1)


def _sign(v: torch.Tensor) -> torch.Tensor:
    """sign with sign(0) = +1."""
    return torch.where(v < 0, -torch.ones_like(v), torch.ones_like(v))


# ---------------------------------------------------------------------------------------------
# elementary maps


class Identity:
    """y = x. J = I (B, n, n), J̇ẋ = 0."""

    def __call__(self, x: torch.Tensor, xd: torch.Tensor) -> MapOutput:
        b, n = x.shape
        eye = torch.eye(n, dtype=x.dtype, device=x.device).expand(b, n, n)
        return MapOutput(x, xd, eye, torch.zeros_like(x))

    def params(self) -> dict:
        return {"type": "identity"}


class JointCoordinate:
    """y = x[:, i:i+1] (B, 1): one joint (rad or m). J (B, 1, n) one-hot, J̇ẋ = 0."""

    def __init__(self, index: int) -> None:
        self.index = int(index)

    def __call__(self, x: torch.Tensor, xd: torch.Tensor) -> MapOutput:
        i = self.index
        b, n = x.shape
        jac = x.new_zeros(b, 1, n)
        jac[:, 0, i] = 1.0
        return MapOutput(x[:, i : i + 1], xd[:, i : i + 1], jac, x.new_zeros(b, 1))

    def params(self) -> dict:
        return {"type": "joint_coordinate", "index": self.index}


class RigidTransform:
    """Base-frame point -> shifted object-frame point: y = Rᵀ (x − t) − shift, (B, d).

    ``R`` (d, d) or (B, d, d): the object frame's orientation in the base frame (columns = its
    axes); ``t`` (d,) or (B, d): its origin in the base frame (m); ``shift`` (d,): the
    demonstrated goal in object coordinates (m), so the goal maps to y = 0. J = Rᵀ, J̇ẋ = 0
    (the pose is treated as constant within an evaluation: a moved object moves the goal on
    the next call to :meth:`set_pose`, its velocity is not fed forward).
    """

    def __init__(self, R=None, t=None, shift=None, dim: int = 3) -> None:
        self.dim = int(dim)
        self.shift = _t(torch.zeros(self.dim, dtype=torch.float64) if shift is None else shift)
        self.set_pose(torch.eye(self.dim, dtype=torch.float64) if R is None else R,
                      torch.zeros(self.dim, dtype=torch.float64) if t is None else t)

    def set_pose(self, R, t) -> None:
        """Update the object's pose: ``R`` (d, d) or (B, d, d), ``t`` (d,) or (B, d)."""
        self.R, self.t = _t(R), _t(t)

    def __call__(self, x: torch.Tensor, xd: torch.Tensor) -> MapOutput:
        b, d = x.shape
        rot = _rows(self.R, b, 2, x.dtype)
        t = _rows(self.t, b, 1, x.dtype)
        shift = self.shift.to(x.dtype)
        if rot.dim() == 2:
            y = (x - t) @ rot - shift  # (Rᵀ v)_i = Σ_j R_ji v_j
            yd = xd @ rot
            jac = rot.T.expand(b, d, d)
        else:
            jac = rot.transpose(-1, -2)
            y = (jac @ (x - t)[..., None])[..., 0] - shift
            yd = (jac @ xd[..., None])[..., 0]
        return MapOutput(y, yd, jac, torch.zeros_like(y))

    def params(self) -> dict:
        return {"type": "rigid_transform", "R": self.R.tolist(), "t": self.t.tolist(), "shift": self.shift.tolist()}


class Compose:
    """second ∘ first: J = J₂ J₁, J̇ẋ = J₂ (J̇₁ ẋ) + J̇₂(y₁, ẏ₁) ẏ₁."""

    def __init__(self, first: TaskMap, second: TaskMap) -> None:
        self.first = first
        self.second = second

    def __call__(self, x: torch.Tensor, xd: torch.Tensor) -> MapOutput:
        y1, yd1, j1, jd1 = self.first(x, xd)
        y2, yd2, j2, jd2 = self.second(y1, yd1)
        return MapOutput(y2, yd2, j2 @ j1, (j2 @ jd1[..., None])[..., 0] + jd2)

    def params(self) -> dict:
        p1 = self.first.params() if hasattr(self.first, "params") else {"type": type(self.first).__name__}
        p2 = self.second.params() if hasattr(self.second, "params") else {"type": type(self.second).__name__}
        return {"type": "compose", "first": p1, "second": p2}


# ---------------------------------------------------------------------------------------------
# obstacles: signed distance to the surface, its gradient and the curvature ẋᵀ ∇²d ẋ


class Obstacle:
    """Base class. ``distance(x, xd)`` -> (d (B,) m, ∇d (B, 3) unit vector, ẋᵀ∇²d ẋ (B,) m/s²).

    ``d`` is the signed distance from the point ``x`` (B, 3, base frame, m) to the surface:
    negative inside. ``xd`` (B, 3) m/s. Where the distance is only piecewise smooth (box,
    cylinder), the gradient and Hessian are those of the closest feature (face, edge, corner,
    rim, cap; inside: the nearest face).
    """

    def distance(self, x: torch.Tensor, xd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def params(self) -> dict:
        raise NotImplementedError


class Sphere(Obstacle):
    """Sphere: ``center`` (3,) or (B, 3) m, ``radius`` m."""

    def __init__(self, center, radius: float) -> None:
        self.center = _t(center)
        self.radius = float(radius)

    def distance(self, x, xd):
        c = _rows(self.center, x.shape[0], 1, x.dtype)
        v = x - c
        r = _safe_norm(v)
        u = v / r[:, None]
        ud = _dot(u, xd)
        return r - self.radius, u, (_dot(xd, xd) - ud * ud) / r

    def params(self) -> dict:
        return {"shape": "sphere", "center": self.center.tolist(), "radius": self.radius}


class Capsule(Obstacle):
    """Capsule: segment ``p0``–``p1`` ((3,) or (B, 3), m) swept by a ball of ``radius`` m."""

    def __init__(self, p0, p1, radius: float) -> None:
        self.p0, self.p1 = _t(p0), _t(p1)
        self.radius = float(radius)

    def distance(self, x, xd):
        b = x.shape[0]
        p0 = _rows(self.p0, b, 1, x.dtype)
        e = _rows(self.p1, b, 1, x.dtype) - p0
        ell2 = _dot(e, e).clamp_min(torch.finfo(x.dtype).tiny)
        e_hat = e / ell2.sqrt()[..., None]
        rel = x - p0
        s_raw = _dot(rel, e) / ell2
        s = s_raw.clamp(0.0, 1.0)
        v = rel - s[..., None] * e
        r = _safe_norm(v)
        u = v / r[:, None]
        # inside the segment's slab the distance is to a line: Hessian (P - u uᵀ)/r, P = I - ê êᵀ
        interior = ((s_raw > 0) & (s_raw < 1)).to(x.dtype)
        xd_eff = xd - (interior * _dot(xd, e_hat))[..., None] * e_hat
        ud = _dot(u, xd)
        return r - self.radius, u, (_dot(xd_eff, xd_eff) - ud * ud) / r

    def params(self) -> dict:
        return {"shape": "capsule", "p0": self.p0.tolist(), "p1": self.p1.tolist(), "radius": self.radius}


class Cylinder(Obstacle):
    """Finite solid cylinder with flat caps: ``center`` (3,)/(B, 3) m, ``axis`` (3,)/(B, 3)
    (normalised here), ``radius`` m, ``half_length`` m (caps at center ± half_length·axis)."""

    def __init__(self, center, axis, radius: float, half_length: float) -> None:
        self.center = _t(center)
        self.axis = _t(axis)
        self.radius = float(radius)
        self.half_length = float(half_length)

    def distance(self, x, xd):
        b = x.shape[0]
        c = _rows(self.center, b, 1, x.dtype)
        ax = _rows(self.axis, b, 1, x.dtype)
        ax = ax / _safe_norm(ax)[..., None]
        v = x - c
        a = _dot(v, ax)  # axial coordinate
        wv = v - a[..., None] * ax
        rho = _safe_norm(wv)
        w = wv / rho[..., None]  # radial unit vector
        sg = _sign(a)
        dr = rho - self.radius
        da = a.abs() - self.half_length
        w_xd, a_xd = _dot(w, xd), _dot(ax, xd)
        p_xd2 = _dot(xd, xd) - a_xd * a_xd  # ‖(I - â âᵀ) ẋ‖²
        # side (distance to the lateral surface): d = ρ - R, ∇²d = (P - w wᵀ)/ρ
        side_curv = (p_xd2 - w_xd * w_xd) / rho
        # cap: d = |a| - h, ∇d = sign(a) â, ∇²d = 0
        # rim (closest point on a cap's circle): d = √(dr² + da²); with F = d²/2,
        # ∇F = dr w + da sign(a) â, ∇²F = w wᵀ + â âᵀ + dr (P - w wᵀ)/ρ, ∇²d = (∇²F - ∇d ∇dᵀ)/d
        rim = (dr > 0) & (da > 0)
        d_rim = torch.sqrt(torch.where(rim, dr * dr + da * da, torch.ones_like(dr)))
        g_rim = (dr[..., None] * w + (da * sg)[..., None] * ax) / d_rim[..., None]
        f_curv = w_xd * w_xd + a_xd * a_xd + dr * (p_xd2 - w_xd * w_xd) / rho
        rim_curv = (f_curv - _dot(g_rim, xd) ** 2) / d_rim
        is_side = (~rim) & (dr >= da)
        d = torch.where(rim, d_rim, torch.where(is_side, dr, da))
        grad = torch.where(rim[..., None], g_rim, torch.where(is_side[..., None], w, sg[..., None] * ax))
        curv = torch.where(rim, rim_curv, torch.where(is_side, side_curv, torch.zeros_like(dr)))
        return d, grad, curv

    def params(self) -> dict:
        return {"shape": "cylinder", "center": self.center.tolist(), "axis": self.axis.tolist(),
                "radius": self.radius, "half_length": self.half_length}


class Box(Obstacle):
    """Oriented box: ``center`` (3,)/(B, 3) m, ``half_extents`` (3,) m, ``R`` (3, 3)/(B, 3, 3)
    the box axes (columns) in the base frame (default: axis-aligned)."""

    def __init__(self, center, half_extents, R=None) -> None:
        self.center = _t(center)
        self.half_extents = _t(half_extents)
        self.R = _t(torch.eye(3, dtype=torch.float64) if R is None else R)

    def distance(self, x, xd):
        b = x.shape[0]
        c = _rows(self.center, b, 1, x.dtype)
        rot = _rows(self.R, b, 2, x.dtype)
        h = self.half_extents.to(x.dtype)
        if rot.dim() == 2:
            p, pd = (x - c) @ rot, xd @ rot  # local coordinates Rᵀ(x - c), Rᵀ ẋ
        else:
            p = torch.einsum("bji,bj->bi", rot, x - c)
            pd = torch.einsum("bji,bj->bi", rot, xd)
        s = _sign(p)
        q = p.abs() - h
        pos = q > 0
        outside = pos.any(-1)
        # outside: d = ‖max(q, 0)‖, ∇d = s·q₊/d, ∇²d = (diag(1[q>0]) - ∇d ∇dᵀ)/d (local)
        qp = q.clamp_min(0.0)
        d_out = _safe_norm(qp)
        g_out = s * qp / d_out[..., None]
        curv_out = ((pd * pd * pos).sum(-1) - _dot(g_out, pd) ** 2) / d_out
        # inside: d = max_i q_i (nearest face k), ∇d = s_k e_k, ∇²d = 0
        d_in, k = q.max(-1)
        g_in = torch.nn.functional.one_hot(k, 3).to(x.dtype) * s
        d = torch.where(outside, d_out, d_in)
        g_loc = torch.where(outside[..., None], g_out, g_in)
        curv = torch.where(outside, curv_out, torch.zeros_like(d_out))
        grad = g_loc @ rot.T if rot.dim() == 2 else torch.einsum("bij,bj->bi", rot, g_loc)
        return d, grad, curv

    def params(self) -> dict:
        return {"shape": "box", "center": self.center.tolist(), "half_extents": self.half_extents.tolist(),
                "R": self.R.tolist()}


def sphere(center, radius: float) -> Sphere:
    return Sphere(center, radius)


def box(center, half_extents, R=None) -> Box:
    return Box(center, half_extents, R)


def cylinder(center, axis, radius: float, half_length: float) -> Cylinder:
    return Cylinder(center, axis, radius, half_length)


def capsule(p0, p1, radius: float) -> Capsule:
    return Capsule(p0, p1, radius)


OBSTACLE_SHAPES: dict[str, type] = {"sphere": Sphere, "box": Box, "cylinder": Cylinder, "capsule": Capsule}


def obstacle_from_params(p: dict) -> Obstacle:
    """Inverse of ``Obstacle.params()``: ``{"shape": name, **constructor arguments}``."""
    kw = dict(p)
    return OBSTACLE_SHAPES[kw.pop("shape")](**kw)


class SphereDistance:
    """Body spheres (centres x (B, 3) base frame, m) -> clearance to an obstacle.

    ``radius``: one radius (m) for every row, or a sequence of K radii for a multi-point leaf
    whose rows are b·K + i (point i of batch element b, as :class:`~rmpcli.rmp.tree.RMPTree`
    folds them), so spheres of every size are served by one leaf.
    y (B, 1) = signed distance from x to the obstacle surface − radius (m; negative =
    penetration), J (B, 1, 3) = ∇dᵀ, J̇ẋ (B, 1) = ẋᵀ ∇²d ẋ (m/s²).
    """

    def __init__(self, obstacle: Obstacle, radius: float | Sequence[float] = 0.0) -> None:
        self.obstacle = obstacle
        if isinstance(radius, (int, float)):
            self.radius: float | list[float] = float(radius)
            self._radii = None
        else:
            self.radius = [float(r) for r in radius]
            self._radii = torch.tensor(self.radius, dtype=torch.float64)

    def __call__(self, x: torch.Tensor, xd: torch.Tensor) -> MapOutput:
        d, g, curv = self.obstacle.distance(x, xd)
        if self._radii is None:
            y = d - float(self.radius)  # type: ignore[arg-type]
        else:
            k = self._radii.shape[0]
            y = (d.reshape(-1, k) - self._radii.to(d.dtype)).reshape(-1)
        return MapOutput(y[:, None], _dot(g, xd)[:, None], g[:, None, :], curv[:, None])

    def params(self) -> dict:
        return {"type": "sphere_distance", "radius": self.radius, "obstacle": self.obstacle.params()}
