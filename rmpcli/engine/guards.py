"""Input and output checks of the public policy call (``Policy.__call__``), compiled: one pass over
the rows, no temporaries. A robot must never get a NaN torque from a NaN joint reading.
"""

from __future__ import annotations

import numpy as np

from rmpcli.engine._jit import njit


@njit
def check_states(Q: np.ndarray, QD: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 margin: float) -> tuple[int, int, int]:  # pragma: no cover  (compiled)
    """(code, row, joint) of the first bad entry of Q, QD (B, n) rad, rad/s; (0, 0, 0) if none.

    Codes: 0 fine; 1 q not finite; 2 q̇ not finite; 3 q below its lower limit by more than ``margin``; 4 above its
    upper limit by more. ``rmp bench perf`` times the policy call with these checks.
    """
    b, n = Q.shape
    for r in range(b):
        for j in range(n):
            q = Q[r, j]
            if not np.isfinite(q):
                return 1, r, j
            if not np.isfinite(QD[r, j]):
                return 2, r, j
            if q < lower[j] - margin:
                return 3, r, j
            if q > upper[j] + margin:
                return 4, r, j
    return 0, 0, 0


@njit
def first_not_finite(A: np.ndarray) -> tuple[int, int]:  # pragma: no cover  (compiled)
    """(row, col) of the first non-finite entry of A (B, n), or (-1, -1)."""
    b, n = A.shape
    for r in range(b):
        for j in range(n):
            if not np.isfinite(A[r, j]):
                return r, j
    return -1, -1


@njit
def check_poses(T: np.ndarray, tol: float) -> tuple[int, int]:  # pragma: no cover  (compiled)
    """(code, row) of the first pose of T (B, 4, 4) that is not a rigid transform; (0, 0) if none.

    Codes: 0 fine; 1 not finite; 2 last row not [0, 0, 0, 1]; 3 R not a rotation (‖RᵀR − I‖_max > tol or det R < 0).
    """
    for r in range(T.shape[0]):
        for i in range(4):
            for j in range(4):
                if not np.isfinite(T[r, i, j]):
                    return 1, r
        if T[r, 3, 0] != 0.0 or T[r, 3, 1] != 0.0 or T[r, 3, 2] != 0.0 or T[r, 3, 3] != 1.0:
            return 2, r
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += T[r, k, i] * T[r, k, j]
                if abs(s - (1.0 if i == j else 0.0)) > tol:
                    return 3, r
        det = (T[r, 0, 0] * (T[r, 1, 1] * T[r, 2, 2] - T[r, 1, 2] * T[r, 2, 1])
               - T[r, 0, 1] * (T[r, 1, 0] * T[r, 2, 2] - T[r, 1, 2] * T[r, 2, 0])
               + T[r, 0, 2] * (T[r, 1, 0] * T[r, 2, 1] - T[r, 1, 1] * T[r, 2, 0]))
        if det < 0.0:
            return 3, r
    return 0, 0
