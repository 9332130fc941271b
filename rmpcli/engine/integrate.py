"""Kinematic integration of a compiled tree for R rollouts: q̈ from RMPflow, semi-implicit Euler, two rates.

Stop codes (``reason``): 0 alive/timeout, 3 ``limit``, 4 ``velocity``, 5 ``diverged`` (see :class:`Rollouts`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.linalg import resolve_row
from rmpcli.engine.program import program_arrays
from rmpcli.engine.tree import Rmp, Tree, block_scratch, root_block

LIMIT, VELOCITY, DIVERGED = 3, 4, 5


class Rollouts(NamedTuple):
    """The R rollouts' state, advanced in place.

    Guards every step (codes in ``reason``): 0 alive/timeout, 3 ``limit`` (a joint beyond its position limit: the
    offending state is kept), 4 ``velocity`` (|q̇_j| above its limit: kept), 5 ``diverged`` (non-finite: the last
    finite state is kept). A rollout whose horizon is reached (t ≥ horizon − 1e-12) stops with code 0.
    ``min_margin`` (R,) rad, the smallest distance to a joint limit over every integrated step, and ``max_ratio``
    (R,) max |q̇_j|/limit_j are updated.
    """

    Q: np.ndarray  # (R, n) rad
    QD: np.ndarray  # (R, n) rad/s
    alive: np.ndarray  # (R,) bool
    reason: np.ndarray  # (R,) int64 stop code (module doc)
    stop_time: np.ndarray  # (R,) s
    horizon: np.ndarray  # (R,) s
    min_margin: np.ndarray  # (R,) rad
    max_ratio: np.ndarray  # (R,)


class Steps(NamedTuple):
    """Which steps to integrate and how."""

    k0: int
    k1: int
    dt: float  # s
    learned_every: int  # steps between two evaluations of the learned leaves
    hand_every: int  # steps between two evaluations of the hand-designed leaves
    rcond: float  # the resolve's relative cutoff (rmpcli.engine.linalg)


class Limits(NamedTuple):
    """The joints' limits."""

    lower: np.ndarray  # (n,) rad
    upper: np.ndarray  # (n,) rad
    vmax: np.ndarray  # (n,) rad/s


# flat arguments: the numba entry of each chunk of steps: the caller's live state buffers, updated in place
@njit
def robot_steps(Q: np.ndarray, QD: np.ndarray, alive: np.ndarray, reason: np.ndarray, stop_time: np.ndarray,
                horizon: np.ndarray, k0: int, k1: int, dt: float, learned_every: int, hand_every: int, R: np.ndarray,
                t: np.ndarray, en_learned: np.ndarray, en_hand: np.ndarray, A: tuple, rcond: float,
                lower: np.ndarray, upper: np.ndarray, vmax: np.ndarray, FL: np.ndarray, ML: np.ndarray,
                FH: np.ndarray, MH: np.ndarray, min_margin: np.ndarray, max_ratio: np.ndarray) -> None:
    """Every rollout from step k0 to k1 (``dt`` s each) in one compiled loop: ``A`` the program's arrays, ``R``, ``t``
    the object pose(s) (1 or R rows), ``en_learned`` (n_leaves,) the learned leaves, ``en_hand``
    (R, n_leaves) each rollout's hand-designed ones, FL, ML / FH, MH (R, n), (R, n, n) their held RMPs.

    The paper's two rates: the learned leaves' root RMP (f, M) is evaluated every ``learned_every`` steps and held
    in between (zero-order hold, ``FL``, ``ML`` carried across calls), the hand-designed leaves (each rollout's own
    set, e.g. an obstacle that appeared for it) every ``hand_every`` steps (``FH``, ``MH``). Then
    q̈ = (M_L + M_H)^† (f_L + f_H), q̇ ← q̇ + dt q̈, q ← q + dt q̇; guards and stop codes: :class:`Rollouts`.
    """
    ro = Rollouts(Q, QD, alive, reason, stop_time, horizon, min_margin, max_ratio)
    steps = Steps(k0, k1, dt, learned_every, hand_every, rcond)
    arrays = program_arrays(A)
    learned = Tree(arrays, en_learned, R, t)
    lim = Limits(lower, upper, vmax)
    held = (Rmp(FL, ML), Rmp(FH, MH))
    for r in range(Q.shape[0]):
        _advance(ro, r, steps, learned, Tree(arrays, en_hand[r], R, t), lim, held)


