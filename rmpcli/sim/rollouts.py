"""Rollouts of ``rmp simulate`` as the ``rollouts`` artifact's ``data`` and ``attrs``: :func:`point_rollouts`, the
learned leaves in their own spaces (``robot=point``), and :func:`robot_rollouts`, the compiled policy on the Panda
in PyBullet scenes, kinematic or with physics (:mod:`rmpcli.stages.simulate` reads inputs, writes the artifact)."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError
from rmpcli.io.ragged import split
from rmpcli.learn.leaf_rollouts import horizons, leaf_rollouts
from rmpcli.learn.settings import LeafRun
from rmpcli.learn.stored import load_metric, load_potential
from rmpcli.progress import progress_bar
from rmpcli.sim.settings import parse_events, steps_per
from rmpcli.sim.starts import robot_starts

log = logging.getLogger("rmpcli")


def point_rollouts(run: LeafRun, max_starts: int | None, demos: Any, pot_art: Any, met_art: Any
                   ) -> tuple[dict, dict]:
    """Every learned leaf rolled out from the start of each demo (the first ``max_starts``; None: all), the
    layout in the stage's doc."""
    n_demos = len(demos.data["demo_names"])
    idx = np.arange(n_demos if max_starts is None else min(n_demos, int(max_starts)))
    horizon, n_steps = horizons(run, demos, idx)
    gains: dict[str, float] = {}
    data: dict = {"subtasks": {}, "demo_index": idx, "horizon": horizon}
    reasons = np.array(["timeout"] * len(idx), dtype=object)
    t = None
    for s in list(demos.attrs["subtasks"]):
        with progress_bar(f"simulate [{s}]", n_steps) as advance:
            ro, gain = leaf_rollouts(run, demos, s, load_potential(pot_art, s), load_metric(met_art, s), idx,
                                     progress=advance)
        gains[s] = gain
        t = ro.t
        data["subtasks"][s] = {"x": ro.x.transpose(1, 0, 2), "xd": ro.xd.transpose(1, 0, 2),
                               "energy": ro.energy.T}
        for r, why in enumerate(ro.stop_reason):
            if why != "timeout":
                reasons[r] = why
        u = demos.attrs["units"]
        log.info("simulate[%s]: %d rollout%s x %d steps (dt=%g s, gain %.3g %s/s², damping %.3g 1/s)", s, len(idx),
                 "" if len(idx) == 1 else "s", n_steps, run.dt, gain, u, run.damping)
    data["t"] = t
    data["stop_reason"] = reasons.astype(str)
    attrs = {"task": demos.attrs["task"], "subtasks": list(demos.attrs["subtasks"]), "robot": "point",
             "space": "subtask", "demo_robot": demos.attrs.get("robot", "point"), "dt": run.dt,
             "gain": gains, "damping": run.damping, "units": demos.attrs["units"]}
    return data, attrs


def event_table(events: list, dt: float, stop_time: np.ndarray) -> dict:
    """The scripted events that fired, as parallel arrays: ``rollout`` (V,), ``time`` (V,) s (the first
    integration step at or after the event's time, before the rollout's stop), ``kind`` (V,)
    (move_object, add_obstacle), ``what`` (V,) in words (the obstacle's name, or the move)."""
    from rmpcli.engine.robot_rollout import _event_step

    rows = []
    for ev in events:
        for r, at in enumerate(np.broadcast_to(ev.at, stop_time.shape)):
            t = _event_step(float(at), dt) * dt
            if t <= stop_time[r]:
                what = str(ev.obstacle) if ev.kind == "add_obstacle" else "the object frame moves"
                rows.append((r, t, ev.kind, what))
    return {"rollout": np.asarray([r[0] for r in rows], dtype=np.int64),
            "time": np.asarray([r[1] for r in rows], dtype=np.float64),
            "kind": np.asarray([r[2] for r in rows], dtype=str) if rows else np.zeros(0, dtype="U1"),
            "what": np.asarray([r[3] for r in rows], dtype=str) if rows else np.zeros(0, dtype="U1")}


@dataclass(frozen=True)
class World:
    """What whole-robot rollouts read of the task and robot config besides ``simulate``."""

    scene: Mapping | None  # task.scene: the scene's objects (rmpcli.sim.scene.parse_task_objects)
    articulated: Mapping | None  # task.articulated: sliding joints, for simulate.mode=dynamics
    frame_point: str  # task.frame_point: whose demonstrated path sets an ``opening: auto``
    urdf: str | None  # the robot URDF the scenes load (rmpcli.sim.scene.scene_urdf); None: pybullet_data's Panda
    seed: int  # the seed of sampled starts and pushes


