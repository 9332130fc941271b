"""Torque-controlled rollouts of a compiled policy in PyBullet physics (``simulate.mode=dynamics``), through the
controller ``rmp deploy`` runs on a Franka (:mod:`rmpcli.control.torque`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from rmpcli.control import Gains, Rates, TorqueController
from rmpcli.engine.robot_rollout import RobotRollout, RolloutSettings, _event_step
from rmpcli.robots.panda_dynamics import TORQUE_LIMIT
from rmpcli.sim.dynamics_record import DynamicsRecord, Recording


def _inverse_dynamics(c: Any, robot: int, arm_pos: list[int], n_movable: int, full_q: list[float],
                      full_qd: list[float], a_cmd: np.ndarray) -> np.ndarray:
    """PyBullet's M(q)a + C(q, q̇)q̇ + g(q) (7,) N·m of the arm at the measured state, the fingers held
    (inverse dynamics takes every movable joint)."""
    full_a = [0.0] * n_movable
    for m, j in enumerate(arm_pos):
        full_a[j] = float(a_cmd[m])
    tau_full = c.calculateInverseDynamics(robot, full_q, full_qd, full_a)
    return np.array([tau_full[j] for j in arm_pos])


@dataclass(frozen=True)
class Control:
    """The knobs of the torque controller (:class:`rmpcli.control.TorqueController`, docs/control.md):
    a = q̈_p + kp·(q_r − q_m) + kd·(q̇_r − q̇), τ = M(q)a + C(q, q̇)q̇ + g(q), clipped to ``torque_limit``.
    ``reference`` (``simulate.reference``) picks what the controller tracks: desired, integrated or anchored
    (compared in docs/control.md)."""

    kp: float = 900.0  # 1/s²: joint PD stiffness (an acceleration per rad of tracking error)
    kd: float = 60.0  # 1/s: joint PD damping (an acceleration per rad/s of tracking error)
    delay_ticks: int = 0  # control ticks (0 or 1): with 1 the joints get the torque computed one tick before
    encoder_noise: float = 0.0  # rad: σ of the Gaussian noise on the joint positions the controller measures
    torque_limit: np.ndarray = field(default_factory=lambda: TORQUE_LIMIT)  # (7,) N·m: the clip of each |τ_j|
    reference: str = "desired"  # no unit: what the PD tracks, desired, integrated or anchored


@dataclass(frozen=True)
class DynamicsSettings:
    """What the torque-controlled rollouts take beyond :class:`RolloutSettings`: the controller, the
    external pushes, the articulations' start, the noise seed and the settling after convergence."""

    control: Control = field(default_factory=Control)  # the controller's gains, delay, noise, limit, reference
    pushes: Sequence[Sequence[tuple[float, float, np.ndarray]]] = ()  # per rollout (start s, duration s, force (3,) N)
    openings: Mapping[str, float] = field(default_factory=dict)  # m: each articulation's initial opening (0 closed)
    seed: int = 0  # no unit: rollout r's encoder noise is drawn from default_rng([seed, r])
    settle_time: float = 1.0  # s: how long a converged rollout runs on under control before it stops as settled


@dataclass
class _World:
    """One rollout's physics world as the control ticks use it: the scene ``sc``, its PyBullet client
    ``c`` and module ``pb``, the robot's body id, the arm's 7 joint ids, the movable joints (arm and
    fingers: inverse dynamics takes them all), the arm's positions among those, and the hand's link
    (where pushes act)."""

    sc: Any
    c: Any
    pb: Any
    robot: int
    arm: list[int]
    movable: list[int]
    arm_pos: list[int]
    hand_link: int

    @classmethod
    def of(cls, sc: Any) -> _World:
        """The joints and links of the robot in the dynamics scene ``sc``."""
        c, pb, robot = sc.client, sc._pb, sc.robot
        all_joints = list(range(c.getNumJoints(robot)))
        movable = [j for j in all_joints if c.getJointInfo(robot, j)[2] != pb.JOINT_FIXED]
        hand_link = next(j for j in all_joints if c.getJointInfo(robot, j)[12].decode() == "panda_hand")
        return cls(sc, c, pb, robot, sc.arm_joints, movable, [movable.index(j) for j in sc.arm_joints], hand_link)

    def read(self) -> tuple[list[float], list[float], np.ndarray, np.ndarray]:
        """The measured joint state: positions (rad) and velocities (rad/s) of every movable joint,
        then the arm's q, q̇ (7,)."""
        states = self.c.getJointStates(self.robot, self.movable)
        full_q, full_qd = [s_[0] for s_ in states], [s_[1] for s_ in states]
        return full_q, full_qd, np.array([full_q[j] for j in self.arm_pos]), np.array([full_qd[j] for j in
                                                                                      self.arm_pos])


