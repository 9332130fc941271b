"""An independent answer for the robot's kinematics in tests: pybullet's forward kinematics."""

from __future__ import annotations

import numpy as np


def pybullet_gripper(q: np.ndarray) -> np.ndarray:
    """The gripper control point (m, base frame) at joint angles ``q`` (7,) or (B, 7) rad, by
    pybullet's forward kinematics of the Panda URDF; (3,) or (B, 3)."""
    import pybullet as p

    from rmpcli.robots.panda import DEFAULT_CONTROL_POINTS, panda_urdf_path

    qs = np.atleast_2d(np.asarray(q, dtype=np.float64))
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(panda_urdf_path()), useFixedBase=True, physicsClientId=cid)
        links = {p.getJointInfo(body, i, physicsClientId=cid)[12].decode(): i
                 for i in range(p.getNumJoints(body, physicsClientId=cid))}
        link, offset = DEFAULT_CONTROL_POINTS["gripper"]
        out = []
        for qi in qs:
            for i, v in enumerate(qi):
                p.resetJointState(body, i, float(v), physicsClientId=cid)
            st = p.getLinkState(body, links[link], computeForwardKinematics=True, physicsClientId=cid)
            out.append(np.array(st[4]) + np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3) @ np.array(offset))
    finally:
        p.disconnect(cid)
    return np.asarray(out) if np.ndim(q) == 2 else out[0]
