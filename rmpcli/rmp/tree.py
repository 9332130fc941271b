"""The RMP-tree (RMPflow, METHOD.md §2): pushforward to the leaves, pullback, resolve at the root.

Root: joint space, ``q``, ``qd`` (B, n) (rad, rad/s). Leaves are attached either

- directly to the root through a task map ``(q, q̇) -> (y, ẏ, J, J̇ẋ)`` (maps may be
  :class:`~rmpcli.rmp.taskmaps.Compose`\\ d), or
- below a *shared map*: one expensive parent map evaluated once per call for all of its
  children, e.g. forward kinematics of P control points

      fn(q, qd) -> (x (B, P, d) base frame m, J (B, P, d, n), J̇q̇ (B, P, d) m/s²),

  a child selecting point k (``tree.point("fk", k)`` or ``parent=("fk", k)``), or several
  points at once (``parent=("fk", [k1, k2, ...])``: the same task map and leaf for each point,
  evaluated in one pass with the points folded into the batch, rows b·K + i).

Children of a shared map are pulled back into the point space first and summed there, then
one pullback through the shared map's Jacobians takes all points to the root (an RMPflow
internal node per point). :meth:`RMPTree.evaluate` returns the resolved root acceleration q̈
(B, n) rad/s²; :meth:`RMPTree.evaluate_parts` returns every leaf's RMP pulled back on its own
(for tests and plots); :meth:`RMPTree.energy` the tree's Lyapunov function.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import torch

from rmpcli.rmp.core import NaturalRMP, pullback, resolve
from rmpcli.rmp.taskmaps import Compose, Identity, JointCoordinate, MapOutput, TaskMap

SharedFn = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]


class Leaf(Protocol):
    """A leaf RMP: ``leaf(y, yd) -> (f (rows, m), M (rows, m, m))``; ``energy`` is needed only
    by :meth:`RMPTree.energy`."""

    def __call__(self, y: torch.Tensor, yd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]: ...


class SharedMap:
    """A named shared parent map; ``fn(q, qd) -> (x (B, P, d), J (B, P, d, n), J̇q̇ (B, P, d))``."""

    def __init__(self, name: str, fn: SharedFn) -> None:
        self.name = name
        self.fn = fn

    def point(self, k: int) -> SharedPoint:
        return SharedPoint(self, k)

    def __call__(self, q: torch.Tensor, qd: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(x, ẋ, J, J̇q̇): x, ẋ, J̇q̇ (B, P, d), J (B, P, d, n)."""
        x, jac, jd = self.fn(q, qd)
        xd = (jac @ qd[:, None, :, None])[..., 0]
        return x, xd, jac, jd


class SharedPoint:
    """Task map root -> point k of a shared map: y = x[:, k] (B, d), J (B, d, n), J̇q̇ (B, d).

    Called on its own it evaluates the whole shared map (use it inside a tree, which
    evaluates the shared map once per call for all its children).
    """

    def __init__(self, shared: SharedMap, index: int) -> None:
        self.shared = shared
        self.index = int(index)

    def __call__(self, q: torch.Tensor, qd: torch.Tensor) -> MapOutput:
        x, xd, jac, jd = self.shared(q, qd)
        k = self.index
        return MapOutput(x[:, k], xd[:, k], jac[:, k], jd[:, k])

    def params(self) -> dict:
        return {"type": "shared_point", "map": self.shared.name, "index": self.index}


@dataclass
class _Entry:
    name: str
    taskmap: TaskMap | None  # from the root, or from the point space when ``shared`` is set; None = identity
    leaf: Leaf
    shared: str | None = None
    points: list[int] = field(default_factory=list)


def _split_shared(taskmap) -> tuple[SharedPoint | None, TaskMap | None]:
    """If ``taskmap`` is a SharedPoint or a Compose chain starting with one, split it off."""
    if isinstance(taskmap, SharedPoint):
        return taskmap, None
    if isinstance(taskmap, Compose):
        head, rest = _split_shared(taskmap.first)
        if head is not None:
            return head, taskmap.second if rest is None else Compose(rest, taskmap.second)
    return None, taskmap


