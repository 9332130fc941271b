"""Task maps of the leaves: the :class:`TaskMap` of a point or leaf, a point's leaf coordinates
(base or object frame) and the pullback of a leaf's natural RMP to joint space (docs/method.md §2;
:mod:`rmpcli.engine.tree` composes them).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rmpcli.engine._jit import njit


class TaskMap(NamedTuple):
    """A task map at one state: value y, rate ẏ = Jq̇, Jacobian J = ∂y/∂q and J̇q̇, for any leading
    axes (points, leaves, rows). Forward kinematics of P points: y = x (P, 3) m, ẏ (P, 3) m/s,
    J (P, 3, n) m/rad, J̇q̇ (P, 3) m/s² (base frame)."""

    y: np.ndarray
    yd: np.ndarray
    J: np.ndarray
    jd: np.ndarray


@njit
def task_at(m: TaskMap, k: int | tuple[int, int]) -> TaskMap:
    """Entry k of the leading axis (or axes, for a tuple k) of every array of ``m``."""
    return TaskMap(m.y[k], m.yd[k], m.J[k], m.jd[k])


@njit
def task_scratch(nb: int, m: int, n: int) -> TaskMap:
    """Scratch for nb rows of m three-dimensional task maps of n joints: (nb, m, 3), (nb, m, 3, n)."""
    return TaskMap(np.empty((nb, m, 3)), np.empty((nb, m, 3)), np.empty((nb, m, 3, n)), np.empty((nb, m, 3)))


@njit
def to_leaf(R: np.ndarray, t: np.ndarray, obj: bool, src: TaskMap, off: np.ndarray, dst: TaskMap) -> None:
    """Leaf coordinates ``dst`` of a point ``src`` (x, ẋ (3,), J (3, n), J̇q̇ (3,)): object frame
    (Rᵀ(x − t) − off) or base frame (x − off)."""
    x, xd, Jx, jd = src
    y, yd, J, hh = dst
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
def pullback(J: np.ndarray, hh: np.ndarray, fl: np.ndarray, Ml: np.ndarray, f: np.ndarray, M: np.ndarray) -> None:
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
