"""The packed form of a compiled tree: :class:`Program` and its :class:`ProgramBuilder`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from rmpcli.engine._jit import njit
from rmpcli.engine.kinematics import Chain
from rmpcli.engine.metric import MetricPack

KIND_ORDER = ("learned", "goal_attractor", "joint_limit", "damping", "velocity_cap", "posture", "collision")


@dataclass
class Program:
    """Packed tree. Built with :class:`ProgramBuilder`.

    Everything the kernels of :mod:`rmpcli.engine.tree` need, in float64 arrays: the arm's
    :class:`~rmpcli.engine.kinematics.Chain` with its P points (control points first, then collision-sphere
    centres), and the leaves grouped by type. Leaves have one global index each, in the order learned, goal
    attractors, joint limits, dampings, velocity caps, collisions (``names``); a boolean ``enable``
    (n_leaves,) selects which are summed.

    ``arrays`` is a plain tuple in the order of ``_ARRAYS`` (numba types a plain tuple argument on its fast
    path; a NamedTuple costs more per policy call); the kernels group it by leaf kind with :func:`program_arrays`.
    """

    chain: Chain
    names: list[str]
    kinds: list[str]
    arrays: tuple  # the tuple the kernels take (order: see ``_ARRAYS``)
    rcond: float = 1e-10
    leaf_index: dict[str, int] = field(default_factory=dict)

    def mask(self, leaves: Iterable[str] | None = None) -> np.ndarray:
        """``enable`` (n_leaves,) bool for the named leaves (None = all)."""
        if leaves is None:
            return np.ones(len(self.names), dtype=np.bool_)
        out = np.zeros(len(self.names), dtype=np.bool_)
        for n in leaves:
            if n not in self.leaf_index:
                raise KeyError(f"unknown leaf {n!r}; the tree's leaves are {self.names}")
            out[self.leaf_index[n]] = True
        return out


_ARRAYS = ("S", "pt_frame", "pt_local", "lrn_i", "lrn_f", "lrn_ms", "lrn_tilt", "lrn_C", "lrn_b", "lrn_w",
           "lrn_layers", "goal_i", "goal_f", "goal_off", "jl_lo", "jl_hi", "jl_p", "dm_p", "vc_lim", "vc_p",
           "ps_q", "ps_p", "col_i", "col_prm", "col_bar", "sph_pt", "sph_rad", "lrn_wc", "lrn_ww")

# lrn_i columns: point, centre offset, n centres, first layer row, n layers, has metric, first warp centre,
#   n warp centres (0: no warp)
# lrn_f columns: gain (m/s²), damping (1/s), sigma (m), eta (1/m), metric scale (m), clamp, eps, goal shift (3, m),
#   warp length ℓ (m)


# The kernels' view of ``Program.arrays``, one group per leaf kind: a helper binds only its kind's
# arrays (numba increfs every array of an argument at each call, ~25 ns each). G learned leaves,
# then per kind its number of leaves; n joints, P points, S collision spheres; float64 unless said.


class ChainArrays(NamedTuple):
    """The arm and its points (:class:`~rmpcli.engine.kinematics.Chain`)."""

    S: np.ndarray  # S (n, 4, 4) the static transforms
    frame: np.ndarray  # pt_frame (P,) int64 the frame of each point
    local: np.ndarray  # pt_local (P, 4) each point in its frame, homogeneous, m


class LearnedArrays(NamedTuple):
    """The learned leaves (each one's slice of C, b, layers, wc, ww: offsets in i)."""

    i: np.ndarray  # lrn_i (G, 8) int64 (columns above)
    f: np.ndarray  # lrn_f (G, 11) (columns above)
    ms: np.ndarray  # lrn_ms (G, 3) metric input shift, m
    tilt: np.ndarray  # lrn_tilt (G, 3) potential tilt
    C: np.ndarray  # lrn_C (ΣT, 3) potential centres of every learned leaf, m
    b: np.ndarray  # lrn_b (ΣT,) potential biases, m
    w: np.ndarray  # lrn_w (ΣW,) metric weights (MetricPack layout, every metric's in turn)
    layers: np.ndarray  # lrn_layers (ΣL, 4) int64 metric layer rows, offsets into w
    wc: np.ndarray  # lrn_wc (Kw, 3) the warps' centres, m (rmpcli.engine.warp)
    ww: np.ndarray  # lrn_ww (Kw, 3) the warps' weights, m


class GoalArrays(NamedTuple):
    """The goal attractors."""

    i: np.ndarray  # goal_i (Ng, 2) int64: point, object frame (1) or base frame (0)
    f: np.ndarray  # goal_f (Ng, 6) goal attractor parameters (leaves.GOAL_*)
    off: np.ndarray  # goal_off (Ng, 3) the goal, m


class JointArrays(NamedTuple):
    """The joint-space leaves: joint limits, dampings, velocity caps, postures."""

    lim_lo: np.ndarray  # jl_lo (Nj, n) lower limits, rad
    lim_hi: np.ndarray  # jl_hi (Nj, n) upper limits, rad
    lim_p: np.ndarray  # jl_p (Nj, 7) barrier parameters (leaves.BAR_*)
    damp_p: np.ndarray  # dm_p (Nd, 2) damping gain (1/s), weight
    cap_lim: np.ndarray  # vc_lim (Nv, n) velocity limits, rad/s
    cap_p: np.ndarray  # vc_p (Nv, 3) velocity cap gain, weight, max_ratio
    posture_q: np.ndarray  # ps_q (Np, n) posture target, rad
    posture_p: np.ndarray  # ps_p (Np, 3) posture gain (1/s²), damping (1/s), weight


class CollisionArrays(NamedTuple):
    """The collision leaves (each one's spheres: a slice of sph_pt, sph_rad)."""

    i: np.ndarray  # col_i (Nc, 4) int64: obstacle shape, first sphere, n spheres, object frame (1)
    prm: np.ndarray  # col_prm (Nc, 16) obstacle parameters (rmpcli.engine.obstacles)
    bar: np.ndarray  # col_bar (Nc, 7) barrier parameters
    sph_pt: np.ndarray  # sph_pt (S,) int64 point of each collision sphere
    sph_rad: np.ndarray  # sph_rad (S,) sphere radii, m


class ProgramArrays(NamedTuple):
    """``Program.arrays`` grouped (:func:`program_arrays`)."""

    chain: ChainArrays
    learned: LearnedArrays
    goal: GoalArrays
    joint: JointArrays
    collision: CollisionArrays


@njit
def program_arrays(A: tuple) -> ProgramArrays:
    """The groups of ``Program.arrays`` (its fields in the order of ``_ARRAYS``)."""
    return ProgramArrays(ChainArrays(A[0], A[1], A[2]),
                         LearnedArrays(A[3], A[4], A[5], A[6], A[7], A[8], A[9], A[10], A[27], A[28]),
                         GoalArrays(A[11], A[12], A[13]),
                         JointArrays(A[14], A[15], A[16], A[17], A[18], A[19], A[20], A[21]),
                         CollisionArrays(A[22], A[23], A[24], A[25], A[26]))


class ProgramBuilder:
    """Collects leaves (``add_*``) and packs them into a :class:`Program` (:meth:`build`)."""

    def __init__(self, chain: Chain, rcond: float = 1e-10) -> None:
        self.chain = chain
        self.rcond = float(rcond)
        self._by_kind: dict[str, list] = {k: [] for k in KIND_ORDER}

    # flat arguments: rmpcli.policy (outside the engine) passes one learned leaf's fields positionally
    def add_learned(self, name: str, point: int, centers: ArrayLike, biases: ArrayLike, tilt: ArrayLike, sigma: float,
                    eta: float, metric: MetricPack | None, gain: float, damping: float, goal_shift: ArrayLike,
                    warp: tuple[ArrayLike, ArrayLike, float] | None = None) -> None:
        """``metric``: a :class:`~rmpcli.engine.metric.MetricPack` or None (identity metric);
        ``warp``: None or (centres (K, 3) m, weights (K, 3) m, length m) of the leaf's residual warp."""
        if warp is not None:
            warp = (np.asarray(warp[0], np.float64).reshape(-1, 3), np.asarray(warp[1], np.float64).reshape(-1, 3),
                    float(warp[2]))
        self._by_kind["learned"].append((name, int(point), np.asarray(centers, np.float64).reshape(-1, 3),
                                         np.asarray(biases, np.float64).reshape(-1),
                                         np.asarray(tilt, np.float64).reshape(3), float(sigma), float(eta), metric,
                                         float(gain), float(damping), np.asarray(goal_shift, np.float64).reshape(3),
                                         warp))

    def add_goal(self, name: str, point: int, params: dict, goal: ArrayLike, object_frame: bool) -> None:
        """``goal`` (3,) m in the object frame (``object_frame``) or the base frame."""
        off = np.asarray(goal, np.float64).reshape(3)
        row = [params[k] for k in ("gain", "alpha", "damping", "metric_scalar", "metric_length", "min_metric")]
        self._by_kind["goal_attractor"].append((name, int(point), bool(object_frame), row, off))

    def add_joint_limit(self, name: str, lower: ArrayLike, upper: ArrayLike, params: dict) -> None:
        self._by_kind["joint_limit"].append((name, np.asarray(lower, np.float64), np.asarray(upper, np.float64),
                                             _barrier_row(params)))

    def add_damping(self, name: str, params: dict) -> None:
        self._by_kind["damping"].append((name, [params["gain"], params["weight"]]))

    def add_velocity_cap(self, name: str, limit: ArrayLike, params: dict) -> None:
        self._by_kind["velocity_cap"].append((name, np.asarray(limit, np.float64),
                                              [params["gain"], params["weight"], params["max_ratio"]]))

    def add_posture(self, name: str, target: ArrayLike, params: dict) -> None:
        """``target`` (n_joints,) rad."""
        self._by_kind["posture"].append((name, np.asarray(target, np.float64).reshape(self.chain.n_joints),
                                         [params["gain"], params["damping"], params["weight"]]))

    def add_collision(self, name: str, shape: int, obstacle_params: np.ndarray, points: Iterable[int],
                      radii: Iterable[float], params: dict, in_object_frame: bool = False) -> None:
        """``obstacle_params`` in the base frame, or in the object frame with ``in_object_frame`` (the
        obstacle then moves with the object pose the policy is called with)."""
        prm = np.zeros(16)
        prm[: len(obstacle_params)] = obstacle_params
        self._by_kind["collision"].append((name, int(shape), prm, [int(p) for p in points],
                                           [float(r) for r in radii], _barrier_row(params), bool(in_object_frame)))

    def build(self) -> Program:
        n = self.chain.n_joints
        names: list[str] = []
        kinds: list[str] = []
        for k in KIND_ORDER:
            for item in self._by_kind[k]:
                names.append(item[0])
                kinds.append(k)
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate leaf names in {names}")
        lr = self._by_kind["learned"]
        lrn_i, lrn_f, ms, tilts, Cs, bs, ws, lays, wcs, wws = [], [], [], [], [], [], [], [], [], []
        c_off = l_off = w_off = k_off = 0
        for (_, pt, C, b, tilt, sigma, eta, met, gain, damp, shift, warp) in lr:
            nl = 0 if met is None else met.layers.shape[0]
            nk = 0 if warp is None else warp[0].shape[0]
            lrn_i.append([pt, c_off, C.shape[0], l_off, nl, 0 if met is None else 1, k_off, nk])
            lrn_f.append([gain, damp, sigma, eta, 1.0 if met is None else met.scale,
                          1.0 if met is None else met.clamp, 0.0 if met is None else met.eps, *shift,
                          1.0 if warp is None else warp[2]])
            if warp is not None:
                wcs.append(warp[0])
                wws.append(warp[1])
                k_off += nk
            ms.append(np.zeros(3) if met is None else met.shift)
            tilts.append(tilt)
            Cs.append(C)
            bs.append(b)
            if met is not None:
                lay = met.layers.copy()
                lay[:, 2:] += w_off
                lays.append(lay)
                ws.append(met.w)
                w_off += met.w.shape[0]
            c_off += C.shape[0]
            l_off += nl
        gl = self._by_kind["goal_attractor"]
        jl = self._by_kind["joint_limit"]
        dm = self._by_kind["damping"]
        vc = self._by_kind["velocity_cap"]
        ps = self._by_kind["posture"]
        co = self._by_kind["collision"]
        sph_pt: list[int] = []
        sph_rad: list[float] = []
        col_i = []
        for (_, shape, _, pts, radii, _, obj) in co:
            col_i.append([shape, len(sph_pt), len(pts), int(obj)])
            sph_pt += pts
            sph_rad += radii

        def arr(rows: Any, width: int, dtype: DTypeLike = np.float64) -> np.ndarray:
            return np.ascontiguousarray(np.asarray(rows, dtype=dtype).reshape(-1, width))

        a = {
            "S": self.chain.S, "pt_frame": self.chain.point_frame, "pt_local": self.chain.point_local,
            "lrn_i": arr(lrn_i, 8, np.int64), "lrn_f": arr(lrn_f, 11), "lrn_ms": arr(ms, 3),
            "lrn_tilt": arr(tilts, 3), "lrn_C": arr(np.concatenate(Cs) if Cs else [], 3),
            "lrn_b": np.ascontiguousarray(np.concatenate(bs) if bs else np.zeros(0)),
            "lrn_w": np.ascontiguousarray(np.concatenate(ws) if ws else np.zeros(0)),
            "lrn_layers": arr(np.concatenate(lays) if lays else [], 4, np.int64),
            "goal_i": arr([[g[1], int(g[2])] for g in gl], 2, np.int64), "goal_f": arr([g[3] for g in gl], 6),
            "goal_off": arr([g[4] for g in gl], 3),
            "jl_lo": arr([j[1] for j in jl], n), "jl_hi": arr([j[2] for j in jl], n),
            "jl_p": arr([j[3] for j in jl], 7), "dm_p": arr([d[1] for d in dm], 2),
            "vc_lim": arr([v[1] for v in vc], n), "vc_p": arr([v[2] for v in vc], 3),
            "ps_q": arr([v[1] for v in ps], n), "ps_p": arr([v[2] for v in ps], 3),
            "col_i": arr(col_i, 4, np.int64), "col_prm": arr([c[2] for c in co], 16),
            "col_bar": arr([c[5] for c in co], 7),
            "sph_pt": np.asarray(sph_pt, dtype=np.int64), "sph_rad": np.asarray(sph_rad, dtype=np.float64),
            "lrn_wc": arr(np.concatenate(wcs) if wcs else [], 3), "lrn_ww": arr(np.concatenate(wws) if wws else [], 3),
        }
        arrays = tuple(a[k] for k in _ARRAYS)
        return Program(self.chain, names, kinds, arrays, self.rcond, {nm: i for i, nm in enumerate(names)})


def _barrier_row(p: dict) -> list[float]:
    return [p[k] for k in ("active_distance", "min_distance", "weight", "gain", "damping", "epsilon",
                           "switch_velocity")]
