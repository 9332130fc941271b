"""Obstacle shapes for collision leaves: signed distance (negative inside), its unit gradient and ẋᵀ∇²d ẋ.

Spheres, capsules, cylinders, boxes and planes; :mod:`rmpcli.engine.leaves` re-exports these names.
"""

from __future__ import annotations

import numpy as np

from rmpcli.engine._jit import njit

# obstacle shape codes; parameters (16,): sphere c(3) r; capsule p0(3) p1(3) r; cylinder c(3) unit
# axis(3) r half_length; box c(3) half_extents(3) R(9, row-major, columns = box axes in the base frame);
# plane p(3) unit normal(3) (the free side is where the normal points)
SPHERE, CAPSULE, CYLINDER, BOX, PLANE = range(5)
_TINY = 2.2250738585072014e-308  # the floor under a squared norm


@njit
def _norm3(v: np.ndarray) -> float:
    return np.sqrt(max(v[0] * v[0] + v[1] * v[1] + v[2] * v[2], _TINY))


@njit
def _dot3(a: np.ndarray, b: np.ndarray) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def obstacle_distance(shape: int, p: np.ndarray, x: np.ndarray, xd: np.ndarray,
                      grad: np.ndarray) -> tuple[float, float]:
    """(d, curvature) of point x (3,) base frame m moving at ẋ (3,) m/s; ∇d into ``grad`` (3,).
    ``shape`` a code above, ``p`` (16,) its parameters. One call per collision sphere: the shapes
    are inline but the box (:func:`_box`).

    Returns (d m, ẋᵀ∇²dẋ m/s²), d signed (negative inside), ∇d a unit vector. Where the distance is only
    piecewise smooth (box, cylinder), the gradient and Hessian are those of the closest feature (face, edge,
    corner, rim, cap; inside: the nearest face).
    """
    if shape == SPHERE:
        v = x - p[0:3]
        r = _norm3(v)
        grad[:] = v / r
        ud = _dot3(grad, xd)
        return r - p[3], (_dot3(xd, xd) - ud * ud) / r
    if shape == CAPSULE:
        e = p[3:6] - p[0:3]
        ell2 = max(_dot3(e, e), _TINY)
        rel = x - p[0:3]
        s_raw = _dot3(rel, e) / ell2
        s = min(max(s_raw, 0.0), 1.0)
        v = rel - s * e
        r = _norm3(v)
        grad[:] = v / r
        xe = xd.copy()
        if 0.0 < s_raw < 1.0:  # in the slab the distance is to a line: Hessian (P − u uᵀ)/r, P = I − ê êᵀ
            eh = e / np.sqrt(ell2)
            xe -= _dot3(xd, eh) * eh
        ud = _dot3(grad, xd)
        return r - p[6], (_dot3(xe, xe) - ud * ud) / r
    if shape == PLANE:  # d = n·(x − p): ∇d = n, ∇²d = 0 (negative on the far side)
        grad[:] = p[3:6]
        return _dot3(p[3:6], x - p[0:3]), 0.0
    if shape == CYLINDER:
        ax = p[3:6]
        v = x - p[0:3]
        a = _dot3(v, ax)
        wv = v - a * ax
        rho = _norm3(wv)
        w = wv / rho
        sg = -1.0 if a < 0.0 else 1.0
        dr = rho - p[6]
        da = abs(a) - p[7]
        w_xd = _dot3(w, xd)
        a_xd = _dot3(ax, xd)
        p_xd2 = _dot3(xd, xd) - a_xd * a_xd
        if dr > 0.0 and da > 0.0:  # rim: d = √(dr² + da²)
            d = np.sqrt(dr * dr + da * da)
            grad[:] = (dr * w + (da * sg) * ax) / d
            f_curv = w_xd * w_xd + a_xd * a_xd + dr * (p_xd2 - w_xd * w_xd) / rho
            return d, (f_curv - _dot3(grad, xd) ** 2) / d
        if dr >= da:  # side: d = ρ − R, ∇²d = (P − w wᵀ)/ρ
            grad[:] = w
            return dr, (p_xd2 - w_xd * w_xd) / rho
        grad[:] = sg * ax  # cap: ∇²d = 0
        return da, 0.0
    return _box(p, x, xd, grad)


@njit
def _box(p: np.ndarray, x: np.ndarray, xd: np.ndarray, grad: np.ndarray) -> tuple[float, float]:
    """:func:`obstacle_distance` of a box: in its local frame, the nearest face, edge or corner."""
    R = p[6:15]
    work = np.empty((5, 3))  # local coordinates, velocity, side signs, excess over the half extents, local ∇d
    pl, pd, sgn, q, gl = work[0], work[1], work[2], work[3], work[4]
    for i in range(3):  # local coordinates Rᵀ(x − c), Rᵀẋ
        pl[i] = R[i] * (x[0] - p[0]) + R[3 + i] * (x[1] - p[1]) + R[6 + i] * (x[2] - p[2])
        pd[i] = R[i] * xd[0] + R[3 + i] * xd[1] + R[6 + i] * xd[2]
    outside = False
    for i in range(3):
        sgn[i] = -1.0 if pl[i] < 0.0 else 1.0
        q[i] = abs(pl[i]) - p[3 + i]
        if q[i] > 0.0:
            outside = True
    gl[:] = 0.0
    if outside:
        qp = np.maximum(q, 0.0)
        d = _norm3(qp)
        gl[:] = sgn * qp / d
        s = 0.0
        for i in range(3):
            if q[i] > 0.0:
                s += pd[i] * pd[i]
        curv = (s - _dot3(gl, pd) ** 2) / d
    else:
        k = 0
        for i in range(1, 3):
            if q[i] > q[k]:
                k = i
        d = q[k]
        gl[k] = sgn[k]
        curv = 0.0
    for i in range(3):
        grad[i] = R[3 * i] * gl[0] + R[3 * i + 1] * gl[1] + R[3 * i + 2] * gl[2]
    return d, curv
