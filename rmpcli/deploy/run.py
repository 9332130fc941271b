"""``rmp deploy`` from the policy to the recording: checks before any motion, the move to the start,
the torque loop, and the recording in the rollouts layout (one rollout; ``docs/artifacts.md``)."""

from __future__ import annotations

import logging
import signal
from types import FrameType
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError, RmpError

log = logging.getLogger("rmpcli")

#: the arm each client library serves (libfranka ≥ 0.10: the FR3 only)
SERVED = "fr3"


def _start(cfg: Any, start_q: np.ndarray) -> tuple[np.ndarray, int]:
    """deploy.start (demo:K or 7 joints; ``current`` is the caller's) as joints (7,) rad and the demo
    it names (-1: none)."""
    s = cfg.deploy.start
    if isinstance(s, str) and s.startswith("demo:"):
        try:
            k = int(s[5:])
        except ValueError:
            k = -1
        if not 0 <= k < len(start_q):
            raise ConfigError(f"deploy.start = {s!r}: the policy holds demos 0..{len(start_q) - 1}; use demo:K, "
                              "current or 7 joint angles (rad)")
        return np.asarray(start_q[k], dtype=np.float64), k
    try:
        q = np.asarray([float(v) for v in s], dtype=np.float64)
    except (TypeError, ValueError):
        q = np.zeros(0)
    if q.shape != (7,) or not np.isfinite(q).all():
        raise ConfigError(f"deploy.start = {s!r}: use demo:K, current or 7 finite joint angles (rad)")
    return q, -1


def _pose(cfg: Any, art: Any, demo: int) -> np.ndarray:
    p = cfg.deploy.object_pose
    if p == "start" or p == "default":
        if p == "start" and demo >= 0:
            return np.asarray(art.data["object_poses"][demo], dtype=np.float64)
        return np.asarray(art.data["default_object_pose"], dtype=np.float64)
    T = np.asarray(p, dtype=np.float64) if not isinstance(p, str) else np.zeros(0)
    if T.shape != (4, 4) or not np.isfinite(T).all() or not np.allclose(T[3], [0, 0, 0, 1]) or \
            not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
        raise ConfigError(f"deploy.object_pose = {p!r}: use start, default or a 4x4 rigid transform "
                          "T_base_object (m)")
    return T


def check_start(env: Any, q: np.ndarray, what: str) -> None:
    """Refuse a configuration outside the policy's joint limits (less the envelope's margin)."""
    bad = env.inside_limits(q)
    if bad is not None:
        j, v = bad
        raise ConfigError(f"{what}: q{j + 1} = {v:.4f} rad is outside the limits [{env.lower[j]:.4f}, "
                          f"{env.upper[j]:.4f}] rad of the policy's robot less deploy.safety.joint_margin = "
                          f"{env.margin:g} rad; nothing moved")


def deploy(cfg: Any, art: Any, tsrc: Any) -> tuple[dict, dict, str | None]:
    """Run the policy of ``art`` (policy.h5 at ``tsrc``) on the robot at ``deploy.robot_ip``; returns
    the recording (data, attrs) and the one-line reason it failed (None: arrived)."""
    from rmpcli.deploy.franka import FrankaLink
    from rmpcli.deploy.loop import LoopSettings, Targets, torque_loop
    from rmpcli.deploy.record import DeployStart, recording
    from rmpcli.deploy.safety import Envelope
    from rmpcli.policy import load_policy

    d = cfg.deploy
    policy = load_policy(tsrc)
    model = policy.model
    if policy.robot != SERVED:
        raise ConfigError(f"{tsrc} was built for robot={policy.robot}; libfranka ≥ 0.10 drives an FR3: rebuild it "
                          "with `rmp build-tree robot=fr3 --force` (a Panda needs libfranka 0.9.2: not supported)")
    if d.realtime not in ("ignore", "enforce"):
        raise ConfigError(f"deploy.realtime = {d.realtime!r}: use ignore or enforce")
    for key in ("start_speed", "max_duration", "stop_tolerance", "stop_speed", "learned_rate", "kp", "kd"):
        v = float(d[key])
        if not (np.isfinite(v) and v > 0):
            raise ConfigError(f"deploy.{key} = {d[key]!r} must be a number > 0")
    arm = np.asarray(d.armature, dtype=np.float64)
    if arm.shape != (7,) or not (np.isfinite(arm).all() and (arm >= 0).all()):
        raise ConfigError(f"deploy.armature = {list(d.armature)} must be 7 numbers >= 0 (kg·m²)")
    facts = art.data["demos"]
    cps = [s for s in facts["goal_shift"] if s in model.point_names[: model.n_control_points]]
    learned = [m["subtask"] for m in art.attrs["learned"].values()]
    env = Envelope(d.safety, model.lower, model.upper, model.velocity_limit, model.torque_limit, cps)
    start_q = np.asarray(art.data["start_q"])
    current = isinstance(d.start, str) and d.start == "current"
    if not current:  # before connecting: nothing can move
        q_goal, demo = _start(cfg, start_q)
        check_start(env, q_goal, f"deploy.start = {d.start}")
    link = FrankaLink(str(d.robot_ip), str(d.realtime))
    now = link.read()
    check_start(env, now.q, f"the robot's joints now ({link.ip})")
    if current:
        q_goal, demo = now.q.copy(), -1
    pose = _pose(cfg, art, demo)
    stop = {"flag": False}

    def on_sigint(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001
        stop["flag"] = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    previous_term = signal.signal(signal.SIGTERM, on_sigint)  # a scheduler's stop: the same clean stop
    try:
        log.info("deploy: %s, moving to the start (%s) at up to %.2f rad/s", link.ip, d.start, float(d.start_speed))
        moved = link.move_to(q_goal, float(d.start_speed), lambda: stop["flag"])
        if stop["flag"]:
            raise RmpError("deploy: interrupted (Ctrl-C or SIGTERM) during the move to the start; the robot stopped "
                           "there, nothing recorded")
        st = LoopSettings(dt=0.001, max_ticks=int(round(float(d.max_duration) / 0.001)),
                          settle_ticks=int(round(float(d.settle_time) / 0.001)),
                          learned_every=max(1, int(round(1000.0 / float(d.learned_rate)))), kp=float(d.kp),
                          kd=float(d.kd), armature=arm, stop_tolerance=float(d.stop_tolerance),
                          stop_speed=float(d.stop_speed))
        targets = Targets(pose=pose, points=[model.point_names.index(s) for s in cps],
                          goals=np.stack([np.asarray(facts["goal_shift"][s], dtype=np.float64) for s in cps]),
                          stop_cols=[cps.index(s) for s in learned if s in cps])
        log.info("deploy: torque control for up to %g s (Ctrl-C stops the robot)", float(d.max_duration))
        rec = torque_loop(policy, link, targets, st, env, lambda: stop["flag"])
        rec.start_move_s = moved
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
    data, attrs = recording(rec, cfg, art, cps, learned, DeployStart(q_goal, demo, pose), link.ip)
    return data, attrs, None if rec.stop_reason == "settled" else rec.message