def robot_rollouts(sc: Any, world: World, pol_art: Any, facts: dict, tsrc: Path) -> tuple[dict, dict]:
    """Whole-robot rollouts of the compiled policy in PyBullet scenes (rmpcli.engine.robot_rollout); ``sc`` the
    ``simulate`` config section; ``facts``: the demonstrations' durations, goal shifts and frame-point paths
    (:func:`rmpcli.stages.common.demo_facts`).

    Layout for ``robot=panda`` (kind ``rollouts``): ``t`` (S,) s; ``q``, ``qd`` (R, S, 7) rad,
    rad/s; per subtask (every control point with demonstrations, learned or not)
    ``subtasks/s/x`` (R, S, 3) m, the point in the object frame current at that time, shifted by
    its goal (the mean demonstrated end point: the goal is the origin), ``subtasks/s/energy``
    (R, S) the tree's Lyapunov function; ``clearance`` (R, S, O) m to each obstacle (attrs
    ``obstacles``; NaN where not checked); ``joint_margin`` (R,) rad the smallest distance to a
    joint limit over every step; ``max_speed_ratio`` (R,) max |q̇|/limit; ``stop_reason`` (R,);
    ``stop_time`` (R,) s; ``demo_index`` (R,) (-1 = explicit start); ``horizon`` (R,) s;
    ``start_q`` (R, 7) rad; ``object_pose_start``, ``object_pose_end`` (R, 4, 4) T_base_object;
    contacts as parallel arrays ``contacts/{rollout (N,), time (N,) s, body (N,), distance (N,) m}``.
    attrs ``goal_shift`` {subtask: (3,) m}, ``learned`` (subtasks with a learned leaf), rates.
    """
    from rmpcli.engine.robot_rollout import RolloutSettings
    from rmpcli.policy import load_policy
    from rmpcli.sim.obstacles import obstacle_objects
    from rmpcli.sim.scene import Scene, parse_task_objects

    learned_every = steps_per(sc.learned_rate, sc.dt, "simulate.learned_rate")
    hand_every = steps_per(sc.hand_rate, sc.dt, "simulate.hand_rate")
    check_every = steps_per(sc.check_rate, sc.dt, "simulate.check_rate")
    task_objects = parse_task_objects(world.scene)
    policy = load_policy(tsrc)
    model = policy.model
    durations = np.asarray(facts["duration"])
    q0, idx, horizon = robot_starts(sc, np.asarray(pol_art.data["start_q"]), durations, model.lower, model.upper,
                                    world.seed)
    all_poses = np.asarray(pol_art.data["object_poses"])
    poses = np.stack([all_poses[i] if i >= 0 else pol_art.data["default_object_pose"] for i in idx])
    obstacles = policy.spec.get("obstacles", {})
    # clearances are recorded to every body of role obstacle: the tree's own and the scene's; a tree
    # obstacle taken from the scene (a fixture such as the cabinet) is checked for contact as every scene body is
    recorded = [n for n, o in obstacles.items() if o.get("scene") is None]
    recorded += [o.name for o in task_objects if o.role == "obstacle" and o.name not in recorded]  # scene obstacles
    demo_dur = np.where(idx >= 0, durations[np.maximum(idx, 0)], durations.mean())
    events = parse_events(sc, poses, demo_dur, obstacles)
    objects = task_objects + obstacle_objects(obstacles)
    cps = [s for s in facts["goal_shift"] if s in model.point_names[: model.n_control_points]]
    learned = [m["subtask"] for m in pol_art.attrs["learned"].values()]
    goal_shift = {s: np.asarray(facts["goal_shift"][s]) for s in cps}
    dynamics = sc.mode == "dynamics"
    arts, openings = _openings(world, task_objects, facts, tsrc) if dynamics else ([], {})
    scenes = [Scene(objects, poses[r], urdf=world.urdf, finger_opening=model.finger_opening,
                    gui=bool(sc.gui) and r == 0, dynamics=dynamics, dt=sc.dt, articulations=arts)
              for r in range(len(q0))] if sc.pybullet else None
    # what both integrators take: rates, checks, events, the goals and the stop rule
    common = RolloutSettings(
        dt=sc.dt, learned_every=learned_every, hand_every=hand_every, check_every=check_every,
        record_every=sc.record_every, obstacle_names=recorded, events=events,
        point_leaves={s: model.point_names.index(s) for s in cps}, goal_shift=goal_shift, stop_points=learned or None,
        stop_tolerance=sc.stop_tolerance, stop_speed=sc.stop_speed, contact_distance=sc.contact_distance,
        max_clearance=sc.max_clearance)
    try:
        ro, dyn = _integrate(sc, world.seed, policy, (q0, poses, horizon), scenes, common, demo_dur, openings)
    finally:
        for s_ in scenes or []:
            s_.close()
    data = _rollout_data(ro, dyn, cps, idx, horizon, q0, poses, openings)
    data["events"] = event_table(events, sc.dt, np.asarray(ro.stop_time))
    attrs = {"task": pol_art.attrs["task"], "subtasks": cps, "learned": learned, "robot": model.name, "space": "joint",
             "dt": sc.dt, "units": "m", "goal_shift": {s: v.tolist() for s, v in goal_shift.items()},
             "obstacles": recorded, "objects": {o.name: o.role for o in objects}, "starts": sc.starts,
             "rates_hz": {"integration": 1.0 / sc.dt, "learned": sc.learned_rate, "hand_designed": sc.hand_rate,
                          "scene_checks": sc.check_rate},
             "mode": str(sc.mode), **_mode_attrs(sc, model, arts, openings), "pybullet": bool(sc.pybullet),
             "evaluator": "rmpcli.engine"}
    cont = ro.contacts
    counts = ", ".join(f"{r} {ro.stop_reason.count(r)}" for r in sorted(set(ro.stop_reason)))
    roles = {o.name: o.role for o in objects}
    n_target = sum(1 for c in cont if roles.get(c[2]) == "target")
    log.info("simulate[panda]: %d rollout%s (stopped: %s), min joint margin %.3f rad; of the contact checks "
             "(%g Hz), %d found the hand on a target (intended) and %d on another body", len(q0),
             "" if len(q0) == 1 else "s", counts,
             ro.min_margin.min(), sc.check_rate, n_target, len(cont) - n_target)
    return data, attrs


