import numpy as np

from rmpcli.demos.frames import invert, measured_frame, to_object_frame, virtual_frame


def _random_pose(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = q, rng.normal(size=3)
    return T


def test_invert_and_measured_frame_against_numpy_inverse():
    rng = np.random.default_rng(0)
    a, b = _random_pose(rng), _random_pose(rng)
    assert np.allclose(invert(a), np.linalg.inv(a))
    assert np.allclose(measured_frame(a, b), np.linalg.inv(a) @ b)


def test_to_object_frame_maps_the_object_origin_to_zero_and_back():
    rng = np.random.default_rng(1)
    T = _random_pose(rng)
    pts_obj = rng.normal(size=(5, 3))
    pts_base = pts_obj @ T[:3, :3].T + T[:3, 3]
    assert np.allclose(to_object_frame(pts_base, T), pts_obj)
    assert np.allclose(to_object_frame(T[None, :3, 3], T), 0)


def test_virtual_frame_sits_at_the_mean_end_point():
    ends = np.array([[0.6, -0.4, 0.2], [0.64, -0.45, 0.22]])
    T = virtual_frame(ends)
    assert np.allclose(T[:3, :3], np.eye(3)) and np.allclose(T[:3, 3], ends.mean(0))
