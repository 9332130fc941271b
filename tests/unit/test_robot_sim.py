"""Whole-robot rollouts (rmpcli.engine.robot_rollout): events, guards, stop reasons, contact checks."""

from __future__ import annotations

import numpy as np
import pytest

from rmpcli.engine.robot_rollout import Event, RolloutSettings, rollout_robot
from rmpcli.policy import build_policy, validate_tree_spec
from rmpcli.robots.panda import PandaModel
from rmpcli.sim.scene import Scene, parse_task_objects

Q0 = np.array([[0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]])


@pytest.fixture(scope="module")
def model():
    return PandaModel.from_config({})


def _policy(model, goal_frame="object"):
    spec = validate_tree_spec({"leaves": {
        "reach": {"type": "goal_attractor", "point": "gripper", "goal": [0.0, 0.0, 0.0], "frame": goal_frame,
                  "gain": 2.0, "damping": 4.0},
        "joint_limits": {"type": "joint_limit"}, "damping": {"type": "damping"}}, "obstacles": {}},
        control_points=model.point_names[:3], n_spheres=model.n_spheres, subtasks=[])
    return build_policy(spec, model, {}, np.eye(4))


def _pose(xyz):
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


def test_a_moved_object_moves_the_goal_and_the_rollout_follows(model):
    policy = _policy(model)
    T0 = _pose([0.45, 0.1, 0.35])[None]
    move = np.eye(4)
    move[:3, 3] = [0.0, -0.15, 0.05]
    ro = rollout_robot(policy, Q0, T0, np.array([12.0]), RolloutSettings(
        dt=2e-3, learned_every=10, check_every=5, record_every=10,
        events=[Event("move_object", np.array([0.5]), T=move)], point_leaves={"gripper": 0}, stop_tolerance=1e-3))
    assert np.allclose(ro.object_pose[0], move @ T0[0])
    x, _, _ = model.forward(ro.q[0][np.isfinite(ro.q[0]).all(1)][-1:])
    # the gripper ends at the *moved* object origin (base frame), and the recorded point (object
    # frame current at each sample) says the same
    assert np.linalg.norm(x[0, 0] - (move @ T0[0])[:3, 3]) < 2e-3
    pts = ro.points[0, :, 0]
    last = pts[np.isfinite(pts).all(1)][-1]
    assert np.linalg.norm(last) < 2e-3
    t_move = int(0.5 / (10 * 2e-3))
    assert np.linalg.norm(pts[t_move + 1] - pts[t_move - 1]) > 0.1  # the frame jumped under the arm
    assert ro.stop_reason == ["settled"] and ro.min_margin[0] > 0


def _guard_case(reason: str):
    """A real policy and robot model that stop a rollout for ``reason``: a strong pull to a far goal
    with no joint-limit leaf, on a model with a tight velocity limit (velocity) or a tight joint window
    around the start (limit); a NaN object pose under an object-frame goal (diverged); damping only,
    which never moves (timeout)."""
    lo, hi = Q0[0] - 2.0, Q0[0] + 2.0
    vel = None
    if reason == "limit":
        lo, hi = Q0[0] - 0.02, Q0[0] + 0.02
    if reason == "velocity":
        vel = [0.2] * 7
    model = PandaModel.from_config({"lower": np.maximum(lo, -2.9).tolist(), "upper": np.minimum(hi, 2.9).tolist(),
                                    "velocity_limit": vel})
    leaves = {"damping": {"type": "damping"}}
    if reason != "timeout":
        leaves["reach"] = {"type": "goal_attractor", "point": "gripper", "goal": [0.3, 0.4, 0.1],
                           "frame": "object" if reason == "diverged" else "base", "gain": 20.0, "damping": 0.5}
    spec = validate_tree_spec({"leaves": leaves, "obstacles": {}}, control_points=model.point_names[:3],
                              n_spheres=model.n_spheres, subtasks=[])
    pose = np.full((4, 4), np.nan) if reason == "diverged" else np.eye(4)
    return model, build_policy(spec, model, {}, np.eye(4)), pose


@pytest.mark.parametrize("reason", ["velocity", "limit", "diverged", "timeout"])
def test_guards_stop_a_rollout_and_keep_its_data(reason):
    model, policy, pose = _guard_case(reason)
    ro = rollout_robot(policy, Q0, pose[None], np.array([3.0]),
                       RolloutSettings(dt=1e-3, record_every=10, check_every=10))
    assert ro.stop_reason[0] == reason
    q = ro.q[0]
    finite = np.isfinite(q).all(1)
    assert finite[0] and (finite[: finite.sum()]).all()  # data up to the stop, NaN after it
    if reason == "timeout":
        assert finite.all() and ro.stop_time[0] == pytest.approx(3.0)
    else:
        assert not finite[-1] and ro.stop_time[0] < 3.0
    if reason == "limit":
        assert ro.min_margin[0] < 0  # the offending state is kept
    if reason == "velocity":
        assert ro.max_speed_ratio[0] > 1.0


