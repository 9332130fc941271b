"""Object frames of robot tasks (pure numpy): 4x4 homogeneous transforms, ``T_a_b`` the pose of frame b in frame
a (it maps coordinates in b into a; data/franka/README.md), positions in m.
"""

from __future__ import annotations

import numpy as np


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4)."""
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def virtual_frame(end_points: np.ndarray) -> np.ndarray:
    """T_base_object with identity rotation at the mean of ``end_points`` (K, 3), base frame."""
    T = np.eye(4)
    T[:3, 3] = end_points.mean(axis=0)
    return T


def measured_frame(T_world_base: np.ndarray, T_world_object: np.ndarray) -> np.ndarray:
    """T_base_object = inv(T_world_base) @ T_world_object, from one sample of each (4, 4)."""
    return invert(T_world_base) @ T_world_object


def to_object_frame(x_base: np.ndarray, T_base_object: np.ndarray) -> np.ndarray:
    """Points (N, 3) in the base frame -> the object frame: Rᵀ (x - t)."""
    R, t = T_base_object[:3, :3], T_base_object[:3, 3]
    return (x_base - t) @ R