def _openings(world: World, task_objects: list, facts: dict, tsrc: Path) -> tuple[list, dict[str, float]]:
    """The task's articulations and each one's initial opening (m); ``auto``: the demonstrated final push."""
    from rmpcli.sim.articulated import demonstrated_push, parse_articulated

    arts = parse_articulated(world.articulated or {}, [o.name for o in task_objects])
    openings: dict[str, float] = {}
    fp = facts.get("frame_point")
    for a in arts:
        if a.opening != "auto":
            openings[a.name] = float(a.opening)
            continue
        if fp is None:
            raise ConfigError(f"task.articulated.{a.name}.opening=auto needs the demonstrated paths of "
                              f"task.frame_point={world.frame_point!r}, which {tsrc} does not hold; give "
                              "an opening in m")
        push, per_demo = demonstrated_push(split(fp["x"], fp["offsets"]), -a.axis)
        openings[a.name] = float(min(max(push, 0.0), a.max_opening))
        log.info("simulate[dynamics]: %s starts open %.1f mm (the demonstrated final push: median of %s mm)",
                 a.name, openings[a.name] * 1e3, ", ".join(f"{v * 1e3:.0f}" for v in per_demo))
    return arts, openings


def _integrate(sc: Any, seed: int, policy: Any, starts: tuple[np.ndarray, np.ndarray, np.ndarray],
               scenes: list | None, common: Any, demo_dur: np.ndarray, openings: dict) -> tuple[Any, Any]:
    """The rollouts, kinematic or (``simulate.mode=dynamics``) torque-controlled: (RobotRollout, DynamicsRecord or
    None). ``starts``: q0 (R, 7) rad, T_base_object (R, 4, 4) and the horizons (R,) s."""
    q0, poses, horizon = starts
    from rmpcli.engine.robot_rollout import rollout_robot

    if sc.mode != "dynamics":
        n_steps = int(np.ceil(horizon.max() / sc.dt))
        with progress_bar("simulate [panda]", n_steps) as advance:
            return rollout_robot(policy, q0, poses, horizon, common, scenes=scenes, progress=advance), None
    from rmpcli.sim.dynamics import Control, DynamicsSettings, rollout_dynamics
    from rmpcli.sim.pushes import parse_pushes, push_schedule

    control = Control(kp=sc.kp, kd=sc.kd, delay_ticks=int(sc.delay_ticks), encoder_noise=float(sc.encoder_noise),
                      torque_limit=policy.model.torque_limit, reference=str(sc.reference))
    dynamics = DynamicsSettings(control=control, pushes=push_schedule(parse_pushes(sc.pushes), demo_dur, seed),
                                openings=openings, seed=seed, settle_time=float(sc.settle_time))
    total = int((np.ceil(horizon / sc.dt) + round(sc.settle_time / sc.dt) + 1).sum())
    with progress_bar("simulate [panda, dynamics]", total) as advance:
        return rollout_dynamics(policy, q0, poses, horizon, scenes or [], common, dynamics, progress=advance)