def test_contact_with_a_fixture_stops_the_rollout_but_a_target_does_not(model):
    policy = _policy(model, goal_frame="base")
    spec = policy.spec
    spec["leaves"]["reach"]["goal"] = [0.5, 0.0, 0.3]
    policy = build_policy(spec, model, {}, np.eye(4))
    x, _, _ = model.forward(Q0)
    start = x[0, 0]
    mid = (start + np.array([0.5, 0.0, 0.3])) / 2
    out = {}
    for role in ("fixture", "target"):
        objs = parse_task_objects({"wall": {"shape": "sphere", "role": role, "position": mid.tolist(), "radius": 0.04}})
        scene = Scene(objs, np.eye(4))
        try:
            out[role] = rollout_robot(policy, Q0, np.eye(4)[None], np.array([6.0]), RolloutSettings(
                dt=2e-3, check_every=5, record_every=10, point_leaves={"gripper": 0}), scenes=[scene])
        finally:
            scene.close()
    hit = out["fixture"]
    assert hit.stop_reason == ["collision"] and hit.contacts and hit.contacts[0][2] == "wall"
    assert hit.contacts[0][3] <= 0.0
    passed = out["target"]
    assert passed.stop_reason[0] != "collision" and passed.contacts  # touched, recorded, not a failure


def test_an_added_obstacle_appears_at_its_time(model):
    spec = validate_tree_spec({"leaves": {
        "reach": {"type": "goal_attractor", "point": "gripper", "goal": [0.45, 0.1, 0.35], "frame": "base"},
        "joint_limits": {"type": "joint_limit"}, "avoid": {"type": "collision", "obstacle": "ball"},
        "damping": {"type": "damping"}},
        "obstacles": {"ball": {"shape": "sphere", "center": [0.3, 0.4, 0.3], "radius": 0.05}}},
        control_points=model.point_names[:3], n_spheres=model.n_spheres, subtasks=[])
    policy = build_policy(spec, model, {}, np.eye(4))
    from rmpcli.sim.obstacles import obstacle_objects

    scene = Scene(obstacle_objects(spec["obstacles"]), np.eye(4))
    try:
        ro = rollout_robot(policy, Q0, np.eye(4)[None], np.array([1.0]), RolloutSettings(
            dt=2e-3, check_every=5, record_every=5, obstacle_names=["ball"],
            events=[Event("add_obstacle", np.array([0.5]), obstacle="ball")]), scenes=[scene])
    finally:
        scene.close()
    clear = ro.clearance[0, :, 0]
    k = int(0.5 / (5 * 2e-3))
    assert np.isnan(clear[:k]).all() and np.isfinite(clear[k + 1 : k + 10]).all()
    assert 0 < np.nanmin(clear) < 0.5  # m, PyBullet distance once the ball exists


def test_the_compiled_integrator_equals_a_python_loop_over_the_public_api(model):
    """rollout_robot's engine loop (two rates, held learned RMP) against semi-implicit Euler written
    here with policy(q, qd) — every leaf every step (the goal attractor counts as hand-designed)."""
    policy = _policy(model)
    T0 = np.repeat(_pose([0.45, 0.1, 0.35])[None], 2, 0)
    q0 = np.repeat(Q0, 2, axis=0)
    q0[1, 0] += 0.3
    ro = rollout_robot(policy, q0, T0, np.array([1.0, 1.0]), RolloutSettings(dt=2e-3, check_every=5, record_every=10))
    policy.set_object_pose(T0)
    q, qd = q0.copy(), np.zeros_like(q0)
    for k in range(1, 501):
        qd = qd + 2e-3 * policy(q, qd)
        q = q + 2e-3 * qd
        if k % 10 == 0:
            np.testing.assert_allclose(ro.q[:, k // 10], q, atol=1e-10)


def test_progress_is_reported_as_a_cumulative_step_count(model):
    """The simulate progress bar gets the number of integrated steps so far (it stayed at 0 when
    it was given 1 per step)."""
    policy = _policy(model)
    seen: list[int] = []
    rollout_robot(policy, Q0, _pose([0.45, 0.1, 0.35])[None], np.array([0.5]),
                  RolloutSettings(dt=1e-3, check_every=10, record_every=20), progress=seen.append)
    assert seen == sorted(seen) and len(set(seen)) == len(seen) and seen[-1] == 500 and len(seen) >= 25
