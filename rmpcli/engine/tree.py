"""RMPflow over a robot (docs/method.md §2): the leaves' natural RMPs pulled back to joint space, summed and
resolved (task maps, shapes and frames: :class:`Tree`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.kinematics import fk_row
from rmpcli.engine.leaves import (
    Learned,
    barrier_1d,
    damping_row,
    goal_row,
    joint_limit_row,
    learned_energy,
    learned_rmp,
    obstacle_distance,
    posture_row,
    velocity_cap_row,
)
from rmpcli.engine.linalg import resolve_row
from rmpcli.engine.metric import MetricNet, metric_block
from rmpcli.engine.potential import PotentialField
from rmpcli.engine.program import (  # noqa: F401  (re-exported)
    _ARRAYS,
    KIND_ORDER,
    CollisionArrays,
    GoalArrays,
    JointArrays,
    LearnedArrays,
    Program,
    ProgramArrays,
    ProgramBuilder,
    program_arrays,
)
from rmpcli.engine.taskmaps import TaskMap, pullback, task_at, task_scratch, to_leaf
from rmpcli.engine.warp import warp_into


class Tree(NamedTuple):
    """A compiled tree as the kernels evaluate it.

    The kernels take a compiled tree packed as a :class:`~rmpcli.engine.program.Program`: the public kernels
    take its plain tuple ``A`` (``Program.arrays``: numba's fast dispatch path); inside, a :class:`Tree` holds
    its arrays grouped by leaf kind (:class:`~rmpcli.engine.program.ProgramArrays`), the enabled leaves
    (``enable``) and the pose(s), an :class:`Rmp` an (f, M) pair and :class:`Maps` the task maps the pullbacks
    of a row read. The per-row helpers take only their kind's arrays: numba increfs every array of an
    argument at each call.

    Pullback of a leaf on task map y = ψ(q) with J = ∂ψ/∂q and J̇q̇: f_root += Jᵀ(f − M J̇q̇),
    M_root += Jᵀ M J (docs/method.md §2). Task maps: learned leaves and object-frame goal attractors see
    their control point in the object frame shifted by ``goal_shift``, y = Rᵀ(x − t) − shift (R, t
    the object pose T_base_object; J = RᵀJ_x, J̇q̇ = RᵀJ̇_xq̇: the pose is constant within a call);
    a learned leaf with a residual warp y ↦ y + δ(y) (:mod:`rmpcli.engine.warp`) sees y + δ(y) instead,
    with (I + ∇δ)J and (I + ∇δ)J̇q̇ + ẏᵀ∇²δẏ; base-frame goal attractors see x − goal; collision leaves see
    the clearance d(x) − radius of each collision sphere, J = ∇dᵀJ_x, J̇q̇ = ∇dᵀJ̇_xq̇ + ẋᵀ∇²dẋ (an obstacle in
    the object frame: d(Rᵀ(x − t)), its gradient rotated back by R; ẋᵀ∇²dẋ does not depend on the frame);
    joint leaves act on q directly.

    Object poses: ``R`` (Bp, 3, 3), ``t`` (Bp, 3) with Bp = 1 (one pose for every row) or B.
    Shapes: ``Q``, ``QD`` (B, n) rad, rad/s -> q̈ (B, n) rad/s², root f (B, n), M (B, n, n).
    """

    arrays: ProgramArrays
    enable: np.ndarray  # (n_leaves,) bool: the leaves summed
    R: np.ndarray  # (Bp, 3, 3) object pose rotations
    t: np.ndarray  # (Bp, 3) object pose translations, m


class Rmp(NamedTuple):
    """A natural-form RMP (one row, or a leading row axis)."""

    f: np.ndarray  # (n,)
    M: np.ndarray  # (n, n)


class Maps(NamedTuple):
    """The task maps the pullbacks of one row read (for a block of rows: a leading row axis)."""

    fk: TaskMap  # forward kinematics of the P points: (P, 3), (P, 3), (P, 3, n), (P, 3)
    learned: TaskMap  # the G learned leaves' coordinates after their warps: (G, 3), (G, 3), (G, 3, n), (G, 3)
    L: np.ndarray  # (G, 3, 3) their metrics' Cholesky factors (unset without a metric)
    xi: np.ndarray  # (G, 3) their ξ_M


# ---------------------------------------------------------------------------------------------
# kernels


@njit
def block_scratch(nb: int, P: int, G: int, n: int) -> Maps:
    """Scratch :class:`Maps` for nb rows of P points and G learned leaves of n joints."""
    return Maps(task_scratch(nb, P, n), task_scratch(nb, G, n), np.empty((nb, G, 3, 3)), np.empty((nb, G, 3)))


@njit
def _maps_at(w: Maps, k: int) -> Maps:
    """Row k of block scratch ``w``."""
    return Maps(task_at(w.fk, k), task_at(w.learned, k), w.L[k], w.xi[k])


@njit
def _learned_metrics(lrn: LearnedArrays, en: np.ndarray, R: np.ndarray, t: np.ndarray, r0: int, nb: int,
                     maps: Maps) -> None:
    """The leaf coordinates of every enabled learned leaf (``en`` (G,)) and L, ξ_M of those with a
    metric, for the rows r0..r0+nb of a batch whose forward kinematics are in maps.fk (nb, P, …),
    into maps.learned (nb, G, …), maps.L (nb, G, 3, 3) and maps.xi (nb, G, 3) (a leaf's warp is
    evaluated once per state). One :func:`metric_block` call per leaf evaluates its network at
    every row of the block (matrix products instead of vector products)."""
    one = R.shape[0] == 1
    Y = np.empty((nb, 3))
    YD = np.empty((nb, 3))
    Lb = np.empty((nb, 3, 3))
    XIb = np.empty((nb, 3))
    for g in range(lrn.i.shape[0]):
        if not en[g]:
            continue
        p, k0, nk = lrn.i[g, 0], lrn.i[g, 6], lrn.i[g, 7]
        for k in range(nb):
            i = 0 if one else r0 + k
            y = task_at(maps.learned, (k, g))
            to_leaf(R[i], t[i], True, task_at(maps.fk, (k, p)), lrn.f[g, 7:10], y)
            if nk > 0:
                warp_into(y.y, y.yd, y.J, y.jd, lrn.wc[k0:k0 + nk], lrn.ww[k0:k0 + nk], lrn.f[g, 10])
        if lrn.i[g, 5] == 0:
            continue
        for k in range(nb):  # contiguous rows for the network's matrix products
            Y[k] = maps.learned.y[k, g]
            YD[k] = maps.learned.yd[k, g]
        l0, nl = lrn.i[g, 3], lrn.i[g, 4]
        net = MetricNet(lrn.w, lrn.layers[l0:l0 + nl], lrn.ms[g], lrn.f[g, 4], lrn.f[g, 5], lrn.f[g, 6])
        metric_block(Y, YD, net, True, Lb, XIb)
        for k in range(nb):
            maps.L[k, g] = Lb[k]
            maps.xi[k, g] = XIb[k]


@njit
def _learned_part(lrn: LearnedArrays, en: np.ndarray, maps: Maps, out: Rmp, want_energy: bool) -> float:
    """The enabled learned leaves (``en`` (G,)) of one row pulled back into ``out``; their energy
    (0 without ``want_energy``)."""
    fl = np.empty(3)
    Ml = np.empty((3, 3))
    lm = maps.learned
    energy = 0.0
    for g in range(lrn.i.shape[0]):
        if en[g]:
            c0, nc = lrn.i[g, 1], lrn.i[g, 2]
            pot = PotentialField(lrn.C[c0:c0 + nc], lrn.b[c0:c0 + nc], lrn.tilt[g], lrn.f[g, 2], lrn.f[g, 3])
            leaf = Learned(pot, lrn.i[g, 5] == 1, lrn.f[g, 0], lrn.f[g, 1])
            learned_rmp(lm.y[g], lm.yd[g], leaf, maps.L[g], maps.xi[g], fl, Ml)
            pullback(lm.J[g], lm.jd[g], fl, Ml, out.f, out.M)
            if want_energy:
                energy += learned_energy(lm.y[g], lm.yd[g], leaf, maps.L[g])
    return energy


@njit
def _goal_part(goal: GoalArrays, en: np.ndarray, R: np.ndarray, t: np.ndarray, fk: TaskMap, out: Rmp,
               energy: float) -> float:
    """The enabled goal attractors (``en`` from the first) of one row pulled back into ``out``;
    ``energy`` plus theirs."""
    n = fk.J.shape[2]
    y = TaskMap(np.empty(3), np.empty(3), np.empty((3, n)), np.empty(3))
    fl = np.empty(3)
    Ml = np.empty((3, 3))
    for g in range(goal.i.shape[0]):
        if en[g]:
            to_leaf(R, t, goal.i[g, 1] == 1, task_at(fk, goal.i[g, 0]), goal.off[g], y)
            e = goal_row(y.y, y.yd, goal.f[g], fl, Ml)
            pullback(y.J, y.jd, fl, Ml, out.f, out.M)
            energy += e
    return energy


@njit
def _joint_part(joint: JointArrays, en: np.ndarray, q: np.ndarray, qd: np.ndarray, out: Rmp, energy: float) -> float:
    """The enabled joint-space leaves of one row (``en`` from the first joint limit: limits,
    dampings, velocity caps, postures) into ``out`` (diagonal metrics); ``energy`` plus theirs."""
    n = q.shape[0]
    f = out.f
    cap_p, posture_p = joint.cap_p, joint.posture_p
    mdiag = np.zeros(n)
    k = 0
    for g in range(joint.lim_lo.shape[0]):
        if en[k]:
            energy += joint_limit_row(q, qd, joint.lim_lo[g], joint.lim_hi[g], joint.lim_p[g], f, mdiag)
        k += 1
    for g in range(joint.damp_p.shape[0]):
        if en[k]:
            energy += damping_row(qd, joint.damp_p[g, 0], joint.damp_p[g, 1], f, mdiag)
        k += 1
    for g in range(joint.cap_lim.shape[0]):
        if en[k]:
            energy += velocity_cap_row(qd, joint.cap_lim[g], cap_p[g, 0], cap_p[g, 1], cap_p[g, 2], f, mdiag)
        k += 1
    for g in range(joint.posture_q.shape[0]):
        if en[k]:
            energy += posture_row(q, qd, joint.posture_q[g], posture_p[g, 0], posture_p[g, 1], posture_p[g, 2], f,
                                  mdiag)
        k += 1
    for i in range(n):
        out.M[i, i] += mdiag[i]
    return energy


@njit
def _collision_part(col: CollisionArrays, en: np.ndarray, R: np.ndarray, t: np.ndarray, fk: TaskMap, out: Rmp,
                    energy: float) -> float:
    """The enabled collision leaves of one row (``en`` from the first), one barrier per collision
    sphere on the clearance d(x) − radius, into ``out``; ``energy`` plus theirs."""
    X, XD, J, JD = fk
    f, M = out
    n = J.shape[2]
    grad = np.empty(3)
    go = np.empty(3)
    xo = np.empty(3)
    xdo = np.empty(3)
    jr = np.empty(n)
    for g in range(col.i.shape[0]):
        if not en[g]:
            continue
        shape, s0, ns, obj = col.i[g, 0], col.i[g, 1], col.i[g, 2], col.i[g, 3]
        prm, bar = col.prm[g], col.bar[g]
        for s in range(s0, s0 + ns):
            p = col.sph_pt[s]
            if obj:  # an object-frame obstacle: d at Rᵀ(x − t), ∇d rotated back; ẋᵀ∇²dẋ is frame-free
                for i in range(3):
                    xo[i] = R[0, i] * (X[p, 0] - t[0]) + R[1, i] * (X[p, 1] - t[1]) + R[2, i] * (X[p, 2] - t[2])
                    xdo[i] = R[0, i] * XD[p, 0] + R[1, i] * XD[p, 1] + R[2, i] * XD[p, 2]
                d, curv = obstacle_distance(shape, prm, xo, xdo, go)
                for i in range(3):
                    grad[i] = R[i, 0] * go[0] + R[i, 1] * go[1] + R[i, 2] * go[2]
            else:
                d, curv = obstacle_distance(shape, prm, X[p], XD[p], grad)
            sd = grad[0] * XD[p, 0] + grad[1] * XD[p, 1] + grad[2] * XD[p, 2]
            h2 = grad[0] * JD[p, 0] + grad[1] * JD[p, 1] + grad[2] * JD[p, 2] + curv
            fb, mb, e = barrier_1d(d - col.sph_rad[s], sd, bar)
            energy += e
            fb -= mb * h2
            for j in range(n):
                jr[j] = grad[0] * J[p, 0, j] + grad[1] * J[p, 1, j] + grad[2] * J[p, 2, j]
            for j in range(n):
                f[j] += jr[j] * fb
                for l in range(n):
                    M[j, l] += mb * jr[j] * jr[l]
    return energy


BLOCK = 16  # rows whose learned metrics are evaluated together (matrix products; see metric_block)


@njit
def root_block(Q: np.ndarray, QD: np.ndarray, tree: Tree, r0: int, maps: Maps, out: Rmp, E: np.ndarray,
           want_energy: bool) -> None:
    """Rows r0..r0+nb of a batch (nb: the rows of the scratch ``maps``, fewer at the end): forward
    kinematics of each row, the learned metrics of the block, then each row's root RMP into
    out.f[r] (n,), out.M[r] (n, n): every kind of leaf pulled back in the program's order (kinds
    without leaves skipped), its energy summed in that order into E[r] with ``want_energy``."""
    chain, lrn, goal, joint, col = tree.arrays
    en, R, t = tree.enable, tree.R, tree.t
    nb = min(Q.shape[0] - r0, maps.fk.y.shape[0])
    for k in range(nb):
        fk_row(Q[r0 + k], QD[r0 + k], chain.S, chain.frame, chain.local, task_at(maps.fk, k))
    kg = lrn.i.shape[0]  # index of the first goal attractor in ``en``, then of the first joint, collision leaf
    kj = kg + goal.i.shape[0]
    kc = kj + joint.lim_lo.shape[0] + joint.damp_p.shape[0] + joint.cap_lim.shape[0] + joint.posture_q.shape[0]
    if kg > 0:
        _learned_metrics(lrn, en, R, t, r0, nb, maps)
    one = R.shape[0] == 1
    for k in range(nb):
        r = r0 + k
        i = 0 if one else r
        row = _maps_at(maps, k)
        rmp = Rmp(out.f[r], out.M[r])
        rmp.f[:] = 0.0
        rmp.M[:, :] = 0.0
        energy = _learned_part(lrn, en, row, rmp, want_energy) if kg > 0 else 0.0
        if kj > kg:
            energy = _goal_part(goal, en[kg:], R[i], t[i], row.fk, rmp, energy)
        if kc > kj:
            energy = _joint_part(joint, en[kj:], Q[r], QD[r], rmp, energy)
        if col.i.shape[0] > 0:
            energy = _collision_part(col, en[kc:], R[i], t[i], row.fk, rmp, energy)
        if want_energy:
            E[r] = energy


@njit
def _batch(Q: np.ndarray, QD: np.ndarray, tree: Tree, want_energy: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root f (B, n), M (B, n, n) and, with ``want_energy``, energy (B,) at the rows of Q, QD (B, n)."""
    b, n = Q.shape
    nb = min(BLOCK, max(b, 1))
    maps = block_scratch(nb, tree.arrays.chain.frame.shape[0], tree.arrays.learned.i.shape[0], n)
    out = Rmp(np.empty((b, n)), np.empty((b, n, n)))
    E = np.empty(b)
    for r0 in range(0, b, nb):
        root_block(Q, QD, tree, r0, maps, out, E, want_energy)
    return out.f, out.M, E


@njit
def root_batch(Q: np.ndarray, QD: np.ndarray, R: np.ndarray, t: np.ndarray, en: np.ndarray,
               A: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Root f (B, n), M (B, n, n) of the enabled leaves."""
    F, Ms, _ = _batch(Q, QD, Tree(program_arrays(A), en, R, t), False)
    return F, Ms


@njit
def qdd_batch(Q: np.ndarray, QD: np.ndarray, R: np.ndarray, t: np.ndarray, en: np.ndarray, A: tuple, rcond: float,
              out: np.ndarray) -> None:
    """q̈ (B, n) into ``out``: the enabled leaves' root RMP resolved per row."""
    F, Ms, _ = _batch(Q, QD, Tree(program_arrays(A), en, R, t), False)
    for r in range(Q.shape[0]):
        resolve_row(F[r], Ms[r], rcond, out[r])


@njit
def energy_batch(Q: np.ndarray, QD: np.ndarray, R: np.ndarray, t: np.ndarray, en: np.ndarray, A: tuple) -> np.ndarray:
    """Σ_leaves (½ ẏᵀGẏ + Φ(y)) (B,): the tree's Lyapunov function."""
    return _batch(Q, QD, Tree(program_arrays(A), en, R, t), True)[2]
