"""Forward kinematics of a serial revolute arm: positions, Jacobians and J̇q̇ of fixed points.

Base frame: the URDF's root link, metres; method, frames and units: :class:`Chain`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.taskmaps import TaskMap
from rmpcli.engine.urdf import parse_urdf


def _origin4(origin: Any) -> np.ndarray:
    """4×4 float64 transform of a URDF <origin rpy xyz> (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    out = np.eye(4)
    if origin is None:
        return out
    r, p, y = (float(v) for v in origin.rpy)
    xyz = origin.xyz
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    out[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                   [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                   [-sp, cp * sr, cp * cr]]
    out[:3, 3] = [float(v) for v in xyz]
    return out


class Chain:
    """The static data of a serial revolute-z arm and of P points on it, float64.

    ``S`` (n, 4, 4) static transforms; ``point_frame`` (P,) int: index into [base, F_0, …, F_{n−1}]
    of the frame each point is fixed in (= number of arm joints that move it); ``point_local``
    (P, 4) the homogeneous point in that frame (m). Raises ValueError naming what is not
    supported (a joint that is not revolute about z, a point off the chain).

    Frames and units: the base frame is the URDF's root link (``panda_link0`` for the Panda),
    metres; ``q`` (n,) rad, ``qd`` (n,) rad/s with n = 7 for the Panda (columns in URDF order).
    A point is a fixed offset (m) in the URDF frame of its link (the link frame, not the centre of
    mass: pybullet's ``calculateJacobian`` localPosition convention). Prismatic joints off the arm
    (the Panda's fingers) are held at ``finger_opening`` (m) and are not degrees of freedom.

    Method (:func:`fk_row`). Every arm joint rotates about the z axis of its child frame (checked when the URDF is
    parsed). With F_j the pose of joint j's child frame, F_j = F_{j−1} · S_j · Rz(q_j), where the
    static S_j (4, 4) collects the URDF origins (and fixed / held joints) between two arm joints,
    computed in float64 from the URDF text. A point x = F_k · l on a link below arm joint k; with
    a_j the z column of F_j, o_j its origin, v_j = a_j q̇_j and ω_j = Σ_{i≤j} v_i:

        J_j = a_j × (x − o_j)  (j ≤ k, else 0),   ẋ = Σ_j J_j q̇_j,
        ȧ_j = ω_j × a_j,   ȯ_j = ω_j × o_j − Σ_{i≤j} v_i × o_i,
        J̇q̇ = Σ_{j≤k} q̇_j [ȧ_j × (x − o_j) + a_j × (ẋ − ȯ_j)].

    :func:`fk_row` outputs, for P points (a :class:`~rmpcli.engine.taskmaps.TaskMap`): ``X`` (P, 3) m,
    ``XD`` (P, 3) m/s, ``J`` (P, 3, n) m/rad, ``JD`` (P, 3) m/s², all in the base frame. Tests check them against
    pybullet's kinematics and finite differences.
    """

    def __init__(self, urdf_text: str, joint_names: Sequence[str], finger_opening: float,
                 point_links: Sequence[str], point_offsets: np.ndarray) -> None:
        robot = parse_urdf(urdf_text)
        parent_of = {j.child: j for j in robot.joints}
        link_map = robot.link_map
        arm = [str(n) for n in joint_names]
        joints = {j.name: j for j in robot.joints}
        for name in arm:
            jt = joints[name]
            if jt.type not in ("revolute", "continuous"):
                raise ValueError(f"joint {name} is {jt.type}; the engine's chain needs revolute joints")
            axis = np.asarray(jt.axis if jt.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
            if not np.allclose(axis / np.linalg.norm(axis), (0.0, 0.0, 1.0), rtol=0.0, atol=1e-12):
                raise ValueError(f"joint {name} rotates about {axis.tolist()} in its child frame; the engine's "
                                 "chain needs z axes (0, 0, 1)")
        root = robot.get_root()

        def link_origin(link: str) -> np.ndarray:
            return _origin4(getattr(link_map.get(link), "origin", None))

        def path(link: str) -> list[str]:  # links from the root down to ``link``
            out = [link]
            while out[-1] in parent_of:
                out.append(parent_of[out[-1]].parent)
            if out[-1] != root:
                raise ValueError(f"link {link} does not hang from the root {root}")
            return out[::-1]

        def static(link: str) -> np.ndarray:  # link offset @ joint offset (pytorch-kinematics' convention)
            if link == root:
                return link_origin(link)
            return link_origin(link) @ _origin4(parent_of[link].origin)

        def const_local(link: str) -> np.ndarray:  # a frame driven by no arm joint
            out = static(link)
            if link == root:
                return out
            jt = parent_of[link]
            if jt.type == "fixed":
                return out
            if jt.type == "prismatic":
                ax = np.asarray(jt.axis if jt.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
                tr = np.eye(4)
                tr[:3, 3] = float(finger_opening) * ax / np.linalg.norm(ax)
                return out @ tr
            raise ValueError(f"joint {jt.name} of type {jt.type} is off the arm and cannot be held")

        children = [joints[n].child for n in arm]
        full = path(children[-1])
        pos = [full.index(c) for c in children]
        if pos != sorted(pos):
            raise ValueError("the arm joints do not form a serial chain in order")
        n = len(arm)
        S = np.zeros((n, 4, 4))
        start = 0
        for j, pj in enumerate(pos):
            T = np.eye(4)
            for link in full[start:pj]:
                T = T @ const_local(link)
            S[j] = T @ static(full[pj])
            start = pj + 1
        frames, locals_ = [], []
        offsets = np.asarray(point_offsets, dtype=np.float64).reshape(-1, 3)
        for p, link in enumerate(point_links):
            lp = path(str(link))
            above = [parent_of[f].name for f in lp[1:] if parent_of[f].name in arm]
            k = len(above) - 1
            if above != arm[: k + 1]:
                raise ValueError(f"point {p} on link {link} is not on the serial arm chain")
            first = 0 if k < 0 else lp.index(children[k]) + 1
            T = np.eye(4)
            for f in lp[first:]:
                T = T @ const_local(f)
            frames.append(k + 1)
            locals_.append(T @ np.r_[offsets[p], 1.0])
        self.n_joints = n
        self.S = np.ascontiguousarray(S)
        self.point_frame = np.asarray(frames, dtype=np.int64)
        self.point_local = np.ascontiguousarray(np.asarray(locals_, dtype=np.float64).reshape(-1, 4))

    @property
    def n_points(self) -> int:
        return int(self.point_frame.shape[0])

    def forward(self, q: np.ndarray, qd: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched kinematics: ``q``, ``qd`` (B, n) -> x (B, P, 3) m, J (B, P, 3, n) m/rad,
        J̇q̇ (B, P, 3) m/s² (base frame); ``qd`` None = zero velocity."""
        q = np.ascontiguousarray(np.asarray(q, dtype=np.float64).reshape(-1, self.n_joints))
        qd = np.zeros_like(q) if qd is None else np.ascontiguousarray(np.asarray(qd, dtype=np.float64).reshape(q.shape))
        return fk_batch(q, qd, self.S, self.point_frame, self.point_local)


@njit
def fk_row(q: np.ndarray, qd: np.ndarray, S: np.ndarray, pt_frame: np.ndarray, pt_local: np.ndarray,
           out: TaskMap) -> None:
    """One configuration (method: :class:`Chain`): fills ``out`` (x, ẋ (P, 3), J (P, 3, n), J̇q̇ (P, 3)).

    Scalar code throughout (no temporaries): a (n, 3) joint axes, o origins, w angular
    velocities ω_j, ad = ȧ_j, od = ȯ_j."""
    X, XD, J, JD = out
    n = S.shape[0]
    F = np.zeros((n + 1, 3, 4))
    F[0, 0, 0] = 1.0
    F[0, 1, 1] = 1.0
    F[0, 2, 2] = 1.0
    G = np.empty((3, 4))
    for j in range(n):
        c = np.cos(q[j])
        s = np.sin(q[j])
        for r in range(3):
            G[r, 0] = S[j, r, 0] * c + S[j, r, 1] * s
            G[r, 1] = S[j, r, 1] * c - S[j, r, 0] * s
            G[r, 2] = S[j, r, 2]
            G[r, 3] = S[j, r, 3]
        for r in range(3):
            for col in range(4):
                v = F[j, r, 0] * G[0, col] + F[j, r, 1] * G[1, col] + F[j, r, 2] * G[2, col]
                if col == 3:
                    v += F[j, r, 3]
                F[j + 1, r, col] = v
    a = np.empty((n, 3))
    o = np.empty((n, 3))
    ad = np.empty((n, 3))
    od = np.empty((n, 3))
    w0 = w1 = w2 = 0.0
    s0 = s1 = s2 = 0.0
    for j in range(n):
        a0, a1, a2 = F[j + 1, 0, 2], F[j + 1, 1, 2], F[j + 1, 2, 2]
        o0, o1, o2 = F[j + 1, 0, 3], F[j + 1, 1, 3], F[j + 1, 2, 3]
        a[j, 0], a[j, 1], a[j, 2] = a0, a1, a2
        o[j, 0], o[j, 1], o[j, 2] = o0, o1, o2
        v0, v1, v2 = a0 * qd[j], a1 * qd[j], a2 * qd[j]
        w0 += v0
        w1 += v1
        w2 += v2
        s0 += v1 * o2 - v2 * o1  # Σ v_i × o_i
        s1 += v2 * o0 - v0 * o2
        s2 += v0 * o1 - v1 * o0
        ad[j, 0] = w1 * a2 - w2 * a1
        ad[j, 1] = w2 * a0 - w0 * a2
        ad[j, 2] = w0 * a1 - w1 * a0
        od[j, 0] = w1 * o2 - w2 * o1 - s0
        od[j, 1] = w2 * o0 - w0 * o2 - s1
        od[j, 2] = w0 * o1 - w1 * o0 - s2
    for p in range(pt_frame.shape[0]):
        k = pt_frame[p]
        l0, l1, l2, l3 = pt_local[p, 0], pt_local[p, 1], pt_local[p, 2], pt_local[p, 3]
        x0 = F[k, 0, 0] * l0 + F[k, 0, 1] * l1 + F[k, 0, 2] * l2 + F[k, 0, 3] * l3
        x1 = F[k, 1, 0] * l0 + F[k, 1, 1] * l1 + F[k, 1, 2] * l2 + F[k, 1, 3] * l3
        x2 = F[k, 2, 0] * l0 + F[k, 2, 1] * l1 + F[k, 2, 2] * l2 + F[k, 2, 3] * l3
        X[p, 0], X[p, 1], X[p, 2] = x0, x1, x2
        e0 = e1 = e2 = 0.0
        for j in range(n):
            if j < k:
                r0, r1, r2 = x0 - o[j, 0], x1 - o[j, 1], x2 - o[j, 2]
                c0 = a[j, 1] * r2 - a[j, 2] * r1
                c1 = a[j, 2] * r0 - a[j, 0] * r2
                c2 = a[j, 0] * r1 - a[j, 1] * r0
            else:
                c0 = c1 = c2 = 0.0
            J[p, 0, j], J[p, 1, j], J[p, 2, j] = c0, c1, c2
            e0 += c0 * qd[j]
            e1 += c1 * qd[j]
            e2 += c2 * qd[j]
        XD[p, 0], XD[p, 1], XD[p, 2] = e0, e1, e2
        h0 = h1 = h2 = 0.0
        for j in range(k):
            r0, r1, r2 = x0 - o[j, 0], x1 - o[j, 1], x2 - o[j, 2]
            u0, u1, u2 = e0 - od[j, 0], e1 - od[j, 1], e2 - od[j, 2]
            h0 += qd[j] * (ad[j, 1] * r2 - ad[j, 2] * r1 + a[j, 1] * u2 - a[j, 2] * u1)
            h1 += qd[j] * (ad[j, 2] * r0 - ad[j, 0] * r2 + a[j, 2] * u0 - a[j, 0] * u2)
            h2 += qd[j] * (ad[j, 0] * r1 - ad[j, 1] * r0 + a[j, 0] * u1 - a[j, 1] * u0)
        JD[p, 0], JD[p, 1], JD[p, 2] = h0, h1, h2


@njit
def fk_batch(Q: np.ndarray, QD: np.ndarray, S: np.ndarray, pt_frame: np.ndarray,
             pt_local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fk_row` over rows: Q, QD (B, n) -> X (B, P, 3), J (B, P, 3, n), JD (B, P, 3)."""
    b = Q.shape[0]
    n = S.shape[0]
    p = pt_frame.shape[0]
    X = np.empty((b, p, 3))
    XD = np.empty((b, p, 3))
    J = np.empty((b, p, 3, n))
    JD = np.empty((b, p, 3))
    for r in range(b):
        fk_row(Q[r], QD[r], S, pt_frame, pt_local, TaskMap(X[r], XD[r], J[r], JD[r]))
    return X, J, JD
