"""The dynamics mode's physics against independent answers: the identified inertials, gravity, the
drawer's mass, friction and damping, and the push schedule."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import assert_names

from rmpcli.config.compose import compose
from rmpcli.errors import ConfigError
from rmpcli.robots.panda_dynamics import INERTIALS
from rmpcli.sim.articulated import demonstrated_push, parse_articulated
from rmpcli.sim.pushes import parse_pushes, push_schedule
from rmpcli.sim.scene import Scene, parse_task_objects, rpy_matrix

pytestmark = pytest.mark.sim

Q = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.7])


def _links(sc: Scene) -> dict[str, int]:
    c = sc.client
    return {c.getJointInfo(sc.robot, j)[12].decode(): j for j in range(c.getNumJoints(sc.robot))}


def test_the_dynamics_robot_has_the_identified_masses_and_centres_of_mass():
    with Scene([], np.eye(4), dynamics=True) as sc:
        c, links = sc.client, _links(sc)
        sc.set_q(Q)
        for name, (mass, com, _inertia) in INERTIALS.items():
            if name == "panda_link0":  # the fixed base: pybullet reports a fixed base as massless
                continue
            j = links[name]
            assert c.getDynamicsInfo(sc.robot, j)[0] == pytest.approx(mass)
            state = c.getLinkState(sc.robot, j, computeForwardKinematics=True)
            R = np.asarray(c.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            # the centre of mass pybullet simulates = the link frame + the table's offset
            assert np.allclose(state[0], np.asarray(state[4]) + R @ np.asarray(com), atol=1e-9)


def test_gravity_torques_equal_the_sum_over_the_links_beyond_each_joint():
    """pybullet's inverse dynamics at rest (RNEA) vs τ_j = Σ_{links after j} (z_j × (c_i − o_j))·(m_i g)."""
    with Scene([], np.eye(4), dynamics=True) as sc:
        c, pb = sc.client, sc._pb
        sc.set_q(Q)
        movable = [j for j in range(c.getNumJoints(sc.robot)) if c.getJointInfo(sc.robot, j)[2] != pb.JOINT_FIXED]
        qs = [c.getJointState(sc.robot, j)[0] for j in movable]
        tau = np.asarray(c.calculateInverseDynamics(sc.robot, qs, [0.0] * len(qs), [0.0] * len(qs)))
        g = np.array([0.0, 0.0, -9.81])
        for m, j in enumerate(sc.arm_joints):
            state = c.getLinkState(sc.robot, j, computeForwardKinematics=True)
            Rc = np.asarray(c.getMatrixFromQuaternion(state[1])).reshape(3, 3)  # pybullet gives the joint axis
            axis, origin = Rc @ np.asarray(c.getJointInfo(sc.robot, j)[13]), np.asarray(state[4])  # in the COM frame
            total = 0.0
            for i in range(j, c.getNumJoints(sc.robot)):  # every link downstream of joint j
                mass = c.getDynamicsInfo(sc.robot, i)[0]
                com = np.asarray(c.getLinkState(sc.robot, i, computeForwardKinematics=True)[0])
                total += np.cross(axis, com - origin) @ (mass * g)
            assert tau[m] == pytest.approx(-total, rel=1e-6, abs=1e-5), m  # agree to ~5e-8 relative


def test_gravity_is_on_and_the_inverse_dynamics_holds_the_arm_still():
    with Scene([], np.eye(4), dynamics=True) as sc:
        c, pb = sc.client, sc._pb
        movable = [j for j in range(c.getNumJoints(sc.robot)) if c.getJointInfo(sc.robot, j)[2] != pb.JOINT_FIXED]
        arm_pos = [movable.index(j) for j in sc.arm_joints]
        for hold in (False, True):
            for j, v in zip(sc.arm_joints, Q, strict=True):
                c.resetJointState(sc.robot, j, float(v), 0.0)
            for _ in range(200):  # 0.2 s
                if hold:
                    st = c.getJointStates(sc.robot, movable)
                    tau = c.calculateInverseDynamics(sc.robot, [s[0] for s in st], [s[1] for s in st],
                                                     [0.0] * len(movable))
                    forces = [tau[i] for i in arm_pos]
                else:
                    forces = [0.0] * 7
                c.setJointMotorControlArray(sc.robot, sc.arm_joints, pb.TORQUE_CONTROL, forces=forces)
                c.stepSimulation()
            q = np.array([s[0] for s in c.getJointStates(sc.robot, sc.arm_joints)])
            if hold:
                assert np.abs(q - Q).max() < 1e-4
            else:
                assert np.abs(q - Q).max() > 0.05  # no torque: it falls