@dataclass
class TreeParts:
    """Output of :meth:`RMPTree.evaluate_parts` (B = batch, n = root dim).

    ``leaves[name]``: that leaf's RMP pulled back to the root, f (B, n), M (B, n, n), summed
    over its points for a multi-point leaf. ``leaf_space[name]``: dict of y, yd (rows, m) and
    the leaf's own f (rows, m), M (rows, m, m); rows = B·K for a leaf on K points.
    ``root``: Σ of ``leaves``; ``qdd`` (B, n): the resolved acceleration.
    """

    leaves: dict[str, NaturalRMP]
    leaf_space: dict[str, dict[str, torch.Tensor]]
    root: NaturalRMP
    qdd: torch.Tensor


class RMPTree:
    """RMP-tree on an n-D root. See the module docstring."""

    def __init__(self, root_dim: int, rcond: float = 1e-10) -> None:
        self.root_dim = int(root_dim)
        self.rcond = float(rcond)
        self._shared: dict[str, SharedMap] = {}
        self._leaves: dict[str, _Entry] = {}

    # -- building ----------------------------------------------------------------------------

    def add_shared_map(self, name: str, fn: SharedFn) -> SharedMap:
        """Register a parent map evaluated once per call; returns a handle (``.point(k)``)."""
        if name in self._shared:
            raise ValueError(f"shared map {name!r} already exists")
        sm = SharedMap(name, fn)
        self._shared[name] = sm
        return sm

    def point(self, shared: str, k: int) -> SharedPoint:
        """Task map root -> point ``k`` of shared map ``shared`` (composable)."""
        return self._shared[shared].point(k)

    def add_leaf(self, name: str, taskmap: TaskMap | None, leaf: Leaf,
                 parent: SharedPoint | tuple[str, int | Sequence[int]] | None = None) -> None:
        """Attach ``leaf`` (callable (y, ẏ) -> (f, M)) under ``taskmap``.

        ``parent=None``: ``taskmap`` maps the root (q, q̇); it may be, or start with (through
        ``Compose``), a :class:`SharedPoint`, which is then served from the shared evaluation.
        ``parent=("fk", k)`` or ``tree.point("fk", k)``: ``taskmap`` maps point k's space
        (None = the point itself). ``parent=("fk", [k1, ...])``: one leaf per listed point, the
        same ``taskmap`` and ``leaf`` for each, evaluated together.
        """
        if name in self._leaves:
            raise ValueError(f"leaf {name!r} already exists")
        if parent is None:
            head, rest = _split_shared(taskmap)
            if head is None:
                if taskmap is None:
                    raise ValueError("a root leaf needs a task map (use taskmaps.Identity())")
                self._leaves[name] = _Entry(name, taskmap, leaf)
                return
            parent, taskmap = head, rest
        if isinstance(parent, SharedPoint):
            shared, pts = parent.shared.name, [parent.index]
            if self._shared.get(shared) is not parent.shared:
                raise ValueError(f"shared map {shared!r} does not belong to this tree")
        else:
            shared, ks = parent
            pts = [int(ks)] if isinstance(ks, int) else [int(k) for k in ks]
        if shared not in self._shared:
            raise ValueError(f"unknown shared map {shared!r}; add it with add_shared_map first")
        if not pts:
            raise ValueError("parent needs at least one point index")
        self._leaves[name] = _Entry(name, taskmap, leaf, shared, pts)

    def remove_leaf(self, name: str) -> None:
        del self._leaves[name]

    @property
    def leaf_names(self) -> list[str]:
        return list(self._leaves)

    def leaf(self, name: str) -> Leaf:
        return self._leaves[name].leaf

    def taskmap(self, name: str) -> TaskMap | None:
        return self._leaves[name].taskmap

    def params(self) -> list[dict]:
        """JSON-able description: per leaf its name, parent, task map and leaf parameters."""
        out = []
        for e in self._leaves.values():
            tm = e.taskmap
            tmp = None if tm is None else (tm.params() if hasattr(tm, "params") else {"type": type(tm).__name__})
            lp = e.leaf.params() if hasattr(e.leaf, "params") else {"type": type(e.leaf).__name__}
            out.append({"name": e.name, "shared": e.shared, "points": list(e.points), "taskmap": tmp, "leaf": lp})
        return out

    # -- evaluation --------------------------------------------------------------------------

    def _select(self, include: Iterable[str] | None) -> list[_Entry]:
        if include is None:
            return list(self._leaves.values())
        names = list(include)
        missing = [n for n in names if n not in self._leaves]
        if missing:
            raise KeyError(f"unknown leaves {missing}")
        return [self._leaves[n] for n in names]

    @staticmethod
    def _gather(out: tuple[torch.Tensor, ...], pts: list[int]) -> tuple[torch.Tensor, ...]:
        """Rows (B·K, d) of the selected points' x, ẋ, and (B, K, d, n), (B, K, d) of J, J̇q̇."""
        x, xd, jac, jd = out
        b, _, d = x.shape
        if len(pts) == 1:
            k = pts[0]
            return x[:, k], xd[:, k], jac[:, k : k + 1], jd[:, k : k + 1]
        idx = torch.as_tensor(pts, device=x.device)
        return (x[:, idx].reshape(-1, d), xd[:, idx].reshape(-1, d), jac[:, idx], jd[:, idx])

    def _point_rmp(self, e: _Entry, xs: torch.Tensor, xds: torch.Tensor):
        """(f, M) of a shared-map child in its points' space, rows (B·K, d), (B·K, d, d)."""
        if e.taskmap is None:
            return e.leaf(xs, xds)
        y, yd, jac, jd = e.taskmap(xs, xds)
        f, M = e.leaf(y, yd)
        return pullback(f, M, jac, jd)

    def root_rmp(self, q: torch.Tensor, qd: torch.Tensor, include: Iterable[str] | None = None) -> NaturalRMP:
        """Root natural RMP (f (B, n), M (B, n, n)) summed over the leaves (or ``include``)."""
        b, n = q.shape
        f = q.new_zeros(b, n)
        M = q.new_zeros(b, n, n)
        shared_out: dict[str, tuple[torch.Tensor, ...]] = {}
        acc: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        for e in self._select(include):
            if e.shared is None:
                tm = e.taskmap
                if isinstance(tm, Identity):
                    fl, ml = e.leaf(q, qd)
                    f = f + fl
                    M = M + ml
                elif isinstance(tm, JointCoordinate):
                    i = tm.index
                    fl, ml = e.leaf(q[:, i : i + 1], qd[:, i : i + 1])
                    f[:, i] += fl[:, 0]
                    M[:, i, i] += ml[:, 0, 0]
                else:
                    assert tm is not None  # root leaves always have a task map
                    y, yd, jac, jd = tm(q, qd)
                    fl, ml = e.leaf(y, yd)
                    fp, mp = pullback(fl, ml, jac, jd)
                    f = f + fp
                    M = M + mp
                continue
            if e.shared not in shared_out:
                out = self._shared[e.shared](q, qd)
                shared_out[e.shared] = out
                _, p, d = out[0].shape
                acc[e.shared] = (q.new_zeros(b, p, d), q.new_zeros(b, p, d, d))
            xs, xds, _, _ = self._gather(shared_out[e.shared], e.points)
            fp, mp = self._point_rmp(e, xs, xds)
            fa, ma = acc[e.shared]
            if len(e.points) == 1:
                k = e.points[0]
                fa[:, k] += fp
                ma[:, k] += mp
            else:
                idx = torch.as_tensor(e.points, device=q.device)
                kk = len(e.points)
                fa.index_add_(1, idx, fp.reshape(b, kk, *fp.shape[1:]))
                ma.index_add_(1, idx, mp.reshape(b, kk, *mp.shape[1:]))
        for name, (fa, ma) in acc.items():
            _, _, jac, jd = shared_out[name]
            _, p, d, _ = jac.shape
            g = fa - (ma @ jd[..., None])[..., 0]  # (B, P, d)
            a_mat = jac.reshape(b, p * d, n)
            f = f + (a_mat.transpose(1, 2) @ g.reshape(b, p * d, 1))[..., 0]
            M = M + a_mat.transpose(1, 2) @ (ma @ jac).reshape(b, p * d, n)
        return NaturalRMP(f, M)

    def evaluate(self, q: torch.Tensor, qd: torch.Tensor, include: Iterable[str] | None = None) -> torch.Tensor:
        """Resolved root acceleration q̈ = M_r^† f_r, (B, n) (rad/s²)."""
        f, M = self.root_rmp(q, qd, include)
        return resolve(f, M, self.rcond)

    # -- per-leaf views (tests, plots, energy) -------------------------------------------------

    def _leaf_state(self, e: _Entry, q, qd, shared_out) -> tuple[torch.Tensor, ...]:
        """(y, ẏ) (rows, m) and the composite root map J (B, K, m, n), J̇q̇ (B, K, m)."""
        b = q.shape[0]
        if e.shared is None:
            assert e.taskmap is not None  # root leaves always have a task map
            y, yd, jac, jd = e.taskmap(q, qd)
            return y, yd, jac[:, None], jd[:, None]
        if e.shared not in shared_out:
            shared_out[e.shared] = self._shared[e.shared](q, qd)
        xs, xds, jp, jdp = self._gather(shared_out[e.shared], e.points)
        kk = len(e.points)
        if e.taskmap is None:
            return xs, xds, jp, jdp
        y, yd, jc, jdc = e.taskmap(xs, xds)
        m = y.shape[-1]
        jc = jc.reshape(b, kk, m, -1)
        jac = jc @ jp
        jd = (jc @ jdp[..., None])[..., 0] + jdc.reshape(b, kk, m)
        return y, yd, jac, jd

    def evaluate_parts(self, q: torch.Tensor, qd: torch.Tensor, include: Iterable[str] | None = None) -> TreeParts:
        """Every leaf pulled back to the root on its own, their sum and the resolved q̈."""
        b, n = q.shape
        shared_out: dict = {}
        leaves, space = {}, {}
        for e in self._select(include):
            y, yd, jac, jd = self._leaf_state(e, q, qd, shared_out)
            fl, ml = e.leaf(y, yd)
            kk, m = jac.shape[1], jac.shape[2]
            fp, mp = pullback(fl, ml, jac.reshape(b * kk, m, n), jd.reshape(b * kk, m))
            leaves[e.name] = NaturalRMP(fp.reshape(b, kk, n).sum(1), mp.reshape(b, kk, n, n).sum(1))
            space[e.name] = {"y": y, "yd": yd, "f": fl, "M": ml}
        f, M = q.new_zeros(b, n), q.new_zeros(b, n, n)
        for part in leaves.values():
            f = f + part.f
            M = M + part.M
        root = NaturalRMP(f, M)
        return TreeParts(leaves, space, root, resolve(f, M, self.rcond))

    def energy(self, q: torch.Tensor, qd: torch.Tensor, include: Iterable[str] | None = None) -> torch.Tensor:
        """Σ_leaves (½ ẏᵀ G ẏ + Φ(y)), (B,): the tree's Lyapunov function (see leaves.py).

        For leaves with position-only metrics this is ½ q̇ᵀ M_r(q) q̇ + Σ Φ; it is non-increasing
        along q̈ = evaluate(q, q̇) whenever every leaf is a GDS in the stable form.
        """
        b = q.shape[0]
        shared_out: dict = {}
        total = q.new_zeros(b)
        for e in self._select(include):
            y, yd, _, _ = self._leaf_state(e, q, qd, shared_out)
            total = total + e.leaf.energy(y, yd).reshape(b, -1).sum(1)  # type: ignore[attr-defined]
        return total
