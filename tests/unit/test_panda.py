"""PandaModel (rmpcli/robots/panda.py) against pybullet and finite differences, float64.

Shapes: q, qd (B, 7) rad, rad/s; x (B, P, 3) m; J (B, P, 3, 7); Jdqd (B, P, 3) m/s², all in
the base frame panda_link0. Tolerances: pybullet is float32-accurate (~1e-7 m), hence 1e-6.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from rmpcli.errors import ConfigError
from rmpcli.robots.panda import DEFAULT_CONTROL_POINTS, DEFAULT_SPHERES, PandaModel, panda_urdf_path

ROOT = Path(__file__).resolve().parents[2]
YAML = ROOT / "conf" / "robot" / "panda.yaml"
DEMO = ROOT / "data" / "franka" / "drawer_closing" / "demo_00.csv"
N_CONFIGS = 20


@pytest.fixture(scope="module")
def cfg() -> dict:
    return yaml.safe_load(YAML.read_text())


@pytest.fixture(scope="module")
def model(cfg) -> PandaModel:
    return PandaModel.from_config(cfg)


@pytest.fixture(scope="module")
def configs(model) -> tuple[np.ndarray, np.ndarray]:
    """(N, 7) rad uniformly within the datasheet limits, (N, 7) rad/s within the velocity limits."""
    g = np.random.default_rng(0)
    q = model.lower + g.uniform(size=(N_CONFIGS, 7)) * (model.upper - model.lower)
    qd = g.uniform(-1, 1, size=(N_CONFIGS, 7)) * model.velocity_limit
    return q, qd


@pytest.fixture(scope="module")
def bullet(model):
    p = pytest.importorskip("pybullet")
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(panda_urdf_path()), useFixedBase=True, physicsClientId=cid)
        link_index = {"panda_link0": -1}
        joint_index = {}
        movable = []
        for i in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, i, physicsClientId=cid)
            link_index[info[12].decode()] = i
            joint_index[info[1].decode()] = i
            if info[2] != p.JOINT_FIXED:
                movable.append(i)
        arm = [joint_index[n] for n in model.joint_names]
        fingers = [i for i in movable if i not in arm]
        assert arm == list(range(7)) and fingers == [9, 10]
        yield p, cid, body, link_index, arm, fingers
    finally:
        p.disconnect(cid)


def _set(bullet, q_row: np.ndarray, opening: float) -> list[float]:
    """Set the 9 movable joints; returns their positions in pybullet's movable-joint order."""
    p, cid, body, _, arm, fingers = bullet
    for i, v in zip(arm, q_row, strict=True):
        p.resetJointState(body, i, float(v), physicsClientId=cid)
    for i in fingers:
        p.resetJointState(body, i, opening, physicsClientId=cid)
    return [float(v) for v in q_row] + [opening] * len(fingers)


def test_points_and_defaults_match_yaml(model):
    assert model.n_joints == 7 and model.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert model.point_names[:3] == list(DEFAULT_CONTROL_POINTS)
    assert model.point_names[3:] == [f"sphere_{i}" for i in range(len(DEFAULT_SPHERES))]
    assert model.point_links == [v[0] for v in DEFAULT_CONTROL_POINTS.values()] + [s[0] for s in DEFAULT_SPHERES]
    expected = [v[1] for v in DEFAULT_CONTROL_POINTS.values()] + [s[1] for s in DEFAULT_SPHERES]
    assert np.array_equal(model.offsets, np.asarray(expected, dtype=np.float64))
    assert np.array_equal(model.sphere_radii, np.asarray([s[2] for s in DEFAULT_SPHERES], dtype=np.float64))
    assert bool((model.sphere_radii >= 0.06).all() and (model.sphere_radii <= 0.1).all())
    assert "panda_hand" in model.link_names and "panda_link0" in model.link_names
    # missing fields fall back to the same defaults
    default = PandaModel.from_config({"name": "panda"})
    assert default.point_names == model.point_names and np.array_equal(default.offsets, model.offsets)
    assert np.array_equal(default.lower, model.lower) and np.array_equal(default.upper, model.upper)


