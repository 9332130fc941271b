"""RMPflow over a robot: the leaves' natural RMPs pulled back to joint space and resolved.

The kernels take a compiled tree packed as a :class:`~rmpcli.engine.program.Program` (its
``arrays``; leaves grouped by type, a boolean ``enable`` (n_leaves,) selecting which are summed).

Pullback of a leaf on task map y = ψ(q) with J = ∂ψ/∂q and J̇q̇: f_root += Jᵀ(f − M J̇q̇),
M_root += Jᵀ M J (docs/method.md §2). Task maps: learned leaves and object-frame goal attractors see
their control point in the object frame shifted by ``goal_shift``, y = Rᵀ(x − t) − shift (R, t
the object pose T_base_object; J = RᵀJ_x, J̇q̇ = RᵀJ̇_xq̇: the pose is constant within a call);
a learned leaf with a residual warp
y ↦ y + δ(y) (:mod:`rmpcli.engine.warp`) sees y + δ(y) instead, with (I + ∇δ)J and
(I + ∇δ)J̇q̇ + ẏᵀ∇²δẏ; base-frame goal attractors see x − goal; collision leaves see the clearance d(x) − radius of
each collision sphere, J = ∇dᵀJ_x, J̇q̇ = ∇dᵀJ̇_xq̇ + ẋᵀ∇²dẋ (an obstacle in the object frame: d(Rᵀ(x − t)), its
gradient rotated back by R; ẋᵀ∇²dẋ does not depend on the frame); joint leaves act on q directly.

Object poses: ``R`` (Bp, 3, 3), ``t`` (Bp, 3) with Bp = 1 (one pose for every row) or B.
Shapes: ``Q``, ``QD`` (B, n) rad, rad/s -> q̈ (B, n) rad/s², root f (B, n), M (B, n, n).
"""