@dataclass
class _RolloutState:
    """What changes while rollout ``r`` runs: the object's ``pose`` (4, 4) in the base frame (events
    move it), the controller, the encoder-noise generator, the obstacles added so far, each event's
    tick and whether it fired, the pushes as (first tick, end tick, force (3,) N), ``steps`` the
    ticks of its horizon, the tracking error (rad) of every control tick, the tick where the
    settling ends (None before convergence) and the last clearance (m) of each obstacle."""

    r: int
    world: _World
    pose: np.ndarray
    ctl: TorqueController
    rng: np.random.Generator
    active: set[str]
    ev_steps: list[int]
    fired: list[bool]
    push_ticks: list[tuple[int, int, np.ndarray]]
    steps: int
    last_clear: np.ndarray
    errs: list[float] = field(default_factory=list)
    settle_until: int | None = None


class _DynamicsRun:
    """The torque-controlled rollouts of :func:`rollout_dynamics`, one after another, each in its own physics
    world: what they share (the policy, the settings and their plan, the recording) and the steps of one tick.

    Every control tick of ``dt`` (s, default 1 ms = 1 kHz): read the arm's joint state (q, q̇) from
    the simulator (with ``encoder_noise`` σ rad the controller sees q + N(0, σ²), seeded per rollout);
    the controller of :mod:`rmpcli.control.torque` (the one ``rmp deploy`` runs on a Franka) turns the
    policy into a torque through PyBullet's inverse dynamics of the same model; external pushes on the
    hand (``simulate.pushes``) and the articulations' joint damping are applied; the physics steps once
    (gravity on, the robot's identified masses, contacts, joint limits of the drawer). Everything else is
    as in the kinematic mode (:mod:`rmpcli.engine.robot_rollout`): scene checks, guards, convergence,
    events, recording."""

    def __init__(self, policy: Any, q0: np.ndarray, poses: np.ndarray, horizon: np.ndarray, scenes: Sequence[Any],
                 settings: RolloutSettings, dynamics: DynamicsSettings,
                 progress: Callable[[int], None] | None) -> None:
        self.policy, self.prog, self.q0, self.poses, self.scenes = policy, policy.program, q0, poses, scenes
        self.R, self.st, self.dyn, self.dt, self.progress = q0.shape[0], settings, dynamics, settings.dt, progress
        (self.names, self.idx_pts, self.stop_cols, self.shifts, self.learned, self.pending,
         self.hand_mask) = settings.plan(policy)
        self.events, self.obstacle_names = list(settings.events), list(settings.obstacle_names)
        model = policy.model
        self.lower, self.upper, self.vmax = model.lower, model.upper, model.velocity_limit
        self.limit = np.asarray(dynamics.control.torque_limit, dtype=np.float64)
        self.n_settle = int(round(dynamics.settle_time / self.dt))
        n_steps = int(np.ceil(float(np.max(horizon)) / self.dt)) + self.n_settle
        self.n_rec = n_steps // settings.record_every + 1
        self.horizon = horizon
        self.arts = [a.name for a in (scenes[0].articulations if len(scenes) else [])]
        bodies = [o.name for o in scenes[0].objects] if len(scenes) else []
        self.rec = Recording(self.R, self.n_rec, len(self.names), len(self.obstacle_names), self.arts, bodies,
                              horizon)
        self.done_ticks = 0  # control ticks over all rollouts so far

    def rollout(self, r: int) -> None:
        """Run rollout ``r`` to its stop and record it."""
        s = self._start(r)
        for k in range(s.steps + self.n_settle + 1):
            if self._tick(s, k):
                break
        self._finish(s)

    def results(self) -> tuple[RobotRollout, DynamicsRecord]:
        """What :func:`rollout_dynamics` returns, once every rollout ran."""
        return self.rec.results(np.arange(self.n_rec) * self.st.record_every * self.dt, self.poses)

    def _start(self, r: int) -> _RolloutState:
        """Set up rollout ``r``'s world: the objects at their pose, the articulations at their opening,
        the obstacles that appear later out of the world, the arm at rest at ``q0[r]``; its controller,
        events and pushes."""
        sc, dt, st, cfg = self.scenes[r], self.dt, self.st, self.dyn.control
        world = _World.of(sc)
        rng = np.random.default_rng([self.dyn.seed, r])
        pose = self.poses[r]
        self.policy._place(pose[None])
        sc.place_objects(pose)
        for name, value in self.dyn.openings.items():
            sc.set_joint_position(name, value)
        active: set[str] = set()
        for name in self.pending:  # an obstacle that appears later is out of the world until then
            sc.client.resetBasePositionAndOrientation(sc.bodies[name], [0.0, 0.0, -50.0], [0, 0, 0, 1])
        for j, v in zip(world.arm, self.q0[r], strict=True):
            world.c.resetJointState(world.robot, j, float(v), 0.0)
        ctl = TorqueController(self.policy, self.q0[r],
                               Rates(dt=dt, learned_every=st.learned_every, hand_every=st.hand_every),
                               Gains(kp=cfg.kp, kd=cfg.kd, reference=cfg.reference, delay_ticks=cfg.delay_ticks,
                                     torque_limit=self.limit), learned=self.learned, hand=[])
        ctl.set_hand_leaves(self.hand_mask(active))
        ev_steps = [_event_step(float(np.broadcast_to(ev.at, (self.R,))[r]), dt) for ev in self.events]
        mine = self.dyn.pushes[r] if self.dyn.pushes else []
        push_ticks = [(int(round(t0 / dt)), int(round((t0 + d) / dt)), f) for t0, d, f in mine]
        for t0, d, f in mine:
            self.rec.pushes.append((r, t0, d, f))
        return _RolloutState(r, world, pose, ctl, rng, active, ev_steps, [False] * len(self.events), push_ticks,
                             int(np.ceil(float(self.horizon[r]) / dt)), np.full(len(self.obstacle_names), np.nan))

    def _tick(self, s: _RolloutState, k: int) -> bool:
        """Control tick ``k`` of rollout ``s``: events, measurement, guards, checks and recording; then,
        unless the rollout stops here (True), the torque and one physics step."""
        t = k * self.dt
        self._fire_events(s, k)
        full_q, full_qd, q, qd = s.world.read()
        why = self._guards(s.r, q, qd)
        checking, recording = k % self.st.check_every == 0, k % self.st.record_every == 0
        x = self.prog.chain.forward(q[None])[0][0, self.idx_pts]  # (C, 3) base frame
        pts = (x - s.pose[:3, 3]) @ s.pose[:3, :3] - self.shifts  # (C, 3) object frame, about each goal
        if checking and why is None:
            why = self._checks(s, t, qd, pts)
        if recording or why is not None:
            i = k // self.st.record_every if recording else min(k // self.st.record_every + 1, self.n_rec - 1)
            sc = s.world.sc
            self.rec.sample(s, i, q, qd, pts, float(self.policy._energy(q, qd)[0]),
                            {a: sc.joint_position(a)[0] for a in self.arts})
        if why == "settled":  # run on under control so that what was pushed comes to rest
            s.settle_until = k + self.n_settle if s.settle_until is None else s.settle_until
            why = None
        if s.settle_until is not None and k >= s.settle_until and why is None:
            why = "settled"
        if why is not None or (s.settle_until is None and k >= s.steps):
            self.rec.reasons[s.r] = why or "timeout"
            self.rec.stop_time[s.r] = t
            return True
        self._control(s, k, q, qd, full_q, full_qd)
        return False

    def _fire_events(self, s: _RolloutState, k: int) -> None:
        """Fire the events due by tick ``k``: move the object (scene and policy), or add an obstacle
        (back in the world, its hand-designed leaves on)."""
        sc = s.world.sc
        for ei, ev in enumerate(self.events):
            if s.fired[ei] or s.ev_steps[ei] > k:
                continue
            s.fired[ei] = True
            if ev.kind == "move_object" and ev.T is not None:
                s.pose = (ev.T[s.r] if ev.T.ndim == 3 else ev.T) @ s.pose
                self.poses[s.r] = s.pose
                sc.place_objects(s.pose)
                self.policy._place(s.pose[None])
            else:
                s.active.add(str(ev.obstacle))
                s.ctl.set_hand_leaves(self.hand_mask(s.active))
                sc.place_objects(s.pose)  # puts the obstacle back where it belongs

    def _guards(self, r: int, q: np.ndarray, qd: np.ndarray) -> str | None:
        """Track rollout ``r``'s joint-limit margin (rad) and speed ratio; the stop reason of a
        non-finite state, a joint past its limit or faster than its velocity limit, else None."""
        margin = float(np.minimum(q - self.lower, self.upper - q).min())
        self.rec.min_margin[r] = min(self.rec.min_margin[r], margin)
        self.rec.max_ratio[r] = max(self.rec.max_ratio[r], float(np.max(np.abs(qd) / self.vmax)))
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            return "diverged"
        if margin < 0:
            return "limit"
        if (np.abs(qd) > self.vmax).any():
            return "velocity"
        return None

    def _checks(self, s: _RolloutState, t: float, qd: np.ndarray, pts: np.ndarray) -> str | None:
        """The scene checks at time ``t`` s (as the kinematic mode): each present body's distance
        (the obstacles' clearance kept, contacts recorded); ``collision`` on touching a non-target,
        ``settled`` once the stop points are within tolerance of their goals and the joints slow, else
        None."""
        st, sc = self.st, s.world.sc
        why: str | None = None
        for o in sc.objects:
            if o.name in self.pending and o.name not in s.active:
                continue
            dist = sc.distance(o.name, st.max_clearance if o.role == "obstacle" else 0.05)
            if o.role == "obstacle":
                s.last_clear[self.obstacle_names.index(o.name)] = dist
            if dist <= st.contact_distance:
                self.rec.contacts.append((s.r, t, o.name, float(dist)))
                if o.role != "target":
                    why = "collision"
        if why is None and self.stop_cols and np.linalg.norm(pts[self.stop_cols], axis=-1).max() < st.stop_tolerance \
                and np.abs(qd).max() < st.stop_speed:
            why = "settled"
        return why

    def _control(self, s: _RolloutState, k: int, q: np.ndarray, qd: np.ndarray, full_q: list[float],
                 full_qd: list[float]) -> None:
        """The torque of tick ``k`` from the (noisy) measurement, the pushes due, the joint damping and
        one physics step; then the peak contact forces and the progress."""
        w, r, noise = s.world, s.r, self.dyn.control.encoder_noise
        qm = q + (s.rng.normal(0.0, noise, 7) if noise > 0 else 0.0)
        out_tau = s.ctl.command(k, q, qd, qm, partial(_inverse_dynamics, w.c, w.robot, w.arm_pos, len(w.movable),
                                                      full_q, full_qd))
        s.errs.append(s.ctl.tracking)
        self.rec.n_clipped[r] += int(s.ctl.clipped)
        w.c.setJointMotorControlArray(w.robot, w.arm, w.pb.TORQUE_CONTROL, forces=out_tau.tolist())
        for k0, k1, f in s.push_ticks:
            if k0 <= k < k1:
                at = w.c.getLinkState(w.robot, w.hand_link)[0]
                w.c.applyExternalForce(w.robot, w.hand_link, f.tolist(), at, w.pb.WORLD_FRAME)
        w.sc.apply_joint_damping()
        w.c.stepSimulation()
        self.rec.n_ticks[r] += 1
        per_body: dict[str, float] = {}
        for cp in w.c.getContactPoints(bodyA=w.robot):
            name = w.sc.body_name(cp[2], cp[4])
            if name is not None:
                per_body[name] = per_body.get(name, 0.0) + float(cp[9])
        for name, f_n in per_body.items():
            self.rec.peak[name][r] = max(self.rec.peak[name][r], f_n)
        self.done_ticks += 1
        if self.progress is not None and k % 200 == 0:
            self.progress(self.done_ticks)

    def _finish(self, s: _RolloutState) -> None:
        """The final record of rollout ``s``: the articulations' positions at the stop and the
        percentiles of the tracking error."""
        for a in self.arts:
            self.rec.objects_q_final[a][s.r] = s.world.sc.joint_position(a)[0]
        if s.errs:
            self.rec.p50[s.r], self.rec.p99[s.r] = np.percentile(s.errs, 50), np.percentile(s.errs, 99)
        if self.progress is not None:
            self.progress(self.done_ticks)