def test_shapes_and_no_qd(model, configs):
    q, qd = configs
    x, J, Jdqd = model.forward(q[:3])
    P = model.n_points
    assert x.shape == (3, P, 3) and J.shape == (3, P, 3, 7) and Jdqd.shape == (3, P, 3)
    assert x.dtype == np.float64 and not Jdqd.any()  # no velocity: J̇q̇ = 0
    x2, J2, Jdqd2 = model.forward(q[:3], qd[:3])
    assert np.array_equal(x, x2) and np.array_equal(J, J2) and np.abs(Jdqd2).max() > 0
    with pytest.raises(ValueError, match="shape"):
        model.forward(q[:, :6])


def _compare_with_pybullet(model, q, bullet) -> tuple[float, float]:
    """Max |x − x_pybullet| (m) and max |J − J_pybullet| over all points and configurations."""
    p, cid, body, link_index, _, _ = bullet
    x, J, _ = model.forward(q)
    offsets = model.offsets
    zeros = [0.0] * 9
    max_x = max_j = 0.0
    for b in range(q.shape[0]):
        positions = _set(bullet, q[b], model.finger_opening)
        for k, link in enumerate(model.point_links):
            li = link_index[link]
            if li < 0:
                # pybullet's base pose is its centre of mass: undo the URDF inertial offset
                com_pos, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
                inertial = p.getDynamicsInfo(body, -1, physicsClientId=cid)[3:5]
                pos, orn = p.multiplyTransforms(com_pos, com_orn, *p.invertTransform(*inertial))
            else:
                st = p.getLinkState(body, li, computeForwardKinematics=True, physicsClientId=cid)
                pos, orn = st[4], st[5]
            R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            ref_x = np.array(pos) + R @ offsets[k]
            max_x = max(max_x, float(np.abs(x[b, k] - ref_x).max()))
            if li >= 0:
                lin, _ang = p.calculateJacobian(
                    body, li, offsets[k].tolist(), positions, zeros, zeros, physicsClientId=cid
                )
                ref_J = np.array(lin)[:, :7]
                max_j = max(max_j, float(np.abs(J[b, k] - ref_J).max()))
            else:  # the base does not move
                max_j = max(max_j, float(np.abs(J[b, k]).max()))
    return max_x, max_j


@pytest.mark.sim
def test_fk_and_jacobian_vs_pybullet(model, configs, bullet):
    max_x, max_j = _compare_with_pybullet(model, configs[0], bullet)
    assert max_x < 1e-6, max_x
    assert max_j < 1e-6, max_j


@pytest.mark.sim
def test_points_on_fingers_and_base_vs_pybullet(configs, bullet):
    """Points on the finger links (moved by the fixed finger opening) and on the fixed base."""
    points = {
        "left_pad": ("panda_leftfinger", (0.0, 0.01, 0.05)),
        "right_pad": ("panda_rightfinger", (0.0, 0.01, 0.05)),
        "base": ("panda_link0", (0.1, 0.0, 0.05)),
        "tcp": ("panda_grasptarget", (0.0, 0.0, 0.0)),
    }
    model = PandaModel(points, finger_opening=0.03)
    max_x, max_j = _compare_with_pybullet(model, configs[0][:5], bullet)
    assert max_x < 1e-6, max_x
    assert max_j < 1e-6, max_j


def test_jacobian_vs_finite_differences(model, configs):
    q, _ = configs
    h = 1e-6
    N = q.shape[0]
    E = np.eye(7) * h
    qp = (q[:, None, :] + E).reshape(-1, 7)  # (N*7, 7)
    qm = (q[:, None, :] - E).reshape(-1, 7)
    xp, _, _ = model.forward(qp)
    xm, _, _ = model.forward(qm)
    fd = ((xp - xm) / (2 * h)).reshape(N, 7, model.n_points, 3).transpose(0, 2, 3, 1)  # (N, P, 3, 7)
    _, J, _ = model.forward(q)
    err = float(np.abs(J - fd).max())
    assert err < 1e-6, err


def test_jdqd_vs_finite_differences(model, configs):
    q, qd = configs
    h = 1e-6
    _, Jp, _ = model.forward(q + h * qd)
    _, Jm, _ = model.forward(q - h * qd)
    ref = np.einsum("bpij,bj->bpi", (Jp - Jm) / (2 * h), qd)  # (N, P, 3) m/s²
    _, _, Jdqd = model.forward(q, qd)
    rel = float((np.linalg.norm((Jdqd - ref).reshape(len(q), -1), axis=1)
                 / np.linalg.norm(ref.reshape(len(q), -1), axis=1)).max())
    assert rel < 1e-5, rel
    # per point too, relative to the configuration's scale (points near the base move slowly)
    scale = np.linalg.norm(ref.reshape(len(q), -1), axis=1)[:, None, None]
    assert float((np.abs(Jdqd - ref) / scale).max()) < 1e-5


