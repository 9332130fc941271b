"""Torque-controlled rollouts of a compiled policy in PyBullet physics (``simulate.mode=dynamics``).

Every control tick of ``dt`` (s, default 1 ms = 1 kHz): read the arm's joint state (q, q̇) from
the simulator (with ``encoder_noise`` σ rad the controller sees q + N(0, σ²), seeded per rollout);
the controller of :mod:`rmpcli.control.torque` (the one ``rmp deploy`` runs on a Franka) turns the
policy into a torque through PyBullet's inverse dynamics of the same model; external pushes on the
hand (``simulate.pushes``) and the articulations' joint damping are applied; the physics steps once
(gravity on, the robot's identified masses, contacts, joint limits of the drawer).

``simulate.reference`` picks what the controller tracks (desired, integrated, anchored; measured
in docs/control.md).

Everything else is as in the kinematic mode (:mod:`rmpcli.sim.robot`): scene checks, guards,
convergence, events, recording. Rollouts run one after another, each in its own physics world.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from rmpcli.control import TorqueController
from rmpcli.errors import ConfigError
from rmpcli.inputs import mapping_with, number
from rmpcli.robots.panda_dynamics import TORQUE_LIMIT
from rmpcli.sim.robot import RobotRollout, RolloutSettings, _event_step


def _inverse_dynamics(c: Any, robot: int, arm_pos: list[int], n_movable: int, full_q: list[float],
                      full_qd: list[float], a_cmd: np.ndarray) -> np.ndarray:
    """PyBullet's M(q)a + C(q, q̇)q̇ + g(q) (7,) N·m of the arm at the measured state, the fingers held
    (inverse dynamics takes every movable joint)."""
    full_a = [0.0] * n_movable
    for m, j in enumerate(arm_pos):
        full_a[j] = float(a_cmd[m])
    tau_full = c.calculateInverseDynamics(robot, full_q, full_qd, full_a)
    return np.array([tau_full[j] for j in arm_pos])


PUSH_FIELDS = ("at", "at_fraction", "force", "duration", "direction")


@dataclass
class Push:
    """An external force on the hand: ``force`` N for ``duration`` s from ``at`` (s) or
    ``at_fraction`` (of the rollout's demo duration; ``"random"``: seeded, uniform in [0.1, 0.7]);
    ``direction`` (3,) base frame or ``"random"`` (seeded, uniform on the sphere)."""

    force: float
    duration: float
    at: float | None = None
    at_fraction: float | str | None = None
    direction: np.ndarray | str = "random"


def parse_pushes(spec: Sequence | None) -> list[Push]:
    """Validate ``simulate.pushes``; ConfigError (one line) naming the push and field otherwise."""
    out = []
    for i, p in enumerate(spec or []):
        key = f"simulate.pushes[{i}]"
        p = mapping_with(p, key, PUSH_FIELDS)
        if (p.get("at") is None) == (p.get("at_fraction") is None):
            raise ConfigError(f"{key}: give exactly one of at (s) or at_fraction (of the demo's duration, or random)")
        vals = {k: number(p, k, key, unit, strict=True) for k, unit in (("force", "N"), ("duration", "s"))}
        frac = p.get("at_fraction")
        if frac is not None and frac != "random":
            try:
                frac = float(frac)
            except (TypeError, ValueError):
                raise ConfigError(f"{key}.at_fraction = {frac!r} must be a number or random") from None
        d = p.get("direction", "random")
        if d != "random":
            try:
                d = np.asarray([float(v) for v in d], dtype=np.float64)
            except (TypeError, ValueError):
                d = np.zeros(0)
            if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-12:
                raise ConfigError(f"{key}.direction = {p.get('direction')!r} must be random or 3 numbers, not all 0")
            d = d / np.linalg.norm(d)
        out.append(Push(vals["force"], vals["duration"], None if p.get("at") is None else float(p["at"]), frac, d))
    return out


def push_schedule(pushes: Sequence[Push], durations: np.ndarray, seed: int) -> list[list[tuple[float, float,
                                                                                                np.ndarray]]]:
    """Per rollout, the pushes as (start s, duration s, force vector (3,) N, base frame); the random
    times and directions are drawn from ``seed`` (the same seed gives the same pushes)."""
    rng = np.random.default_rng(seed + 7919)
    out = []
    for dur in np.asarray(durations, dtype=np.float64):
        mine = []
        for p in pushes:
            if p.at is not None:
                t0 = p.at
            elif p.at_fraction == "random":
                t0 = float(rng.uniform(0.1, 0.7)) * dur
            else:
                t0 = float(p.at_fraction) * dur  # type: ignore[arg-type]
            if isinstance(p.direction, str):
                v = rng.normal(size=3)
                v /= np.linalg.norm(v)
            else:
                v = np.asarray(p.direction)
            mine.append((float(t0), p.duration, p.force * v))
        out.append(mine)
    return out


@dataclass
class DynamicsRecord:
    """What the dynamics mode adds to a rollout (R rollouts, S samples, NaN after a stop).

    q_des (R, S, 7) rad: the controller's desired joints; tau_cmd (R, S, 7) N·m: the computed
    torque before clipping; tau_applied (R, S, 7) N·m: what reached the joints (clipped, delayed);
    tracking_error (R, S) rad: max_j |q_j − q_des_j|; tracking_p50 / tracking_p99 (R,) rad of that
    error over every control tick; n_clipped (R,): control ticks with a clipped joint; n_ticks (R,);
    peak_force {body: (R,)} N: the largest total normal contact force between the robot and that body
    in one tick; objects_q {articulation: (R, S)} m: its joint position (0 = closed);
    objects_q_final {articulation: (R,)} m at the stop; pushes: (rollout, start s, duration s,
    force (3,) N) of every push applied."""

    q_des: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    tracking_error: np.ndarray
    tracking_p50: np.ndarray
    tracking_p99: np.ndarray
    n_clipped: np.ndarray
    n_ticks: np.ndarray
    peak_force: dict[str, np.ndarray]
    objects_q: dict[str, np.ndarray]
    objects_q_final: dict[str, np.ndarray]
    pushes: list[tuple[int, float, float, np.ndarray]] = field(default_factory=list)


def rollout_dynamics(
    policy: Any,
    q0: np.ndarray,
    poses: np.ndarray,
    horizon: np.ndarray,
    scenes: Sequence[Any],
    settings: RolloutSettings = RolloutSettings(),  # noqa: B008  (frozen)
    *,
    kp: float = 900.0,
    kd: float = 60.0,
    delay_ticks: int = 0,
    encoder_noise: float = 0.0,
    torque_limit: np.ndarray = TORQUE_LIMIT,
    pushes: Sequence[Sequence[tuple[float, float, np.ndarray]]] = (),
    openings: Mapping[str, float] | None = None,
    seed: int = 0,
    settle_time: float = 1.0,
    reference: str = "desired",
    progress: Callable[[int], None] | None = None,
) -> tuple[RobotRollout, DynamicsRecord]:
    """Roll out ``policy`` under torque control from rest at ``q0`` (R, 7) rad, rollout r in
    ``scenes[r]`` (a dynamics :class:`rmpcli.sim.scene.Scene`), with the rates, checks, events,
    recorded points and stop rule of ``settings`` (:class:`rmpcli.sim.robot.RolloutSettings`; ``dt``
    is the control tick). ``openings``: each articulation's initial opening (m); ``progress(k)``
    gets the cumulative number of control ticks over all rollouts. A rollout that converges runs on
    for ``settle_time`` s under control (a pushed drawer comes to rest) and then stops as
    ``settled``; its stop time is the end of the settling."""
    model, prog = policy.model, policy.program
    R = q0.shape[0]
    poses = np.array(poses, dtype=np.float64, copy=True)
    st, dt, record_every, check_every = settings, settings.dt, settings.record_every, settings.check_every
    names, idx_pts, stop_cols, shifts, learned, pending, hand_mask = settings.plan(policy)
    events, obstacle_names = list(st.events), list(st.obstacle_names)
    lower, upper, vmax = model.lower, model.upper, model.velocity_limit
    limit = np.asarray(torque_limit, dtype=np.float64)

    n_settle = int(round(settle_time / dt))
    n_steps = int(np.ceil(float(np.max(horizon)) / dt)) + n_settle
    n_rec = n_steps // record_every + 1
    nan = np.nan
    rec_q, rec_qd = np.full((R, n_rec, 7), nan), np.full((R, n_rec, 7), nan)
    rec_qdes, rec_tc, rec_ta = (np.full((R, n_rec, 7), nan) for _ in range(3))
    rec_track = np.full((R, n_rec), nan)
    rec_pts = np.full((R, n_rec, len(names), 3), nan)
    rec_e = np.full((R, n_rec), nan)
    n_obs = len(obstacle_names)
    rec_clear = np.full((R, n_rec, n_obs), nan)
    arts = [a.name for a in (scenes[0].articulations if len(scenes) else [])]
    rec_obj = {a: np.full((R, n_rec), nan) for a in arts}
    obj_final = {a: np.full(R, nan) for a in arts}
    body_names = [o.name for o in scenes[0].objects] if len(scenes) else []
    peak = {b: np.zeros(R) for b in body_names}
    reasons = ["timeout"] * R
    stop_time = np.asarray(horizon, dtype=np.float64).copy()
    min_margin = np.full(R, np.inf)
    max_ratio = np.zeros(R)
    contacts: list[tuple[int, float, str, float]] = []
    p50, p99 = np.zeros(R), np.zeros(R)
    n_clipped, n_ticks = np.zeros(R, dtype=np.int64), np.zeros(R, dtype=np.int64)
    applied_pushes: list[tuple[int, float, float, np.ndarray]] = []
    done_ticks = 0

    for r in range(R):
        sc = scenes[r]
        c, pb, robot = sc.client, sc._pb, sc.robot
        arm = sc.arm_joints
        all_joints = list(range(c.getNumJoints(robot)))
        movable = [j for j in all_joints if c.getJointInfo(robot, j)[2] != pb.JOINT_FIXED]
        arm_pos = [movable.index(j) for j in arm]
        hand_link = next(j for j in all_joints if c.getJointInfo(robot, j)[12].decode() == "panda_hand")
        rng = np.random.default_rng([seed, r])
        pose = poses[r]
        policy._place(pose[None])
        sc.place_objects(pose)
        for name, value in (openings or {}).items():
            sc.set_joint_position(name, value)
        active: set[str] = set()
        for name in pending:  # an obstacle that appears later is out of the world until then
            sc.client.resetBasePositionAndOrientation(sc.bodies[name], [0.0, 0.0, -50.0], [0, 0, 0, 1])
        for j, v in zip(arm, q0[r], strict=True):
            c.resetJointState(robot, j, float(v), 0.0)
        ctl = TorqueController(policy, q0[r], dt=dt, learned_every=st.learned_every, hand_every=st.hand_every,
                               learned=learned, hand=[], kp=kp, kd=kd, reference=reference,
                               delay_ticks=delay_ticks, torque_limit=limit)
        ctl.set_hand_leaves(hand_mask(active))
        ev_steps = [_event_step(float(np.broadcast_to(ev.at, (R,))[r]), dt) for ev in events]
        fired = [False] * len(events)
        my_pushes = [(int(round(t0 / dt)), int(round((t0 + d) / dt)), f) for t0, d, f in (pushes[r] if pushes else [])]
        for t0, d, f in pushes[r] if pushes else []:
            applied_pushes.append((r, t0, d, f))
        errs = []
        settle_until: int | None = None
        last_clear = np.full(n_obs, nan)
        steps_r = int(np.ceil(float(horizon[r]) / dt))
        for k in range(steps_r + n_settle + 1):
            t = k * dt
            for ei, ev in enumerate(events):
                if fired[ei] or ev_steps[ei] > k:
                    continue
                fired[ei] = True
                if ev.kind == "move_object" and ev.T is not None:
                    pose = (ev.T[r] if ev.T.ndim == 3 else ev.T) @ pose
                    poses[r] = pose
                    sc.place_objects(pose)
                    policy._place(pose[None])
                else:
                    active.add(str(ev.obstacle))
                    ctl.set_hand_leaves(hand_mask(active))
                    sc.place_objects(pose)  # puts the obstacle back where it belongs
            states = c.getJointStates(robot, movable)  # arm and fingers: inverse dynamics needs them all
            full_q, full_qd = [s_[0] for s_ in states], [s_[1] for s_ in states]
            q = np.array([full_q[j] for j in arm_pos])
            qd = np.array([full_qd[j] for j in arm_pos])
            # -- guards --------------------------------------------------------------------
            margin = float(np.minimum(q - lower, upper - q).min())
            min_margin[r] = min(min_margin[r], margin)
            max_ratio[r] = max(max_ratio[r], float(np.max(np.abs(qd) / vmax)))
            why: str | None = None
            if not (np.isfinite(q).all() and np.isfinite(qd).all()):
                why = "diverged"
            elif margin < 0:
                why = "limit"
            elif (np.abs(qd) > vmax).any():
                why = "velocity"
            # -- checks and recording (as the kinematic mode) -------------------------------
            checking, recording = k % check_every == 0, k % record_every == 0
            x = prog.chain.forward(q[None])[0][0, idx_pts]  # (C, 3) base frame
            pts = (x - pose[:3, 3]) @ pose[:3, :3] - shifts  # (C, 3) object frame, about each goal
            if checking and why is None:
                for o in sc.objects:
                    if o.name in pending and o.name not in active:
                        continue
                    dist = sc.distance(o.name, st.max_clearance if o.role == "obstacle" else 0.05)
                    if o.role == "obstacle":
                        last_clear[obstacle_names.index(o.name)] = dist
                    if dist <= st.contact_distance:
                        contacts.append((r, t, o.name, float(dist)))
                        if o.role != "target":
                            why = "collision"
                if why is None and stop_cols and np.linalg.norm(pts[stop_cols], axis=-1).max() < st.stop_tolerance \
                        and np.abs(qd).max() < st.stop_speed:
                    why = "settled"
            if recording or why is not None:
                i = k // record_every if recording else min(k // record_every + 1, n_rec - 1)
                rec_q[r, i], rec_qd[r, i], rec_qdes[r, i] = q, qd, ctl.ref_q
                rec_tc[r, i], rec_ta[r, i] = ctl.tau_cmd, ctl.tau_out
                rec_track[r, i] = float(np.abs(q - ctl.ref_q).max())
                rec_pts[r, i] = pts
                rec_e[r, i] = float(policy._energy(q, qd)[0])
                rec_clear[r, i] = last_clear
                for a in arts:
                    rec_obj[a][r, i] = sc.joint_position(a)[0]
            if why == "settled":  # run on under control so that what was pushed comes to rest
                settle_until = k + n_settle if settle_until is None else settle_until
                why = None
            if settle_until is not None and k >= settle_until and why is None:
                why = "settled"
            if why is not None or (settle_until is None and k >= steps_r):
                reasons[r] = why or "timeout"
                stop_time[r] = t
                break
            # -- control ---------------------------------------------------------------------
            qm = q + (rng.normal(0.0, encoder_noise, 7) if encoder_noise > 0 else 0.0)

            out_tau = ctl.command(k, q, qd, qm, partial(_inverse_dynamics, c, robot, arm_pos, len(movable), full_q,
                                                          full_qd))
            errs.append(ctl.tracking)
            n_clipped[r] += int(ctl.clipped)
            c.setJointMotorControlArray(robot, arm, pb.TORQUE_CONTROL, forces=out_tau.tolist())
            for k0, k1, f in my_pushes:
                if k0 <= k < k1:
                    at = c.getLinkState(robot, hand_link)[0]
                    c.applyExternalForce(robot, hand_link, f.tolist(), at, pb.WORLD_FRAME)
            sc.apply_joint_damping()
            c.stepSimulation()
            n_ticks[r] += 1
            per_body: dict[str, float] = {}
            for cp in c.getContactPoints(bodyA=robot):
                name = sc.body_name(cp[2], cp[4])
                if name is not None:
                    per_body[name] = per_body.get(name, 0.0) + float(cp[9])
            for name, f_n in per_body.items():
                peak[name][r] = max(peak[name][r], f_n)
            done_ticks += 1
            if progress is not None and k % 200 == 0:
                progress(done_ticks)
        for a in arts:
            obj_final[a][r] = sc.joint_position(a)[0]
        if errs:
            p50[r], p99[r] = np.percentile(errs, 50), np.percentile(errs, 99)
        if progress is not None:
            progress(done_ticks)
    ro = RobotRollout(t=np.arange(n_rec) * record_every * dt, q=rec_q, qd=rec_qd, points=rec_pts, energy=rec_e,
                      clearance=rec_clear, object_pose=poses, stop_reason=reasons, stop_time=stop_time,
                      min_margin=min_margin, max_speed_ratio=max_ratio, contacts=contacts)
    rec = DynamicsRecord(q_des=rec_qdes, tau_cmd=rec_tc, tau_applied=rec_ta, tracking_error=rec_track,
                         tracking_p50=p50, tracking_p99=p99, n_clipped=n_clipped, n_ticks=n_ticks, peak_force=peak,
                         objects_q=rec_obj, objects_q_final=obj_final, pushes=applied_pushes)
    return ro, rec