@njit
def _advance(ro: Rollouts, r: int, steps: Steps, learned: Tree, hand: Tree, lim: Limits,
             held: tuple[Rmp, Rmp]) -> None:
    """Rollout r from step k0 to k1: ``held`` the learned and the hand-designed root RMPs of every
    rollout (R, n), (R, n, n), kept between their evaluations (row r: this rollout's)."""
    n = ro.Q.shape[1]
    q = ro.Q[r]
    qd = ro.QD[r]
    hl, hh = held
    fl, Ml, fh, Mh = hl.f[r], hl.M[r], hh.f[r], hh.M[r]
    any_learned = _any(learned.enable)
    any_hand = _any(hand.enable)
    A = learned.arrays
    maps = block_scratch(1, A.chain.frame.shape[0], A.learned.i.shape[0], n)  # one row's scratch
    E = np.empty(0)  # no energies wanted
    f = np.empty(n)
    M = np.empty((n, n))
    qdd = np.empty(n)
    qn = np.empty(n)
    qdn = np.empty(n)
    for k in range(steps.k0, steps.k1):
        if not ro.alive[r]:
            break
        tk = k * steps.dt
        if tk >= ro.horizon[r] - 1e-12:
            ro.alive[r] = False
            break
        if k % steps.learned_every == 0 and any_learned:
            root_block(ro.Q, ro.QD, learned, r, maps, hl, E, False)
        if k % steps.hand_every == 0:
            if any_hand:
                root_block(ro.Q, ro.QD, hand, r, maps, hh, E, False)
            else:
                fh[:] = 0.0
                Mh[:] = 0.0
        for i in range(n):
            f[i] = fl[i] + fh[i]
            for j in range(n):
                M[i, j] = Ml[i, j] + Mh[i, j]
        resolve_row(f, M, steps.rcond, qdd)
        code = _euler(q, qd, qdd, steps.dt, lim, qn, qdn)
        if code != DIVERGED:
            _track(q, qd, lim, ro, r)
        if code != 0:
            ro.alive[r] = False
            ro.reason[r] = code
            ro.stop_time[r] = tk + steps.dt
            break


@njit
def _any(en: np.ndarray) -> bool:
    out = False
    for i in range(en.shape[0]):
        out = out or en[i]
    return out


@njit
def _euler(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, dt: float, lim: Limits, qn: np.ndarray,
           qdn: np.ndarray) -> int:
    """One semi-implicit Euler step of (q, q̇) (n,) in place with q̈ ``qdd`` (``qn``, ``qdn`` scratch);
    returns 0 or a guard code: DIVERGED (the state is kept), LIMIT or VELOCITY (the step is taken)."""
    finite = True
    hit_limit = False
    hit_speed = False
    for i in range(q.shape[0]):
        qdn[i] = qd[i] + dt * qdd[i]
        qn[i] = q[i] + dt * qdn[i]
        if not (np.isfinite(qn[i]) and np.isfinite(qdn[i])):
            finite = False
        if qn[i] < lim.lower[i] or qn[i] > lim.upper[i]:
            hit_limit = True
        if abs(qdn[i]) > lim.vmax[i]:
            hit_speed = True
    if not finite:
        return DIVERGED
    q[:] = qn
    qd[:] = qdn
    return LIMIT if hit_limit else (VELOCITY if hit_speed else 0)


@njit
def _track(q: np.ndarray, qd: np.ndarray, lim: Limits, ro: Rollouts, r: int) -> None:
    """Rollout r's smallest distance to a joint limit and largest |q̇_j|/limit_j, with (q, q̇)."""
    mm = np.inf
    rr = 0.0
    for i in range(q.shape[0]):
        mm = min(mm, q[i] - lim.lower[i], lim.upper[i] - q[i])
        rr = max(rr, abs(qd[i]) / lim.vmax[i])
    ro.min_margin[r] = min(ro.min_margin[r], mm)
    ro.max_ratio[r] = max(ro.max_ratio[r], rr)
