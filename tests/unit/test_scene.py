"""PyBullet scenes: object placement, distances against closed-form answers, config errors."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import assert_names

from rmpcli.errors import ConfigError
from rmpcli.robots.panda import PandaModel
from rmpcli.sim.obstacles import obstacle_objects
from rmpcli.sim.scene import Scene, parse_task_objects, rpy_matrix

Q = np.array([0.1, -0.4, 0.2, -2.1, 0.1, 1.8, 0.6])


def _hand_point(q: np.ndarray) -> np.ndarray:
    x, _, _ = PandaModel.from_config({}).forward(q[None])
    return x[0, 0]  # gripper centre, base frame (m)


def test_object_frame_bodies_follow_the_object_pose():
    objs = parse_task_objects({"front": {"shape": "box", "role": "target", "frame": "object",
                                         "position": [0.1, 0.0, 0.0], "rpy_deg": [0, 0, 90],
                                         "half_extents": [0.01, 0.2, 0.1]},
                               "post": {"shape": "sphere", "role": "fixture", "frame": "base",
                                        "position": [0.0, 0.5, 0.2], "radius": 0.05}})
    T = np.eye(4)
    T[:3, :3] = rpy_matrix([0.0, 0.0, 0.3])
    T[:3, 3] = [0.5, -0.2, 0.3]
    with Scene(objs, T) as sc:
        assert np.allclose(sc.pose("front"), T @ objs[0].T_local, atol=1e-6)
        assert np.allclose(sc.pose("post")[:3, 3], [0.0, 0.5, 0.2], atol=1e-9)
        T2 = T.copy()
        T2[:3, 3] += [0.0, 0.05, 0.0]
        sc.place_objects(T2)
        assert np.allclose(sc.pose("front")[:3, 3], (T2 @ objs[0].T_local)[:3, 3], atol=1e-6)
        assert np.allclose(sc.pose("post")[:3, 3], [0.0, 0.5, 0.2], atol=1e-9)  # base-frame body stays


def test_distance_to_a_sphere_matches_the_geometry():
    """A sphere centred 10 cm beyond the fingertips (along the hand's approach axis): the closest
    robot surface is the fingertip pad, so the distance is 10 cm − radius − (pad beyond the point)."""
    model = PandaModel.from_config({})
    x, _, _ = model.forward(Q[None])
    g, fl, fr = (x[0, k] for k in range(3))
    mid = (fl + fr) / 2
    approach = (mid - g) / np.linalg.norm(mid - g)
    centre = mid + 0.10 * approach
    objs = parse_task_objects({"ball": {"shape": "sphere", "role": "obstacle", "position": centre.tolist(),
                                        "radius": 0.03}})
    with Scene(objs, np.eye(4)) as sc:
        sc.set_q(Q)
        d = sc.distance("ball", 0.5)
        # fingertip points lie on the pads' ends: the true gap is within a few mm of 7 cm
        assert 0.060 < d < 0.071
        assert sc.distance("ball", 0.01) == pytest.approx(0.01)  # nothing closer than the cap
        objs2 = parse_task_objects({"ball": {"shape": "sphere", "role": "obstacle", "position": fl.tolist(),
                                             "radius": 0.01}})
    with Scene(objs2, np.eye(4)) as sc2:
        sc2.set_q(Q)
        assert sc2.distance("ball", 0.5) < 0  # the left fingertip is inside it: penetration


def test_scene_kinematics_agree_with_the_engine_model():
    """pybullet's own FK of panda_hand vs PandaModel's gripper point (0.1 m along the hand's z)."""
    with Scene([], np.eye(4)) as sc:
        sc.set_q(Q)
        names = [sc.client.getJointInfo(sc.robot, j)[12].decode() for j in range(sc.client.getNumJoints(sc.robot))]
        hand = sc.client.getLinkState(sc.robot, names.index("panda_hand"), computeForwardKinematics=True)
        R = np.asarray(sc.client.getMatrixFromQuaternion(hand[5])).reshape(3, 3)
        gripper = np.asarray(hand[4]) + R @ [0.0, 0.0, 0.1]
    assert np.allclose(gripper, _hand_point(Q), atol=1e-6)


def test_tree_obstacles_become_bodies_with_their_axis():
    objs = obstacle_objects({"bar": {"shape": "cylinder", "center": [0.7, -0.15, 0.25], "axis": [1.0, 0.0, 0.0],
                                     "radius": 0.04, "half_length": 0.1},
                             "cap": {"shape": "capsule", "p0": [0, 0, 0], "p1": [0, 0.2, 0], "radius": 0.02}})
    assert np.allclose(objs[0].T_local[:3, 2], [1, 0, 0]) and objs[0].dims["length"] == pytest.approx(0.2)
    assert np.allclose(objs[1].T_local[:3, 3], [0, 0.1, 0]) and np.allclose(objs[1].T_local[:3, 2], [0, 1, 0])
    R = objs[0].T_local[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize("spec,parts", [  # the key, the bad value, and what is valid where the message says
    ({"a": {"shape": "cone"}}, ["task.scene.a.shape", "cone", "box", "sphere", "cylinder"]),
    ({"a": {"shape": "box", "half_extents": [0.1, 0.1]}}, ["task.scene.a.half_extents", re.compile(r"\b3\b")]),
    ({"a": {"shape": "box", "half_extents": [0.1, -0.1, 0.1]}}, ["task.scene.a.half_extents", "-0.1", "> 0"]),
    ({"a": {"shape": "sphere", "radius": 0}}, ["task.scene.a.radius", "> 0"]),
    ({"a": {"shape": "sphere", "radius": 0.1, "role": "wall"}}, ["task.scene.a.role", "wall", "target", "fixture",
                                                                 "obstacle"]),
    ({"a": {"shape": "sphere", "radius": 0.1, "frame": "world"}}, ["task.scene.a.frame", "world", "object", "base"]),
    ({"a": {"shape": "sphere", "radius": 0.1, "colour": "red"}}, ["task.scene.a", "colour", "radius"]),
    ({"a": {"shape": "cylinder", "radius": 0.1}}, ["task.scene.a.length"]),
    ({"a": {"shape": "sphere", "radius": 0.1, "position": [0, "x", 0]}}, ["task.scene.a.position", "'x'"]),
    ({"a": 3}, ["task.scene.a", re.compile(r"\b3\b"), "mapping"]),
])
def test_bad_scene_objects_are_named(spec, parts):
    with pytest.raises(ConfigError) as exc:
        parse_task_objects(spec)
    assert_names(exc.value, *parts)


def test_a_scene_body_taken_as_a_tree_obstacle_has_the_distance_pybullet_measures_to_it():
    """``{scene: NAME}`` -> the body's geometry in its frame: the engine's distance (object-frame obstacle at
    Rᵀ(x − t)) against PyBullet's closest points between a probe sphere and the body itself."""
    from rmpcli.engine.leaves import obstacle_distance
    from rmpcli.engine.registry import pack_obstacle
    from rmpcli.sim.obstacles import resolve_scene_obstacles

    scene = {"cab": {"shape": "box", "role": "fixture", "frame": "object", "position": [0.15, -0.18, -0.18],
                     "rpy_deg": [5, -10, -50.7], "half_extents": [0.2, 0.25, 0.2]},
             "ball": {"shape": "sphere", "role": "fixture", "frame": "object", "position": [0.0, 0.3, 0.1],
                      "radius": 0.07},
             "post": {"shape": "cylinder", "role": "fixture", "frame": "base", "position": [0.3, 0.4, 0.2],
                      "rpy_deg": [30, 0, 20], "radius": 0.04, "length": 0.3}}
    tree = resolve_scene_obstacles({"leaves": {}, "obstacles": {k: {"scene": k} for k in scene}}, scene)
    T = np.eye(4)
    T[:3, :3] = rpy_matrix([0.1, -0.2, 0.7])
    T[:3, 3] = [0.55, -0.1, 0.3]
    rng = np.random.default_rng(5)
    objs = parse_task_objects(scene)
    assert obstacle_objects(tree["obstacles"]) == []  # the bodies are the scene's: no second copy
    with Scene(objs, T) as sc:
        c, pb = sc.client, sc._pb
        probe_r = 0.01
        probe = c.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=c.createCollisionShape(pb.GEOM_SPHERE,
                                                                                                 radius=probe_r))
        for name, o in tree["obstacles"].items():
            assert o["scene"] == name and o["frame"] == scene[name]["frame"]
            shape, prm = pack_obstacle(o)
            p = np.zeros(16)
            p[: len(prm)] = prm
            centre = sc.pose(name)[:3, 3]
            n_checked = 0
            for _ in range(40):
                x = centre + rng.normal(size=3) * 0.25
                R, t = (T[:3, :3], T[:3, 3]) if o["frame"] == "object" else (np.eye(3), np.zeros(3))
                d, _ = obstacle_distance(shape, p, R.T @ (x - t), np.zeros(3), np.empty(3))
                if not 0.02 < d < 0.2:  # outside, within PyBullet's query distance
                    continue
                c.resetBasePositionAndOrientation(probe, x.tolist(), [0, 0, 0, 1])
                pts = c.getClosestPoints(probe, sc.bodies[name], 0.5)
                assert pts, name
                assert abs(min(pt[8] for pt in pts) + probe_r - d) < 1e-3, (name, x)
                n_checked += 1
            assert n_checked >= 10, name
