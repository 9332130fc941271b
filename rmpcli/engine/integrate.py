"""Kinematic integration of a compiled tree for R rollouts: q̈ from RMPflow, semi-implicit Euler.

:func:`robot_steps` advances every rollout from step k0 to k1 (``dt`` s each) in one compiled
loop, with the paper's two rates: the learned leaves' root RMP (f, M) is evaluated every
``learned_every`` steps and held in between (zero-order hold, ``FL``, ``ML`` (R, n), (R, n, n)
carried across calls), the hand-designed leaves (``en_hand`` (R, n_leaves): each rollout's own
set, e.g. an obstacle that appeared for it) every ``hand_every`` steps (``FH``, ``MH``). Then
q̈ = (M_L + M_H)^† (f_L + f_H), q̇ ← q̇ + dt q̈, q ← q + dt q̇.

Guards every step (codes in ``reason``): 0 alive/timeout, 3 ``limit`` (a joint beyond its
position limit: the offending state is kept), 4 ``velocity`` (|q̇_j| above its limit: kept),
5 ``diverged`` (non-finite: the last finite state is kept). A rollout whose horizon is reached
(t ≥ horizon − 1e-12) stops with code 0. ``min_margin`` (R,) rad, the smallest distance to a
joint limit over every integrated step, and ``max_ratio`` (R,) max |q̇_j|/limit_j are updated.
"""

from __future__ import annotations

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.linalg import resolve_row
from rmpcli.engine.tree import root_row

LIMIT, VELOCITY, DIVERGED = 3, 4, 5


@njit
def robot_steps(Q, QD, alive, reason, stop_time, horizon, k0, k1, dt, learned_every, hand_every, R, t, en_learned,
                en_hand, A, rcond, lower, upper, vmax, FL, ML, FH, MH, min_margin, max_ratio) -> None:
    b, n = Q.shape
    P = A[1].shape[0]
    X, XD, J, JD = np.empty((P, 3)), np.empty((P, 3)), np.empty((P, 3, n)), np.empty((P, 3))
    f = np.empty(n)
    M = np.empty((n, n))
    qdd = np.empty(n)
    qn = np.empty(n)
    qdn = np.empty(n)
    one = R.shape[0] == 1
    any_learned = False
    for i in range(en_learned.shape[0]):
        any_learned = any_learned or en_learned[i]
    for r in range(b):
        pi = 0 if one else r
        q = Q[r]
        qd = QD[r]
        any_hand = False
        for i in range(en_hand.shape[1]):
            any_hand = any_hand or en_hand[r, i]
        for k in range(k0, k1):
            if not alive[r]:
                break
            tk = k * dt
            if tk >= horizon[r] - 1e-12:
                alive[r] = False
                break
            if k % learned_every == 0 and any_learned:
                root_row(q, qd, R[pi], t[pi], en_learned, A, FL[r], ML[r], X, XD, J, JD, False)
            if k % hand_every == 0:
                if any_hand:
                    root_row(q, qd, R[pi], t[pi], en_hand[r], A, FH[r], MH[r], X, XD, J, JD, False)
                else:
                    FH[r] = 0.0
                    MH[r] = 0.0
            for i in range(n):
                f[i] = FL[r, i] + FH[r, i]
                for j in range(n):
                    M[i, j] = ML[r, i, j] + MH[r, i, j]
            resolve_row(f, M, rcond, qdd)
            finite = True
            lim = False
            vel = False
            for i in range(n):
                qdn[i] = qd[i] + dt * qdd[i]
                qn[i] = q[i] + dt * qdn[i]
                if not (np.isfinite(qn[i]) and np.isfinite(qdn[i])):
                    finite = False
                if qn[i] < lower[i] or qn[i] > upper[i]:
                    lim = True
                if abs(qdn[i]) > vmax[i]:
                    vel = True
            if not finite:
                alive[r] = False
                reason[r] = DIVERGED
                stop_time[r] = tk + dt
                break
            q[:] = qn
            qd[:] = qdn
            mm = np.inf
            rr = 0.0
            for i in range(n):
                mm = min(mm, q[i] - lower[i], upper[i] - q[i])
                rr = max(rr, abs(qd[i]) / vmax[i])
            min_margin[r] = min(min_margin[r], mm)
            max_ratio[r] = max(max_ratio[r], rr)
            if lim or vel:
                alive[r] = False
                reason[r] = LIMIT if lim else VELOCITY
                stop_time[r] = tk + dt
                break