def rollout_dynamics(
    policy: Any,
    q0: np.ndarray,
    poses: np.ndarray,
    horizon: np.ndarray,
    scenes: Sequence[Any],
    settings: RolloutSettings = RolloutSettings(),  # noqa: B008  (frozen)
    dynamics: DynamicsSettings = DynamicsSettings(),  # noqa: B008  (frozen)
    *,
    progress: Callable[[int], None] | None = None,
) -> tuple[RobotRollout, DynamicsRecord]:
    """Roll out ``policy`` under torque control from rest at ``q0`` (R, 7) rad, object poses ``poses``
    (R, 4, 4) in the base frame, for ``horizon`` (R,) s, rollout r in ``scenes[r]`` (a dynamics
    :class:`rmpcli.sim.scene.Scene`), with the rates, checks, events, recorded points and stop rule of
    ``settings`` (:class:`rmpcli.engine.robot_rollout.RolloutSettings`; ``dt`` is the control tick)
    and the controller, pushes, openings, seed and settling of ``dynamics``. ``progress(k)`` gets the
    cumulative number of control ticks over all rollouts. A rollout that converges runs on for
    ``dynamics.settle_time`` s under control (a pushed drawer comes to rest) and then stops as
    ``settled``; its stop time is the end of the settling."""
    run = _DynamicsRun(policy, q0, np.array(poses, dtype=np.float64, copy=True), horizon, scenes, settings, dynamics,
                       progress)
    for r in range(q0.shape[0]):
        run.rollout(r)
    return run.results()
