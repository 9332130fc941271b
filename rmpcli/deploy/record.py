"""A deployment's recording in the rollouts layout (kind ``rollouts``, ``mode: deploy``, one rollout sampled
every tick) plus the ``deploy/`` datasets (``docs/artifacts.md``), read by ``rmp evaluate`` and ``rmp report``
as a simulation is.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class DeployStart(NamedTuple):
    """Where a deployment starts: what its recording says about the start."""

    q: np.ndarray  # (7,) rad, the joints the robot moved to before torque control
    demo: int  # the demonstration the start comes from (deploy.start=demo:K); -1: none
    pose: np.ndarray  # (4, 4) m, T_base_object for the whole motion


def recording(rec: Any, cfg: Any, art: Any, cps: list[str], learned: list[str], start: DeployStart,
              ip: str) -> tuple[dict, dict]:
    """(data, attrs) of :class:`rmpcli.deploy.loop.DeployRecord` ``rec`` (R = 1, S = its ticks) of the policy
    artifact ``art``: ``cps`` the control points recorded, ``learned`` the learned leaves' subtasks, ``ip``
    the robot's address."""
    d = cfg.deploy
    q_start, demo, pose = start
    one = lambda a: np.asarray(a, dtype=np.float64)[None]  # noqa: E731  (R = 1)
    n = len(rec.t)
    stop_time = float(rec.t[-1]) if n else 0.0
    lower, upper = np.asarray(cfg.robot.lower), np.asarray(cfg.robot.upper)
    margin = float(np.nanmin(np.minimum(rec.q - lower, upper - rec.q))) if n else np.nan
    ratio = float(np.nanmax(np.abs(rec.dq) / np.asarray(cfg.robot.velocity_limit))) if n else np.nan
    track = rec.tracking[np.isfinite(rec.tracking)]
    work = rec.work[np.isfinite(rec.work)]
    dur = np.asarray(art.data["demos"]["duration"])
    data: dict = {
        "t": np.asarray(rec.t, dtype=np.float64), "demo_index": np.array([demo], dtype=np.int64),
        "horizon": np.array([float(d.max_duration)]), "stop_reason": np.array([rec.stop_reason]),
        "subtasks": {s: {"x": one(rec.x[:, c]), "energy": one(rec.energy)} for c, s in enumerate(cps)},
        "q": one(rec.q), "qd": one(rec.dq), "clearance": np.zeros((1, n, 0)),
        "contacts": {"rollout": np.zeros(0, dtype=np.int64), "time": np.zeros(0), "body": np.zeros(0, dtype="U1"),
                     "distance": np.zeros(0)},
        "stop_time": np.array([stop_time]), "joint_margin": np.array([margin]), "max_speed_ratio": np.array([ratio]),
        "start_q": one(q_start), "object_pose_start": one(pose), "object_pose_end": one(pose),
        "dynamics": {"q_des": one(rec.q_ref), "tau_cmd": one(rec.tau_cmd), "tau_applied": one(rec.tau_sent),
                     "tracking_error": one(rec.tracking),
                     "tracking_p50": np.array([np.percentile(track, 50) if track.size else np.nan]),
                     "tracking_p99": np.array([np.percentile(track, 99) if track.size else np.nan]),
                     "n_clipped": np.array([rec.n_clipped], dtype=np.int64),
                     "n_ticks": np.array([n], dtype=np.int64), "peak_force": {}},
        "deploy": {"tau_measured": one(rec.tau_measured), "period": one(rec.period), "work": one(rec.work),
                   "work_next": one(rec.work_next),
                   "f_ext": one(rec.f_ext), "success_rate": one(rec.success)},
    }
    attrs = {
        "task": art.attrs["task"], "subtasks": cps, "learned": learned, "robot": cfg.robot.name, "space": "joint",
        "dt": 0.001, "units": "m", "obstacles": [], "objects": {}, "starts": str(d.start), "mode": "deploy",
        "goal_shift": {s: np.asarray(art.data["demos"]["goal_shift"][s]).tolist() for s in cps},
        "rates_hz": {"integration": 1000.0, "learned": float(d.learned_rate), "hand_designed": 1000.0},
        "integration": f"deploy: the robot at {ip} through libfranka, computed torque + joint PD (rmpcli.control) "
                       "with libfranka's model",
        "controller": {"kp": float(d.kp), "kd": float(d.kd), "reference": "desired",
                       "armature": [float(v) for v in d.armature],
                       "torque_limit": [float(v) for v in cfg.robot.torque_limit]},
        "deploy": {"robot_ip": ip, "stop_message": rec.message, "start_move_s": float(rec.start_move_s),
                   "trip": None if rec.trip is None else {"check": rec.trip.check, "what": rec.trip.what,
                                                          "value": float(rec.trip.value),
                                                          "limit": float(rec.trip.limit), "unit": rec.trip.unit},
                   "work_p50_us": float(np.percentile(work, 50) * 1e6) if work.size else None,
                   "work_p99_us": float(np.percentile(work, 99) * 1e6) if work.size else None,
                   "late_ticks": int(np.sum(rec.period > 0.0015)),
                   "success_rate_min": float(np.nanmin(rec.success)) if n else None,
                   "demo_duration_s": float(dur[demo]) if demo >= 0 else float(dur.mean())},
        "pybullet": False, "evaluator": "rmpcli.engine",
    }
    return data, attrs
