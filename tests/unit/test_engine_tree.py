"""RMPflow in the engine (rmpcli.engine.tree) and the policy a user loads (rmpcli.policy.Policy).

Pullbacks are checked against an independent assembly: each leaf's own (f, M) from its kernel,
the task map's Jacobian and J̇q̇ by finite differences of forward-kinematics positions, and
f_r = Σ Jᵀ(f − M J̇q̇), M_r = Σ JᵀMJ in numpy. The whole tree's energy must not rise along RK4
rollouts; the API must keep shapes, array types and dtypes.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import assert_energy_falls_along_rk4, assert_names, number

from rmpcli.bench.synthetic import READY_Q, synthetic_policy
from rmpcli.engine.leaves import barrier_1d, goal_row, learned_row
from rmpcli.policy import build_policy, validate_tree_spec
from rmpcli.robots.panda import PandaModel


@pytest.fixture(scope="module")
def policy():
    model = PandaModel.from_config({})
    x = model.forward(np.asarray([READY_Q]))[0][0, model.n_control_points + 6]  # a collision sphere on link5
    pole = {"shape": "cylinder", "center": (x + [0.0, 0.2, 0.0]).tolist(), "axis": [1.0, 0.0, 0.0], "radius": 0.03,
            "half_length": 0.1}
    return synthetic_policy(obstacles={"pole": pole}, extra_leaves={
        "reach": {"type": "goal_attractor", "point": "finger_left", "goal": [0.45, 0.05, 0.35], "frame": "base"},
        "caps": {"type": "velocity_cap"}})


def _states(rng, n=8):
    return np.asarray(READY_Q) + rng.normal(0, 0.2, (n, 7)), rng.normal(0, 0.5, (n, 7))


def _fd_map(fn, q, qd, h=1e-6, h2=1e-4):
    """y = fn(q) (B, m): its Jacobian (B, m, 7) and J̇q̇ = d²/dt² y(q + t q̇) by central differences."""
    J = np.stack([(fn(q + h * e) - fn(q - h * e)) / (2 * h) for e in np.eye(7)], -1)
    jd = (fn(q + h2 * qd) - 2 * fn(q) + fn(q - h2 * qd)) / h2**2
    return J, jd


def _pull(J, jd, f, M):
    g = f - np.einsum("bij,bj->bi", M, jd)
    return np.einsum("bij,bi->bj", J, g), np.einsum("bki,bkl,blj->bij", J, M, J)


def test_goal_collision_and_learned_pullbacks_match_an_independent_assembly(policy):
    rng = np.random.default_rng(0)
    q, qd = _states(rng)
    chain = policy.model.chain
    names = policy.model.point_names

    def pts(qq):
        return chain.forward(qq)[0]

    # goal attractor on finger_left, base frame: y = x − goal
    k = names.index("finger_left")
    spec = policy.spec["leaves"]["reach"]
    goal = np.asarray(spec["goal"])
    J, jd = _fd_map(lambda qq: pts(qq)[:, k] - goal, q, qd)
    y, yd = pts(q)[:, k] - goal, np.einsum("bij,bj->bi", J, qd)
    p = np.array([spec[n] for n in ("gain", "alpha", "damping", "metric_scalar", "metric_length", "min_metric")])
    f, M = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
    for b in range(len(q)):
        goal_row(y[b], yd[b], p, f[b], M[b])
    ref = _pull(J, jd, f, M)
    got = policy.root_rmp(q, qd, leaves=["reach"])
    for a, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(a, r, rtol=1e-5, atol=1e-5 * np.abs(r).max())

    # collision of every collision sphere with the pole (cylinder): y_s = d(x_s) − r_s, summed
    from rmpcli.engine.leaves import obstacle_distance
    from rmpcli.engine.registry import pack_obstacle

    shape, prm = pack_obstacle(policy.spec["obstacles"]["pole"])
    prm = np.r_[prm, np.zeros(16 - len(prm))]
    cspec = policy.spec["leaves"]["avoid_pole"]
    bar = np.array([cspec[n] for n in ("active_distance", "min_distance", "weight", "gain", "damping", "epsilon",
                                       "switch_velocity")])
    f_r, M_r = np.zeros((len(q), 7)), np.zeros((len(q), 7, 7))
    ncp = policy.model.n_control_points
    for s, rad in enumerate(policy.model.sphere_radii):
        def dist(qq, s=s, rad=rad):
            x = pts(qq)[:, ncp + s]
            g = np.empty(3)
            return np.array([[obstacle_distance(shape, prm, xi, np.zeros(3), g)[0] - rad] for xi in x])
        J, jd = _fd_map(dist, q, qd)
        d = dist(q)
        dd = np.einsum("bij,bj->bi", J, qd)
        fm = np.array([barrier_1d(d[b, 0], dd[b, 0], bar)[:2] for b in range(len(q))])
        a, m = _pull(J, jd, fm[:, :1], fm[:, 1][:, None, None])
        f_r += a
        M_r += m
    got = policy.root_rmp(q, qd, leaves=["avoid_pole"])
    assert np.abs(M_r).max() > 0  # the pole is within reach of some sphere
    np.testing.assert_allclose(got[0], f_r, rtol=1e-4, atol=1e-4 * (np.abs(f_r).max() + 1e-9))
    np.testing.assert_allclose(got[1], M_r, rtol=1e-4, atol=1e-4 * (np.abs(M_r).max() + 1e-9))

    # learned leaf on the gripper, object frame: y = Rᵀ(x − t) − shift
    T = policy.object_pose[0]
    a = policy.program.arrays
    names_arr = dict(zip(("S", "pt_frame", "pt_local", "lrn_i", "lrn_f", "lrn_ms", "lrn_tilt", "lrn_C", "lrn_b",
                          "lrn_w", "lrn_layers"), a[:11], strict=False))
    g0 = policy.program.leaf_index["gripper"]
    li, lf = names_arr["lrn_i"][g0], names_arr["lrn_f"][g0]
    kp, c0, nc, l0, nl = li[:5]
    shift = lf[7:10]

    def ymap(qq):
        return (pts(qq)[:, kp] - T[:3, 3]) @ T[:3, :3] - shift
    J, jd = _fd_map(ymap, q, qd)
    y, yd = ymap(q), np.einsum("bij,bj->bi", J, qd)
    f, M = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
    for b in range(len(q)):
        learned_row(y[b], yd[b], names_arr["lrn_C"][c0:c0 + nc], names_arr["lrn_b"][c0:c0 + nc],
                    names_arr["lrn_tilt"][g0], lf[2], lf[3], True, names_arr["lrn_w"],
                    names_arr["lrn_layers"][l0:l0 + nl], names_arr["lrn_ms"][g0], lf[4], lf[5], lf[6], lf[0], lf[1],
                    f[b], M[b])
    ref = _pull(J, jd, f, M)
    got = policy.root_rmp(q, qd, leaves=["gripper"])
    for a_, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(a_, r, rtol=1e-4, atol=1e-4 * np.abs(r).max())


def test_the_root_is_the_sum_of_its_leaves_and_resolve_solves_it(policy):
    q, qd = _states(np.random.default_rng(1))
    f, M = policy.root_rmp(q, qd)
    parts = [policy.root_rmp(q, qd, leaves=[n]) for n in policy.leaf_names]
    np.testing.assert_allclose(f, sum(p[0] for p in parts), rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(M, sum(p[1] for p in parts), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(policy(q, qd), np.linalg.solve(M, f[..., None])[..., 0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(policy.resolve(f, M), policy(q, qd), rtol=1e-12, atol=1e-12)


def test_the_object_pose_moves_the_learned_goals(policy):
    """Energy at rest of the learned gripper leaf = gain·Φ(y), y from FK and the pose in numpy."""
    q = np.asarray(READY_Q)[None] + 0.05
    g0 = policy.program.leaf_index["gripper"]
    a = policy.program.arrays
    li, lf = a[3][g0], a[4][g0]
    from rmpcli.learn.potential import Potential

    pot = Potential(a[7][li[1]:li[1] + li[2]], a[8][li[1]:li[1] + li[2]], lf[2], lf[3], a[6][g0])
    x = policy.model.forward(q)[0][0, li[0]]
    base = policy.object_pose[0]
    for shift in ([0.0, 0.0, 0.0], [0.05, -0.02, 0.03]):
        T = base.copy()
        T[:3, 3] += shift
        policy.set_object_pose(T)
        y = (x - T[:3, 3]) @ T[:3, :3] - lf[7:10]
        np.testing.assert_allclose(policy.energy(q, np.zeros((1, 7)), leaves=["gripper"]),
                                   lf[0] * pot.value(y[None]), rtol=1e-12)
    # one pose per row = each row evaluated with its own pose
    T2 = np.stack([base, T])
    qq, qdd = np.repeat(q, 2, 0), np.full((2, 7), 0.1)
    both = policy(qq, qdd, object_pose=T2)
    np.testing.assert_allclose(both[0], policy(q, qdd[:1], object_pose=base)[0], rtol=1e-12)
    np.testing.assert_allclose(both[1], policy(q, qdd[:1], object_pose=T)[0], rtol=1e-12)
    policy.set_object_pose(base)


def test_a_batch_gives_what_each_row_gives_alone(policy):
    """A batch is evaluated in blocks of rows (the learned metrics as matrix products): across
    block boundaries, with one pose for all rows and one pose per row, every row's q̈, root RMP
    and energy equal those of the row evaluated alone."""
    rng = np.random.default_rng(7)
    q, qd = _states(rng, n=37)
    base = policy.object_pose[0]
    poses = np.repeat(base[None], len(q), 0)
    poses[:, :3, 3] += rng.normal(0, 0.02, (len(q), 3))
    for pose in (base, poses):
        batch = policy(q, qd, object_pose=pose)
        policy.set_object_pose(pose)  # a (B, 4, 4) pose given to a call holds for that call only
        f, M = policy.root_rmp(q, qd)
        E = policy.energy(q, qd)
        for r in range(len(q)):
            policy.set_object_pose(pose if pose.ndim == 2 else pose[r])
            np.testing.assert_allclose(batch[r], policy(q[r], qd[r]), rtol=1e-9, atol=1e-9)
            fr, Mr = policy.root_rmp(q[r], qd[r])
            np.testing.assert_allclose(f[r], fr[0], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(M[r], Mr[0], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(E[r], policy.energy(q[r], qd[r]), rtol=1e-12)
            policy.set_object_pose(pose)
    policy.set_object_pose(base)


def test_energy_never_increases_along_rk4_rollouts_of_every_leaf_type(policy):
    rng = np.random.default_rng(2)
    q, qd = _states(rng, 6)
    q = np.clip(q, policy.model.lower + 0.05, policy.model.upper - 0.05)  # starts inside every barrier
    assert_energy_falls_along_rk4(policy, q, qd, 1e-3, 400)


def test_the_api_keeps_shapes_array_types_and_dtypes(policy):
    q, qd = _states(np.random.default_rng(3), 4)
    ref = policy(q, qd)
    assert ref.shape == (4, 7) and ref.dtype == np.float64
    one = policy(q[0], qd[0])
    assert one.shape == (7,)
    np.testing.assert_allclose(one, ref[0], rtol=1e-14)
    np.testing.assert_allclose(policy(q.tolist(), qd.tolist()), ref, rtol=1e-14)
    f32 = policy(q.astype(np.float32), qd.astype(np.float32))
    assert f32.dtype == np.float32
    t = policy(torch.as_tensor(q), torch.as_tensor(qd))
    assert isinstance(t, torch.Tensor) and t.dtype == torch.float64
    np.testing.assert_allclose(t.numpy(), ref, rtol=1e-14)
    t32 = policy(torch.as_tensor(q[0], dtype=torch.float32), torch.as_tensor(qd[0], dtype=torch.float32))
    assert t32.dtype == torch.float32 and t32.shape == (7,)
    with pytest.raises(ValueError) as exc:
        policy(q[:, :6], qd[:, :6])
    assert_names(exc.value, "(4, 6)", "(B, 7)")  # the shape given, the shapes taken
    with pytest.raises(ValueError) as exc:
        policy(q, qd[:2])
    assert_names(exc.value, "qd", "(2, 7)", "(4, 7)")  # q̇'s shape, and q's it must have
    with pytest.raises(ValueError) as exc:
        policy(q[:3], qd[:3], object_pose=np.repeat(np.eye(4)[None], 2, 0))
    assert_names(exc.value, number(2), number(3))  # the poses given, the rows of the batch
    policy.set_object_pose(policy.default_pose)


def test_a_hand_designed_policy_builds_from_a_spec_without_learned_leaves():
    model = PandaModel.from_config({})
    spec = validate_tree_spec({"leaves": {"limits": {"type": "joint_limit"}, "damping": {"type": "damping"}}},
                              control_points=model.point_names[:3], n_spheres=model.n_spheres, subtasks=None)
    pol = build_policy(spec, model, {}, np.eye(4))
    q = (model.lower + model.upper) / 2
    np.testing.assert_allclose(pol(q, np.zeros(7)), np.zeros(7), atol=1e-12)  # at rest, far from the limits
    assert pol.learned_leaves == [] and pol.leaf_kind("limits") == "joint_limit"


def _hand_policy(model, leaves: dict, obstacles: dict | None = None):
    spec = validate_tree_spec({"leaves": leaves, "obstacles": obstacles or {}},
                              control_points=model.point_names[:3], n_spheres=model.n_spheres, subtasks=None)
    return build_policy(spec, model, {}, np.eye(4))


def test_the_joint_limit_barrier_stops_a_joint_thrown_at_its_limit():
    from rmpcli.engine.integrate import robot_steps

    model = PandaModel.from_config({})
    pol = _hand_policy(model, {"limits": {"type": "joint_limit"}, "damping": {"type": "damping", "gain": 0.0}})
    q0 = np.tile((model.lower + model.upper) / 2, (3, 1))
    q0[:, 3] = model.upper[3] - 0.25  # joint 4, 0.25 rad below its limit, thrown at it at 0.5, 1, 2 rad/s
    q, qd = q0.copy(), np.zeros((3, 7))
    qd[:, 3] = [0.5, 1.0, 2.0]
    alive, code = np.ones(3, dtype=bool), np.zeros(3, dtype=np.int64)
    stop, horizon = np.full(3, 2.0), np.full(3, 2.0)
    mm, mr = np.full(3, np.inf), np.zeros(3)
    F, Mz = np.zeros((3, 7)), np.zeros((3, 7, 7))
    robot_steps(q, qd, alive, code, stop, horizon, 0, 2000, 1e-3, 20, 1, pol._R, pol._t, pol.program.mask([]),
                np.stack([pol.program.mask(None)] * 3), pol.program.arrays, pol.rcond, model.lower, model.upper,
                np.full(7, 10.0), F.copy(), Mz.copy(), F.copy(), Mz.copy(), mm, mr)
    assert (code == 0).all() and (mm > 0).all()  # never reached the limit
    assert (mm < 0.2).all()  # it did move toward it


def test_collision_avoidance_keeps_every_sphere_out_of_an_obstacle_on_the_way_to_a_goal():
    from rmpcli.engine.leaves import obstacle_distance
    from rmpcli.engine.registry import pack_obstacle
    from rmpcli.engine.robot_rollout import RolloutSettings, rollout_robot

    model = PandaModel.from_config({})
    x0 = model.forward(np.asarray([READY_Q]))[0][0, 0]
    goal = x0 + [0.0, 0.35, 0.0]
    ball = {"shape": "sphere", "center": (x0 + [0.0, 0.17, 0.0]).tolist(), "radius": 0.04}
    leaves = {"reach": {"type": "goal_attractor", "point": "gripper", "goal": goal.tolist(), "frame": "base"},
              "avoid": {"type": "collision", "obstacle": "ball"}, "limits": {"type": "joint_limit"},
              "damping": {"type": "damping"}}
    free = _hand_policy(model, {k: v for k, v in leaves.items() if k != "avoid"})
    pol = _hand_policy(model, leaves, {"ball": ball})
    q0 = np.asarray(READY_Q)[None]
    shape, prm = pack_obstacle(ball)
    prm = np.r_[prm, np.zeros(16 - len(prm))]

    def min_clearance(ro):
        q = ro.q[0][np.isfinite(ro.q[0]).all(1)]
        x = model.forward(q)[0][:, model.n_control_points:]
        g = np.empty(3)
        d = np.array([[obstacle_distance(shape, prm, xs, np.zeros(3), g)[0] for xs in row] for row in x])
        return float((d - model.sphere_radii).min())

    every5 = RolloutSettings(record_every=5)
    hit = rollout_robot(free, q0, np.eye(4)[None], np.array([4.0]), every5)
    ok = rollout_robot(pol, q0, np.eye(4)[None], np.array([4.0]), every5)
    assert min_clearance(hit) < 0  # without the leaf the arm goes through the ball
    assert min_clearance(ok) > 0


def test_a_plane_obstacle_keeps_the_hand_above_a_table_it_is_pulled_through():
    """A goal 10 cm below a table top (a plane obstacle 5 cm below the hand): without the collision
    leaf the hand goes through the table; with it every collision sphere of the hand stays above."""
    from rmpcli.engine.robot_rollout import RolloutSettings, rollout_robot

    model = PandaModel.from_config({})
    x0 = model.forward(np.asarray([READY_Q]))[0][0, 0]
    table = {"shape": "plane", "point": (x0 - [0.0, 0.0, 0.05]).tolist(), "normal": [0.0, 0.0, 1.0]}
    leaves = {"reach": {"type": "goal_attractor", "point": "gripper", "goal": (x0 - [0.0, 0.0, 0.15]).tolist(),
                        "frame": "base"},
              "avoid": {"type": "collision", "obstacle": "table"}, "limits": {"type": "joint_limit"},
              "damping": {"type": "damping"}}
    free = _hand_policy(model, {k: v for k, v in leaves.items() if k != "avoid"})
    pol = _hand_policy(model, leaves, {"table": table})
    q0 = np.asarray(READY_Q)[None]
    hand = [i for i, link in enumerate(model.point_links[model.n_control_points:])
            if link in ("panda_hand", "panda_leftfinger", "panda_rightfinger")]
    assert hand

    def min_height(ro):  # the hand spheres' lowest point above the table (m), by forward kinematics
        q = ro.q[0][np.isfinite(ro.q[0]).all(1)]
        x = model.forward(q)[0][:, model.n_control_points:][:, hand]
        return float((x[..., 2] - table["point"][2] - model.sphere_radii[hand]).min())

    every5 = RolloutSettings(record_every=5)
    assert min_height(rollout_robot(free, q0, np.eye(4)[None], np.array([4.0]), every5)) < -0.03
    assert min_height(rollout_robot(pol, q0, np.eye(4)[None], np.array([4.0]), every5)) > 0


def test_a_posture_leaf_moves_the_arm_through_its_null_space_and_leaves_the_hand_where_it_is():
    """The gripper held at its place by a goal attractor, a posture 0.69 rad away (joints 1, 3, 5):
    without the posture leaf the arm stays as it is; with it (default weight 0.01) the arm moves toward
    the posture in the null space of the gripper task, and the gripper stays within 1 mm (forward
    kinematics of the final configuration)."""
    from rmpcli.engine.robot_rollout import RolloutSettings, rollout_robot

    model = PandaModel.from_config({})
    q0 = np.asarray(READY_Q)[None]
    x0 = model.forward(q0)[0][0, 0]
    target = np.asarray(READY_Q) + np.array([0.4, 0.0, -0.4, 0.0, 0.4, 0.0, 0.0])
    base = {"hold": {"type": "goal_attractor", "point": "gripper", "goal": x0.tolist(), "frame": "base"},
            "limits": {"type": "joint_limit"}, "damping": {"type": "damping"}}
    out = {}
    for name, extra in (("without", {}), ("with", {"posture": {"type": "posture", "target": target.tolist()}})):
        ro = rollout_robot(_hand_policy(model, {**base, **extra}), q0, np.eye(4)[None], np.array([20.0]),
                           RolloutSettings(record_every=10))
        q = ro.q[0][np.isfinite(ro.q[0]).all(1)][-1]
        out[name] = (np.linalg.norm(q - target), np.linalg.norm(model.forward(q[None])[0][0, 0] - x0))
    start = np.linalg.norm(q0[0] - target)
    assert out["without"][0] == pytest.approx(start, abs=1e-3)
    assert out["with"][0] < 0.4 * start
    assert out["with"][1] < 1e-3


def _to_base(o: dict, T: np.ndarray) -> dict:
    """An obstacle spec given in the object frame T_base_object (4, 4), rewritten in the base frame."""
    R, t = T[:3, :3], T[:3, 3]
    out = {k: v for k, v in o.items() if k != "frame"}
    for k in ("center", "p0", "p1", "point"):
        if k in o:
            out[k] = (R @ np.asarray(o[k]) + t).tolist()
    for k in ("axis", "normal"):
        if k in o:
            out[k] = (R @ np.asarray(o[k])).tolist()
    if o["shape"] == "box":
        out["R"] = (R @ np.asarray(o.get("R", np.eye(3)))).tolist()
    return out


@pytest.mark.parametrize("shape", ["sphere", "capsule", "cylinder", "box", "plane"])
def test_an_obstacle_in_the_object_frame_is_the_same_obstacle_moved_by_the_object_pose(shape):
    """Independent answer: the same collision leaf with the obstacle's fields moved into the base frame by
    hand (numpy). Root f and M agree at random states and two object poses, and the object pose moves it."""
    from rmpcli.engine.registry import OBSTACLE_EXAMPLES

    model = PandaModel.from_config({})
    rng = np.random.default_rng(11)
    local = {**OBSTACLE_EXAMPLES[shape], "frame": "object"}
    for k in ("center", "p0", "p1", "point"):  # put it near the arm once moved (object frame ~ 0.3 m from base)
        if k in local:
            local[k] = (np.asarray(local[k]) - [0.4, 0.0, 0.3] + rng.normal(0, 0.03, 3)).tolist()
    if shape == "plane":
        local["point"] = [0.0, 0.0, -0.25]
    leaves = {"avoid": {"type": "collision", "obstacle": "o", "active_distance": 0.3}}
    obj = _hand_policy(model, leaves, {"o": local})
    q, qd = _states(rng, 6)
    poses = []
    for yaw, t in ((0.4, [0.45, 0.05, 0.35]), (-1.1, [0.35, -0.15, 0.45])):
        T = np.eye(4)
        tilt = np.linalg.qr(np.eye(3) + rng.normal(0, 0.3, (3, 3)))[0]
        T[:3, :3] = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]) @ tilt
        T[:3, :3] *= np.sign(np.linalg.det(T[:3, :3]))  # a proper rotation
        T[:3, 3] = t
        poses.append(T)
        base = _hand_policy(model, leaves, {"o": _to_base(local, T)})
        obj.set_object_pose(T)
        f, M = obj.root_rmp(q, qd)
        fb, Mb = base.root_rmp(q, qd)
        assert np.abs(fb).max() > 1e-3  # the leaf acts at these states
        # to rounding: some spheres are inside the obstacle, where the barrier's f reaches 1e5
        np.testing.assert_allclose(f, fb, rtol=1e-7, atol=1e-10 * np.abs(fb).max())
        np.testing.assert_allclose(M, Mb, rtol=1e-7, atol=1e-10 * np.abs(Mb).max())
        np.testing.assert_allclose(obj.energy(q, qd), base.energy(q, qd), rtol=1e-9)
    obj.set_object_pose(poses[0])
    f0 = obj.root_rmp(q, qd)[0]
    obj.set_object_pose(poses[1])
    assert np.abs(obj.root_rmp(q, qd)[0] - f0).max() > 1e-3  # the obstacle moved with the object