def _rollout_data(ro: Any, dyn: Any, cps: list[str], idx: np.ndarray, horizon: np.ndarray, q0: np.ndarray,
                  poses: np.ndarray, openings: dict) -> dict:
    """The artifact's arrays (the layout in :func:`robot_rollouts`' doc) but ``events``."""
    data: dict = {"subtasks": {}, "demo_index": idx, "horizon": horizon, "t": ro.t, "q": ro.q, "qd": ro.qd,
                  "joint_margin": ro.min_margin, "max_speed_ratio": ro.max_speed_ratio,
                  "stop_reason": np.asarray(ro.stop_reason).astype(str), "stop_time": ro.stop_time,
                  "start_q": q0, "object_pose_start": poses, "object_pose_end": ro.object_pose,
                  "clearance": ro.clearance}
    for c, s in enumerate(cps):
        data["subtasks"][s] = {"x": ro.points[:, :, c], "energy": ro.energy}
    cont = ro.contacts
    data["contacts"] = {"rollout": np.asarray([c[0] for c in cont], dtype=np.int64),
                        "time": np.asarray([c[1] for c in cont], dtype=np.float64),
                        "body": np.asarray([c[2] for c in cont], dtype=str) if cont else np.zeros(0, dtype="U1"),
                        "distance": np.asarray([c[3] for c in cont], dtype=np.float64)}
    if dyn is not None:
        data["dynamics"] = {"q_des": dyn.q_des, "tau_cmd": dyn.tau_cmd, "tau_applied": dyn.tau_applied,
                            "tracking_error": dyn.tracking_error, "tracking_p50": dyn.tracking_p50,
                            "tracking_p99": dyn.tracking_p99, "n_clipped": dyn.n_clipped, "n_ticks": dyn.n_ticks,
                            "peak_force": dict(dyn.peak_force)}
        data["objects"] = {a: {"q": dyn.objects_q[a], "q_final": dyn.objects_q_final[a],
                               "q_start": np.full(len(q0), openings[a])} for a in dyn.objects_q}
        pushes = dyn.pushes
        data["pushes"] = {"rollout": np.asarray([p[0] for p in pushes], dtype=np.int64),
                          "start": np.asarray([p[1] for p in pushes], dtype=np.float64),
                          "duration": np.asarray([p[2] for p in pushes], dtype=np.float64),
                          "force": np.asarray([p[3] for p in pushes], dtype=np.float64).reshape(-1, 3)}
    return data


def _mode_attrs(sc: Any, model: Any, arts: list, openings: dict) -> dict:
    """The integration's description; for dynamics, the controller and the articulations."""
    if sc.mode != "dynamics":
        return {"integration": "kinematic: semi-implicit Euler of the policy's q̈ (rmpcli.engine), joints set in "
                               "PyBullet"}
    return {"integration": "dynamics: PyBullet physics at 1/dt, computed torque + joint PD tracking the integrated "
                           "policy (rmpcli.sim.dynamics, docs/control.md)",
            "controller": {"kp": float(sc.kp), "kd": float(sc.kd), "delay_ticks": int(sc.delay_ticks),
                           "reference": str(sc.reference), "settle_time": float(sc.settle_time),
                           "encoder_noise": float(sc.encoder_noise),
                           "torque_limit": [float(v) for v in model.torque_limit]},
            "articulated": {a.name: {"fixed": a.fixed, "moving": a.moving, "axis": a.axis.tolist(),
                                     "mass": a.mass, "friction": a.friction, "damping": a.damping,
                                     "opening": openings[a.name], "max_opening": a.max_opening,
                                     "closed_tolerance": a.closed_tolerance} for a in arts}}
