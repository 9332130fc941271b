"""The 1 kHz torque loop of ``rmp deploy``: the controller of :mod:`rmpcli.control.torque` (the one
``simulate.mode=dynamics`` runs) with libfranka's model in place of PyBullet's, inside the safety
envelope of :mod:`rmpcli.deploy.safety`, recording every tick.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from rmpcli.control import Gains, Rates, TorqueController
from rmpcli.deploy.franka import FrankaLink, fault_message
from rmpcli.deploy.safety import Envelope, Trip
from rmpcli.engine.kinematics import fk_batch


@dataclass
class DeployRecord:
    """One deployment, tick by tick (N ticks run, C control points).

    t (N,) s since the torque loop started; q, dq (N, 7) rad, rad/s as the robot reported them;
    q_ref (N, 7) rad the controller's reference for the tick; tau_cmd (N, 7) N·m the controller's
    torque before the envelope; tau_sent (N, 7) N·m what was written (rate-limited, clipped);
    tau_measured (N, 7) N·m the robot's measured joint torque (``tau_J``); tracking (N,) rad
    max_j |q_j − q_ref,j|; period (N,) s since the last tick (1 ms on time); work (N,) s from
    reading the state to writing the torque; work_next (N,) s after the write: the policy for the
    next tick; f_ext (N,) N |O_F_ext_hat_K[:3]|; success (N,) libfranka's
    ``control_command_success_rate``; x (N, C, 3) m the control points in the object frame minus
    their goals; energy (N,) the tree's Lyapunov function; n_clipped: ticks with a clipped torque.
    stop_reason: settled | timeout | interrupted | safety | fault; message: the one line that
    says why (empty on arrival)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    tau_cmd: np.ndarray
    tau_sent: np.ndarray
    tau_measured: np.ndarray
    tracking: np.ndarray
    period: np.ndarray
    work: np.ndarray
    work_next: np.ndarray
    f_ext: np.ndarray
    success: np.ndarray
    x: np.ndarray
    energy: np.ndarray
    n_clipped: int = 0
    stop_reason: str = "timeout"
    message: str = ""
    trip: Trip | None = None
    start_move_s: float = 0.0
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class LoopSettings:
    """The settings of :func:`torque_loop`, which runs, per tick: read the state (blocks until the robot's next
    1 ms tick); forward kinematics of the control points; the envelope's checks; the stop rule (every stopping
    point within ``stop_tolerance`` of its goal and every joint slower than ``stop_speed``, then ``settle_time``
    more); the torque τ = (M(q) + diag(armature))·a + c(q, q̇) of the controller's acceleration a (the robot adds
    gravity); the envelope's rate limit; write; then, while the robot applies it, the policy for the next tick
    (the controller's ``prepare``: with ``reference=desired`` it reads only the desired state, known one tick
    ahead), so that the policy is off the read-to-write path. Every way out — arrival, ``max_duration``, Ctrl-C,
    a tripped check — ends the motion with ``motion_finished`` on a damping torque; a libfranka exception (a
    reflex, a lost connection) means the robot has stopped itself.
    """

    dt: float  # s, the robot's tick (1 ms)
    max_ticks: int
    settle_ticks: int
    learned_every: int
    kp: float  # 1/s²
    kd: float  # 1/s
    armature: np.ndarray  # (7,) kg·m²
    stop_tolerance: float  # m
    stop_speed: float  # rad/s


@dataclass(frozen=True)
class Targets:
    """What the torque loop steers and watches: the object and the control points' goals in its frame."""

    pose: np.ndarray  # (4, 4) m, T_base_object for the whole motion
    points: list[int]  # (C,) the control points' indices in the policy's chain
    goals: np.ndarray  # (C, 3) m, each control point's goal in the object frame (its leaf's goal shift)
    stop_cols: list[int]  # the columns of ``points`` that must arrive for the motion to stop


def _model_torque(M: np.ndarray, c: np.ndarray, a: np.ndarray) -> np.ndarray:
    """τ = M a + c (7,) N·m: libfranka's rigid-body model plus the armature (the robot adds gravity)."""
    return M @ a + c


def _buffers(n: int, C: int) -> dict[str, np.ndarray]:
    """The recording's arrays for ``n`` ticks and ``C`` control points (NaN until filled)."""
    rec: dict[str, np.ndarray] = {key: np.full((n, 7), np.nan) for key in ("q", "dq", "q_ref", "tau_cmd", "tau_sent",
                                                                            "tau_measured")}
    for key in ("t", "tracking", "period", "work", "work_next", "f_ext", "success", "energy"):
        rec[key] = np.full(n, np.nan)
    rec["x"] = np.full((n, C, 3), np.nan)
    return rec


def _stop_message(reason: str, trip: Trip | None, k: int, n: int, dt: float) -> str:
    if trip is not None:
        return trip.message()
    if reason == "interrupted":
        return f"interrupted (Ctrl-C or SIGTERM) at {k * dt:.3f} s"
    if reason == "timeout":
        return f"deploy.max_duration = {n * dt:g} s reached before every control point arrived"
    return ""


def _warm_controller(policy: Any, link: FrankaLink, st: LoopSettings, env: Envelope, frames: np.ndarray,
                     local: np.ndarray) -> TorqueController:
    """The loop's controller, with every compiled kernel of a tick loaded (0.1-0.5 s the first time) before
    torque control starts, so that no tick pays for it: the controller at k = 0 (every leaf), the
    control points' kinematics, the envelope's checks. The loop resets the controller at its first tick."""
    ctl = TorqueController(policy, np.zeros(7), Rates(dt=st.dt, learned_every=st.learned_every, hand_every=1),
                           Gains(kp=st.kp, kd=st.kd, torque_limit=env.tau_max), learned=policy.learned_leaves,
                           hand=[m for m in policy.leaf_names if m not in policy.learned_leaves])
    q = link.read().q
    ctl.command(0, q, np.zeros(7), q, lambda a: a)
    x = fk_batch(q[None], np.zeros((1, 7)), policy.program.chain.S, frames, local)[0][0]
    env.state(0, q, np.zeros(7), x, np.zeros(6), 0.0)
    env.torque(0, np.zeros(7), np.zeros(7), clipped=False)
    return ctl