def _drawer_scene(opening: float, mass: float = 2.0, friction: float = 2.0, damping: float = 5.0):
    cfg = compose(["task=drawer_closing"])
    spec = {"drawer": {**dict(cfg.task.articulated.drawer), "mass": mass, "friction": friction,
                       "damping": damping, "opening": opening}}
    objects = parse_task_objects(cfg.task.scene)
    arts = parse_articulated(spec, [o.name for o in objects])
    pose = np.eye(4)
    pose[:3, 3] = [2.0, 2.0, 0.5]  # far from the robot: nothing touches it
    sc = Scene(objects, pose, dynamics=True, articulations=arts)
    sc.set_joint_position("drawer", opening)
    return sc, arts[0]


def _push_drawer(sc: Scene, art, force: float, steps: int) -> None:
    """``force`` N on the drawer front along the closing direction for ``steps`` ticks of 1 ms."""
    body, link = sc.joint_of["drawer"]
    closing = -(sc.T_base_object[:3, :3] @ art.axis)  # world frame
    for _ in range(steps):
        com = sc.client.getLinkState(body, link)[0]
        sc.client.applyExternalForce(body, link, (force * closing).tolist(), com, sc._pb.WORLD_FRAME)
        sc.apply_joint_damping()
        sc.client.stepSimulation()


@pytest.mark.parametrize("force", [6.0, 12.0])
def test_a_known_push_moves_the_drawer_as_its_mass_friction_and_damping_predict(force: float):
    m, fc, b, T = 2.0, 2.0, 5.0, 0.3
    sc, art = _drawer_scene(0.3, m, fc, b)
    with sc:
        _push_drawer(sc, art, force, int(round(T / 1e-3)))
        moved = 0.3 - sc.joint_position("drawer")[0]
    # m v' = F - fc - b v from rest: v = v_inf (1 - exp(-t/tau)), x = v_inf (t - tau (1 - exp(-t/tau)))
    v_inf, tau = (force - fc) / b, m / b
    predicted = v_inf * (T - tau * (1 - np.exp(-T / tau)))
    assert moved == pytest.approx(predicted, rel=0.03)


def test_a_push_below_the_friction_does_not_move_the_drawer():
    sc, art = _drawer_scene(0.1)
    with sc:
        _push_drawer(sc, art, 1.5, 300)
        assert abs(sc.joint_position("drawer")[0] - 0.1) < 1e-4


def test_the_drawer_stops_at_closed():
    sc, art = _drawer_scene(0.02)
    with sc:
        _push_drawer(sc, art, 30.0, 1000)
        assert abs(sc.joint_position("drawer")[0]) < 1e-3


def test_the_demonstrated_push_is_the_final_stretch_on_the_closing_line():
    d = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    lateral = np.array([-d[1], d[0], 0.0])
    approach = [0.5 * lateral * (1 - s) - 0.25 * d for s in np.linspace(0, 1, 40)]  # sideways, 0.5 m -> the line
    push = [-0.25 * d * (1 - s) for s in np.linspace(0, 1, 60)[1:]]  # 0.25 m along d to the end
    length, per_demo = demonstrated_push([np.array(approach + push)], d, lateral_tolerance=0.02)
    # the line is reached 0.02 m of lateral before the approach ends: 0.25 m + a little more
    assert 0.25 - 1e-12 <= length <= 0.25 + 0.02 * 0.25 / 0.5 + 1e-9 and per_demo.shape == (1,)  # to rounding


def test_pushes_are_seeded_and_validated():
    spec = [{"at_fraction": "random", "force": 20.0, "duration": 0.2, "direction": "random"},
            {"at": 1.0, "force": 5.0, "duration": 0.1, "direction": [0, 0, 2]}]
    pushes = parse_pushes(spec)
    a, b = push_schedule(pushes, np.array([10.0, 12.0]), 3), push_schedule(pushes, np.array([10.0, 12.0]), 3)
    c = push_schedule(pushes, np.array([10.0, 12.0]), 4)
    assert all(np.allclose(x[2], y[2]) and x[0] == y[0] for ra, rb in zip(a, b, strict=True)
               for x, y in zip(ra, rb, strict=True))
    assert a[0][0][0] != c[0][0][0]
    assert 1.0 <= a[0][0][0] <= 7.0 and np.linalg.norm(a[0][0][2]) == pytest.approx(20.0)
    assert a[1][1][0] == 1.0 and np.allclose(a[1][1][2], [0, 0, 5.0])
    for bad, parts in [([{"at": 1, "force": -1, "duration": 0.1}], ["simulate.pushes[0].force", "-1"]),
                       ([{"force": 1, "duration": 0.1}], ["simulate.pushes[0]", re.compile(r"\bat\b"), "at_fraction"]),
                       ([{"at": 1, "force": 1, "duration": 0.1, "direction": [0, 0, 0]}],
                        ["simulate.pushes[0].direction", "[0, 0, 0]"]),
                       ([{"at": 1, "force": 1, "duration": 0.1, "where": "hand"}],
                        ["simulate.pushes[0]", "'where'", "direction"])]:  # ... and the valid fields
        with pytest.raises(ConfigError) as exc:
            parse_pushes(bad)
        assert_names(exc.value, *parts)