from __future__ import annotations

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.kinematics import fk_row
from rmpcli.engine.leaves import (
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
from rmpcli.engine.metric import metric_block
from rmpcli.engine.program import _ARRAYS, KIND_ORDER, Program, ProgramBuilder  # noqa: F401  (re-exported)
from rmpcli.engine.warp import warp_into

# ---------------------------------------------------------------------------------------------
# kernels


@njit
def _to_leaf(R, t, obj, x, xd, Jx, jd, off, y, yd, J, hh) -> None:
    """Leaf coordinates of a point: object frame (Rᵀ(x − t) − off) or base frame (x − off)."""
    n = Jx.shape[1]
    if obj:
        for i in range(3):
            y[i] = R[0, i] * (x[0] - t[0]) + R[1, i] * (x[1] - t[1]) + R[2, i] * (x[2] - t[2]) - off[i]
            yd[i] = R[0, i] * xd[0] + R[1, i] * xd[1] + R[2, i] * xd[2]
            hh[i] = R[0, i] * jd[0] + R[1, i] * jd[1] + R[2, i] * jd[2]
            for j in range(n):
                J[i, j] = R[0, i] * Jx[0, j] + R[1, i] * Jx[1, j] + R[2, i] * Jx[2, j]
    else:
        for i in range(3):
            y[i] = x[i] - off[i]
            yd[i] = xd[i]
            hh[i] = jd[i]
            for j in range(n):
                J[i, j] = Jx[i, j]


@njit
def _pullback(J, hh, fl, Ml, f, M) -> None:
    """f += Jᵀ(fl − Ml hh), M += Jᵀ Ml J for a leaf of dimension m (J (m, n))."""
    m, n = J.shape
    g = np.empty(m)
    for i in range(m):
        s = fl[i]
        for k in range(m):
            s -= Ml[i, k] * hh[k]
        g[i] = s
    T = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            s = 0.0
            for k in range(m):
                s += Ml[i, k] * J[k, j]
            T[i, j] = s
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += J[i, j] * g[i]
        f[j] += s
        for l in range(j, n):
            s = 0.0
            for i in range(m):
                s += J[i, j] * T[i, l]
            M[j, l] += s
            if l != j:
                M[l, j] += s


@njit
def _learned_metrics(R, t, one, r0, en, A, X, XD, J, JD, want_xi, LL, XIL, WY, WYD, WJ, WH) -> None:
    """The leaf coordinates of every enabled learned leaf and L, ξ_M of those with a metric, for the
    block of rows r0..r0+nb of a batch whose forward kinematics are in X (nb, P, 3), XD, J (nb, P,
    3, n), JD. Leaf coordinates (after the leaf's warp, if it has one: evaluated once per state) into
    WY, WYD (nb, G, 3), WJ (nb, G, 3, n), WH (nb, G, 3) (y, ẏ, J, J̇q̇); metrics into LL (nb, G, 3, 3),
    XIL (nb, G, 3), G = the number of learned leaves. One :func:`metric_block` call per leaf
    evaluates its network at every row of the block (matrix products instead of vector products)."""
    lrn_i, lrn_f, lrn_ms, lrn_w, lrn_layers, lrn_wc, lrn_ww = A[3], A[4], A[5], A[9], A[10], A[27], A[28]
    nb = X.shape[0]
    Y = np.empty((nb, 3))
    YD = np.empty((nb, 3))
    Lb = np.empty((nb, 3, 3))
    XIb = np.empty((nb, 3))
    for g in range(lrn_i.shape[0]):
        if not en[g]:
            continue
        p, k0, nk = lrn_i[g, 0], lrn_i[g, 6], lrn_i[g, 7]
        for k in range(nb):
            i = 0 if one else r0 + k
            _to_leaf(R[i], t[i], True, X[k, p], XD[k, p], J[k, p], JD[k, p], lrn_f[g, 7:10], WY[k, g], WYD[k, g],
                     WJ[k, g], WH[k, g])
            if nk > 0:
                warp_into(WY[k, g], WYD[k, g], WJ[k, g], WH[k, g], lrn_wc[k0:k0 + nk], lrn_ww[k0:k0 + nk],
                          lrn_f[g, 10])
        if lrn_i[g, 5] == 0:
            continue
        l0, nl = lrn_i[g, 3], lrn_i[g, 4]
        for k in range(nb):  # contiguous rows for the network's matrix products
            Y[k] = WY[k, g]
            YD[k] = WYD[k, g]
        metric_block(Y, YD, lrn_w, lrn_layers[l0:l0 + nl], lrn_ms[g], lrn_f[g, 4], lrn_f[g, 5],
                     lrn_f[g, 6], want_xi, Lb, XIb)
        for k in range(nb):
            LL[k, g] = Lb[k]
            XIL[k, g] = XIb[k]


@njit
def root_row(q, qd, R, t, en, A, f, M, X, XD, J, JD, want_energy) -> float:
    """Root natural RMP (f (n,), M (n, n)) of the enabled leaves at (q, q̇); returns the summed
    leaf energy when ``want_energy`` (else 0). X, XD (P, 3), J (P, 3, n), JD (P, 3) scratch."""
    P, n = X.shape[0], q.shape[0]
    fk_row(q, qd, A[0], A[1], A[2], X, XD, J, JD)
    G = A[3].shape[0]
    LL = np.empty((1, G, 3, 3))
    XIL = np.empty((1, G, 3))
    WY, WYD, WJ, WH = np.empty((1, G, 3)), np.empty((1, G, 3)), np.empty((1, G, 3, n)), np.empty((1, G, 3))
    _learned_metrics(R.reshape((1, 3, 3)), t.reshape((1, 3)), True, 0, en, A, X.reshape((1, P, 3)),
                     XD.reshape((1, P, 3)), J.reshape((1, P, 3, n)), JD.reshape((1, P, 3)), True, LL, XIL, WY, WYD,
                     WJ, WH)
    return _assemble(q, qd, R, t, en, A, f, M, X, XD, J, JD, LL[0], XIL[0], WY[0], WYD[0], WJ[0], WH[0],
                     want_energy)


@njit
def _assemble(q, qd, R, t, en, A, f, M, X, XD, J, JD, LL, XIL, WY, WYD, WJ, WH, want_energy) -> float:
    """:func:`root_row` given the forward kinematics (X, XD (P, 3), J (P, 3, n), JD (P, 3)), the
    learned leaves' coordinates (WY, WYD (G, 3), WJ (G, 3, n), WH (G, 3)) and metrics (LL (G, 3, 3),
    XIL (G, 3)) from :func:`_learned_metrics`."""
    (S, ptf, ptl, lrn_i, lrn_f, lrn_ms, lrn_tilt, lrn_C, lrn_b, lrn_w, lrn_layers, goal_i, goal_f, goal_off,
     jl_lo, jl_hi, jl_p, dm_p, vc_lim, vc_p, ps_q, ps_p, col_i, col_prm, col_bar, sph_pt, sph_rad, _wc, _ww) = A
    n = q.shape[0]
    f[:] = 0.0
    M[:, :] = 0.0
    energy = 0.0
    y = np.empty(3)
    yd = np.empty(3)
    hh = np.empty(3)
    Jl = np.empty((3, n))
    fl = np.empty(3)
    Ml = np.empty((3, 3))
    k = 0
    for g in range(lrn_i.shape[0]):
        if en[k]:
            c0, nc, hm = lrn_i[g, 1], lrn_i[g, 2], lrn_i[g, 5]
            C = lrn_C[c0:c0 + nc]
            b = lrn_b[c0:c0 + nc]
            learned_rmp(WY[g], WYD[g], C, b, lrn_tilt[g], lrn_f[g, 2], lrn_f[g, 3], hm == 1, LL[g], XIL[g],
                        lrn_f[g, 0], lrn_f[g, 1], fl, Ml)
            _pullback(WJ[g], WH[g], fl, Ml, f, M)
            if want_energy:
                energy += learned_energy(WY[g], WYD[g], C, b, lrn_tilt[g], lrn_f[g, 2], lrn_f[g, 3], hm == 1, LL[g],
                                         lrn_f[g, 0])
        k += 1
    for g in range(goal_i.shape[0]):
        if en[k]:
            p = goal_i[g, 0]
            _to_leaf(R, t, goal_i[g, 1] == 1, X[p], XD[p], J[p], JD[p], goal_off[g], y, yd, Jl, hh)
            e = goal_row(y, yd, goal_f[g], fl, Ml)
            _pullback(Jl, hh, fl, Ml, f, M)
            energy += e
        k += 1
    mdiag = np.zeros(n)
    for g in range(jl_lo.shape[0]):
        if en[k]:
            energy += joint_limit_row(q, qd, jl_lo[g], jl_hi[g], jl_p[g], f, mdiag)
        k += 1
    for g in range(dm_p.shape[0]):
        if en[k]:
            energy += damping_row(qd, dm_p[g, 0], dm_p[g, 1], f, mdiag)
        k += 1
    for g in range(vc_lim.shape[0]):
        if en[k]:
            energy += velocity_cap_row(qd, vc_lim[g], vc_p[g, 0], vc_p[g, 1], vc_p[g, 2], f, mdiag)
        k += 1
    for g in range(ps_q.shape[0]):
        if en[k]:
            energy += posture_row(q, qd, ps_q[g], ps_p[g, 0], ps_p[g, 1], ps_p[g, 2], f, mdiag)
        k += 1
    for i in range(n):
        M[i, i] += mdiag[i]
    grad = np.empty(3)
    go = np.empty(3)
    xo = np.empty(3)
    xdo = np.empty(3)
    jr = np.empty(n)
    for g in range(col_i.shape[0]):
        if en[k]:
            shape, s0, ns, obj = col_i[g, 0], col_i[g, 1], col_i[g, 2], col_i[g, 3]
            for s in range(s0, s0 + ns):
                p = sph_pt[s]
                if obj:  # an object-frame obstacle: d at Rᵀ(x − t), ∇d rotated back; ẋᵀ∇²dẋ is frame-free
                    for i in range(3):
                        xo[i] = R[0, i] * (X[p, 0] - t[0]) + R[1, i] * (X[p, 1] - t[1]) + R[2, i] * (X[p, 2] - t[2])
                        xdo[i] = R[0, i] * XD[p, 0] + R[1, i] * XD[p, 1] + R[2, i] * XD[p, 2]
                    d, curv = obstacle_distance(shape, col_prm[g], xo, xdo, go)
                    for i in range(3):
                        grad[i] = R[i, 0] * go[0] + R[i, 1] * go[1] + R[i, 2] * go[2]
                else:
                    d, curv = obstacle_distance(shape, col_prm[g], X[p], XD[p], grad)
                sd = grad[0] * XD[p, 0] + grad[1] * XD[p, 1] + grad[2] * XD[p, 2]
                h2 = grad[0] * JD[p, 0] + grad[1] * JD[p, 1] + grad[2] * JD[p, 2] + curv
                fb, mb, e = barrier_1d(d - sph_rad[s], sd, col_bar[g])
                energy += e
                fb -= mb * h2
                for j in range(n):
                    jr[j] = grad[0] * J[p, 0, j] + grad[1] * J[p, 1, j] + grad[2] * J[p, 2, j]
                for j in range(n):
                    f[j] += jr[j] * fb
                    for l in range(n):
                        M[j, l] += mb * jr[j] * jr[l]
        k += 1
    return energy if want_energy else 0.0


BLOCK = 16  # rows whose learned metrics are evaluated together (matrix products; see metric_block)


@njit
def _block(Q, QD, R, t, one, en, A, r0, r1, want_energy, X, XD, J, JD, LL, XIL, WY, WYD, WJ, WH, F, Ms, E) -> None:
    """Rows r0..r1 of a batch: forward kinematics of each row, the learned metrics of the block,
    then each row's pullbacks into F (B, n), Ms (B, n, n) and, with ``want_energy``, E (B,)."""
    nb = r1 - r0
    for k in range(nb):
        fk_row(Q[r0 + k], QD[r0 + k], A[0], A[1], A[2], X[k], XD[k], J[k], JD[k])
    _learned_metrics(R, t, one, r0, en, A, X[:nb], XD[:nb], J[:nb], JD[:nb], True, LL, XIL, WY, WYD, WJ, WH)
    for k in range(nb):
        r = r0 + k
        i = 0 if one else r
        e = _assemble(Q[r], QD[r], R[i], t[i], en, A, F[r], Ms[r], X[k], XD[k], J[k], JD[k], LL[k], XIL[k], WY[k],
                      WYD[k], WJ[k], WH[k], want_energy)
        if want_energy:
            E[r] = e


@njit
def _batch(Q, QD, R, t, en, A, want_energy):
    b, n = Q.shape
    P = A[1].shape[0]
    G = A[3].shape[0]
    nb = min(BLOCK, max(b, 1))
    X, XD, J, JD = np.empty((nb, P, 3)), np.empty((nb, P, 3)), np.empty((nb, P, 3, n)), np.empty((nb, P, 3))
    LL = np.empty((nb, G, 3, 3))
    XIL = np.empty((nb, G, 3))
    WY, WYD, WJ, WH = np.empty((nb, G, 3)), np.empty((nb, G, 3)), np.empty((nb, G, 3, n)), np.empty((nb, G, 3))
    F = np.empty((b, n))
    Ms = np.empty((b, n, n))
    E = np.empty(b)
    one = R.shape[0] == 1
    for r0 in range(0, b, nb):
        r1 = min(b, r0 + nb)
        _block(Q, QD, R, t, one, en, A, r0, r1, want_energy, X, XD, J, JD, LL, XIL, WY, WYD, WJ, WH, F, Ms, E)
    return F, Ms, E


@njit
def root_batch(Q, QD, R, t, en, A):
    """Root f (B, n), M (B, n, n) of the enabled leaves."""
    F, Ms, _ = _batch(Q, QD, R, t, en, A, False)
    return F, Ms


@njit
def qdd_batch(Q, QD, R, t, en, A, rcond, out) -> None:
    """q̈ (B, n) into ``out``: the enabled leaves' root RMP resolved per row."""
    F, Ms, _ = _batch(Q, QD, R, t, en, A, False)
    for r in range(Q.shape[0]):
        resolve_row(F[r], Ms[r], rcond, out[r])


@njit
def energy_batch(Q, QD, R, t, en, A):
    """Σ_leaves (½ ẏᵀGẏ + Φ(y)) (B,): the tree's Lyapunov function."""
    return _batch(Q, QD, R, t, en, A, True)[2]