def test_jdqd_is_the_second_time_derivative_of_the_positions(model, configs):
    """J̇q̇ = d²/dt² x(q + t q̇) at t = 0: a central second difference of positions alone (no J)."""
    q, qd = configs
    h = 1e-4
    xp, _, _ = model.forward(q + h * qd)
    x0, _, Jdqd = model.forward(q, qd)
    xm, _, _ = model.forward(q - h * qd)
    ref = (xp - 2 * x0 + xm) / h**2
    scale = np.abs(ref).max()
    assert float(np.abs(Jdqd - ref).max()) < 1e-5 * scale


@pytest.mark.sim
def test_gripper_on_demo_configuration_vs_pybullet(model, bullet):
    """The gripper point on a recorded demo configuration, against pybullet's panda_hand pose."""
    row = np.loadtxt(DEMO, delimiter=",", skiprows=1, max_rows=1)  # t, q1..q7, finger1, finger2, record_on
    q = row[1:8][None]
    x, _, _ = model.forward(q)
    gripper = x[0, model.point_names.index("gripper")]
    p, cid, body, link_index, _, _ = bullet
    _set(bullet, q[0], model.finger_opening)
    st = p.getLinkState(body, link_index["panda_hand"], computeForwardKinematics=True, physicsClientId=cid)
    R = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
    ref = np.array(st[4]) + R @ np.array(DEFAULT_CONTROL_POINTS["gripper"][1])
    assert float(np.abs(gripper - ref).max()) < 1e-6


def test_unknown_link_lists_valid_links(cfg):
    bad = dict(cfg, control_points={"gripper": {"link": "panda_hnd", "offset": [0, 0, 0.1]}})
    with pytest.raises(ConfigError, match="panda_hnd") as exc:
        PandaModel.from_config(bad)
    assert "panda_hand" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(ConfigError, match="panda_hand"):
        PandaModel({"p": ("hand", (0.0, 0.0, 0.0))})


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"control_points": {"g": {"link": "panda_hand", "offset": [0, 0.1]}}}, "offset"),
        ({"collision_spheres": [{"link": "panda_link3", "offset": [0, 0, 0], "radius": 0}]}, "radius"),
        ({"collision_spheres": [{"link": "panda_lnk3", "offset": [0, 0, 0], "radius": 0.1}]}, "panda_link3"),
        ({"lower": [0.0] * 7, "upper": [0.0] * 7}, "robot.lower"),
        ({"lower": [0.0] * 6}, "robot.lower"),
        ({"velocity_limit": [1.0] * 6 + [0.0]}, "velocity_limit"),
        ({"joint_names": ["panda_joint1"] * 7}, "joint_names"),
        ({"finger_opening": 0.1}, "finger_opening"),
        ({"urdf": "/nonexistent/panda.urdf"}, "robot.urdf"),
        ({"name": "ur5"}, "robot.name"),
    ],
)
def test_config_errors(cfg, change, needle):
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        PandaModel.from_config(dict(cfg, **change))


def test_fk_matches_pytorch_kinematics(model, configs):
    """A second independent implementation: pytorch-kinematics' forward kinematics of the same URDF
    (float64; it parses joint origins in float32, hence 1e-6 m)."""
    import pytorch_kinematics as pk
    import torch

    chain = pk.build_chain_from_urdf(model.urdf_text).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    q, _ = configs
    th = torch.zeros(len(q), len(names), dtype=torch.float64)
    for j, n in enumerate(names):
        th[:, j] = torch.as_tensor(q[:, model.joint_names.index(n)]) if n in model.joint_names else model.finger_opening
    frames = chain.forward_kinematics(th)
    x, _, _ = model.forward(q)
    for k, (link, off) in enumerate(zip(model.point_links, model.offsets, strict=True)):
        T = frames[link].get_matrix().numpy()  # (N, 4, 4) link -> base
        ref = T[:, :3, :3] @ off + T[:, :3, 3]
        assert np.abs(x[:, k] - ref).max() < 1e-6, link