@pytest.mark.parametrize("overrides,parts", [  # the key, the value, and what is valid
    (["simulate.pushes=[{at: 1.0, force: 20, duration: 0.2}]"], ["simulate.pushes", "simulate.mode=dynamics"]),
    (["scenario=dynamics", "simulate.dt=0.005"], ["simulate.dt", "0.005", "0.002"]),
    (["scenario=dynamics", "simulate.reference=magic"], ["simulate.reference", "magic", "anchored", "integrated",
                                                         "desired"]),
    (["scenario=dynamics", "task.articulated.drawer.moving=lid"], ["task.articulated.drawer.moving", "lid",
                                                                   "task.scene", "drawer_front", "cabinet"]),
    (["scenario=dynamics", "task.articulated.drawer.mass=0"], ["task.articulated.drawer.mass", "> 0"]),
])
def test_bad_dynamics_settings_fail_before_any_work(overrides, parts):
    with pytest.raises(ConfigError) as exc:
        compose(["task=drawer_closing", *overrides])
    assert_names(exc.value, *parts)


def test_rpy_of_the_drawer_joint_matches_the_scene():
    """The drawer URDF puts the front where the kinematic scene has it when closed."""
    sc, _ = _drawer_scene(0.0)
    with sc:
        cfg = compose(["task=drawer_closing"])
        spec = cfg.task.scene.drawer_front
        want = sc.T_base_object[:3, :3] @ np.asarray(spec.position) + sc.T_base_object[:3, 3]
        assert np.allclose(sc.pose("drawer_front")[:3, 3], want, atol=1e-9)
        R = sc.T_base_object[:3, :3] @ rpy_matrix(np.radians(spec.rpy_deg))
        assert np.allclose(sc.pose("drawer_front")[:3, :3], R, atol=1e-9)


def _short_rollout(seed=0, **control):
    from rmpcli.bench.synthetic import READY_Q, synthetic_policy
    from rmpcli.engine.robot_rollout import RolloutSettings
    from rmpcli.sim.dynamics import Control, DynamicsSettings, rollout_dynamics

    policy = synthetic_policy()
    q0 = np.asarray([READY_Q])
    with Scene([], np.eye(4), dynamics=True) as sc:
        return rollout_dynamics(policy, q0, np.eye(4)[None], np.array([0.4]), [sc], RolloutSettings(record_every=10),
                                DynamicsSettings(control=Control(**control), seed=seed))


def test_encoder_noise_is_seeded_and_a_late_torque_is_the_previous_ticks():
    clean = _short_rollout()[1]
    a, b = _short_rollout(encoder_noise=1e-3, seed=1)[1], _short_rollout(encoder_noise=1e-3, seed=1)[1]
    c = _short_rollout(encoder_noise=1e-3, seed=2)[1]
    assert np.array_equal(a.tau_applied, b.tau_applied, equal_nan=True)  # same seed, same run
    assert not np.allclose(a.tau_applied, c.tau_applied, equal_nan=True)
    assert np.nanmax(np.abs(a.tau_applied - clean.tau_applied)) > 1e-3  # the noise reaches the torques
    late = _short_rollout(delay_ticks=1)[1]
    # with a one-tick delay the arm gets what the controller computed one tick before; recorded
    # every 10 ticks, the applied torque trails the computed one (equal only where both are flat)
    from rmpcli.robots.panda_dynamics import TORQUE_LIMIT

    assert not np.allclose(late.tau_applied[0, 1:-1], late.tau_cmd[0, 1:-1], equal_nan=True)
    assert np.allclose(clean.tau_applied[0, 1:-1], np.clip(clean.tau_cmd[0, 1:-1], -TORQUE_LIMIT, TORQUE_LIMIT),
                       equal_nan=True)