def torque_loop(policy: Any, link: FrankaLink, targets: Targets, st: LoopSettings, env: Envelope,
                interrupted: Callable[[], bool]) -> DeployRecord:
    """Run the policy on the robot from where it stands (each tick: :class:`LoopSettings`), steering
    ``targets``; ``interrupted`` is polled once a tick (Ctrl-C, SIGTERM)."""
    pose, points, shifts, stop_cols = targets.pose, targets.points, targets.goals, targets.stop_cols
    n, rec, chain = st.max_ticks, _buffers(st.max_ticks, len(points)), policy.program.chain
    out = DeployRecord(**rec)  # type: ignore[arg-type]
    policy.set_object_pose(pose)
    R, tr = pose[:3, :3], pose[:3, 3]
    frames, local = chain.point_frame[points], np.ascontiguousarray(chain.point_local[points])
    zero, arm = np.zeros((1, 7)), np.diag(st.armature)  # arm: (7, 7) kg·m²
    ctl = _warm_controller(policy, link, st, env, frames, local)
    loop, tau_prev = link.torque_control(), np.zeros(7)
    k, settle_until, filled = 0, None, 0

    def finish(dq: np.ndarray) -> None:  # the last command: a damping torque, within the envelope's rate limit
        loop.write(env.torque(k, -st.kd * (st.armature + 0.05) * dq, tau_prev, clipped=False)[0], last=True)

    def keep(i: int, s: Any, x: np.ndarray, sent: tuple | None) -> None:  # one tick's row of the recording
        rec["t"][i], rec["q"][i], rec["dq"][i], rec["x"][i] = i * st.dt, s.q, s.dq, x
        rec["period"][i], rec["f_ext"][i] = s.period, float(np.linalg.norm(s.f_ext[:3]))
        rec["success"][i], rec["tau_measured"][i] = s.success_rate, np.asarray(s.raw.tau_J)
        if sent is not None:
            rec["q_ref"][i], rec["tau_cmd"][i], rec["tau_sent"][i], rec["work"][i] = sent
            rec["tracking"][i] = ctl.tracking

    try:
        while True:
            s = loop.read()
            w0, q, dq = time.perf_counter(), s.q, s.dq
            if k == 0:
                ctl.reset(q)  # the desired state starts where the robot is
                ctl.prepare(0)
            xb = fk_batch(q[None], zero, chain.S, frames, local)[0][0]  # (C, 3) base frame: the control points only
            x = (xb - tr) @ R - shifts  # object frame, about each goal
            i = min(k, n - 1)
            trip = env.state(k, q, dq, xb, s.f_ext, s.period)
            if settle_until is None and bool(stop_cols) and float(np.abs(dq).max()) < st.stop_speed and \
                    float(np.linalg.norm(x[stop_cols], axis=-1).max()) < st.stop_tolerance:
                settle_until = k + st.settle_ticks
            reason = ("safety" if trip is not None else "interrupted" if interrupted() else
                      "settled" if settle_until is not None and k >= settle_until else
                      "timeout" if k >= n - 1 else None)
            if reason is not None:
                out.stop_reason, out.trip, out.message = reason, trip, _stop_message(reason, trip, k, n, st.dt)
                finish(dq)
                keep(i, s, x, None)
                filled = i + 1
                break
            ref = ctl.ref_q
            tau = ctl.torque(q, dq, q, partial(_model_torque, link.mass(s) + arm, link.coriolis(s)))
            sent, trip = env.torque(k, tau, tau_prev, ctl.clipped)
            work = time.perf_counter() - w0
            loop.write(sent, last=trip is not None)
            keep(i, s, x, (ref, tau, sent, work))  # recorded after the write: off the read-to-write path
            filled, tau_prev = i + 1, sent
            out.n_clipped += int(ctl.clipped)
            if trip is not None:
                out.stop_reason, out.trip, out.message = "safety", trip, trip.message()
                break
            w1 = time.perf_counter()  # the policy for the next tick, while the robot applies this one's torque
            ctl.prepare(k + 1)
            rec["work_next"][i] = time.perf_counter() - w1
            k += 1
    except Exception as exc:  # noqa: BLE001
        if not type(exc).__module__.startswith("pylibfranka"):  # a bug here: stop the robot, then raise it
            try:
                finish(np.zeros(7))
            finally:
                raise
        # libfranka's ControlException (a reflex), NetworkException (the connection): the robot has stopped
        out.stop_reason = "fault"
        out.message = f"robot {link.ip} stopped the motion at {k * st.dt:.3f} s: {fault_message(exc)}"
    return _trimmed(out, rec, filled, policy)


def _trimmed(out: DeployRecord, rec: dict[str, np.ndarray], filled: int, policy: Any) -> DeployRecord:
    """``out`` with the recording's first ``filled`` rows, and the tree's energy along them (one batch
    after the loop, not in the tick)."""
    for key, arr in rec.items():
        setattr(out, key, arr[:filled])
    ok = np.isfinite(out.q).all(axis=1) & np.isfinite(out.dq).all(axis=1)
    if ok.any():
        out.energy[ok] = policy._energy(out.q[ok], out.dq[ok])
    return out
