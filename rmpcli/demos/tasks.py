"""A task's demonstrations, loaded and cleaned into the ``demos`` artifact's arrays (``rmp preprocess``'s layout,
:mod:`rmpcli.stages.preprocess`): point tasks (LASA, point CSVs) in their own space, robot tasks through forward
kinematics into each control point's object frame; and the per-demo quality report."""


from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from rmpcli.demos.grasps import GOAL_RULE, ControlPoints, Grasps, Hand
from rmpcli.demos.loaders import (
    RawDemo,
    check_within_limits,
    load_demo_folder,
    load_door_poses,
    load_lasa,
)
from rmpcli.demos.preprocess import (
    AUTO_END,
    AUTO_NOISE,
    AUTO_START,
    Cleaning,
    Processed,
    preprocess_one,
    remove_static,
    resample,
    shift_to_origin,
    smooth,
    static_thresholds,
    unit_directions,
    velocities,
)
from rmpcli.errors import ConfigError, DemoError
from rmpcli.io.ragged import concat
from rmpcli.robots.panda import is_arm

log = logging.getLogger("rmpcli")

SUBTASK = "x"  # the single subtask of a point task: the demonstration space itself


def load_raw(cfg: Any) -> tuple[list[RawDemo], list[Path]]:
    """The task's demonstrations and the files they came from (for provenance)."""
    task = cfg.task
    min_samples = max(int(cfg.preprocess.smooth_window), 2)
    if task.demos:
        from rmpcli.inputs import resolve_data_path

        folder = resolve_data_path(task.demos)
        if not Path(folder).exists():
            raise DemoError(f"task.demos={task.demos}: demo folder not found ({folder}); give a folder of "
                            "demonstration CSV files, a ROS 2 bag, a robomimic file or a LeRobot dataset "
                            "(formats: data/README.md)")
        if task.source == "franka":
            from rmpcli.demos.formats import load_joint_demos

            demos = load_joint_demos(Path(folder), task.format, topic=task.topic, split_gap=float(task.split_gap),
                                     rate_hz=task.rate_hz, state_joints=task.state_joints, min_samples=min_samples)
        else:
            demos = load_demo_folder(folder, "point", min_samples=min_samples)
        return demos, sorted({Path(d.source) for d in demos})  # files or bag folders (hashed as trees)
    if task.source == "lasa":
        if not task.shape:
            raise ConfigError("task.shape is not set; e.g. task.shape=Sshape (rmp shapes lists them)")
        demos = load_lasa(task.shape)
        for d in demos:
            if d.n_samples < min_samples:
                raise DemoError(f"{d.source}: {d.n_samples} samples, fewer than preprocess.smooth_window")
        return demos, []
    raise ConfigError(f"task.source={task.source!r} needs task.demos=FOLDER of demonstration CSVs")


def mean_speed(data: dict, subtask: str) -> float:
    """The demos' mean speed in one subtask space (unit/s), of a ``demos`` artifact's data: the mean over
    the demos of path length / duration. What a learned leaf's ``speed: auto`` is."""
    lengths = data["subtasks"][subtask].get("path_length", data["path_length"])
    return float(np.mean(np.asarray(lengths) / np.asarray(data["duration"])))


def quality_report(data: dict, subs: list[str], units: str) -> Any:
    """Per demo: samples recorded, duration (s) after static-segment removal, path length (task
    unit), static samples removed at start/end, mean DTW per point to the nominal (the demo with
    the least mean DTW) per subtask, and flags: ``dtw_outlier:<subtask>`` (mean DTW to the others
    above median + 3 robust standard deviations, the select-nominal rule, over the demos the leaf learns
    from), ``duration`` (outside 0.5–2 × the median) and ``other_grasp:<subtask>`` (a demo that leaf does
    not learn from: it ends in another grasp)."""
    import pandas as pd

    from rmpcli.eval.curves import dtw_stats

    names = [str(n) for n in data["demo_names"]]
    dur = np.asarray(data["duration"], dtype=float)
    rows: dict[str, list] = {"demo": names, "samples": [], "duration_s": dur.round(4).tolist(),
                             f"path_length_{units}": np.asarray(data["path_length"]).round(6).tolist(),
                             "static_removed_start": np.asarray(data["n_static_start"]).tolist(),
                             "static_removed_end": np.asarray(data["n_static_end"]).tolist()}
    flags: list[list[str]] = [[] for _ in names]
    for s in subs:
        sub = data["subtasks"][s]
        used = np.flatnonzero(np.asarray(sub.get("used", np.ones(len(names), dtype=bool)), dtype=bool))
        paths = [sub["x"][a:b] for a, b in zip(sub["offsets"][:-1], sub["offsets"][1:], strict=True)]
        if not rows["samples"]:
            rows["samples"] = np.diff(sub["raw_offsets"]).tolist()
        dmat, mean, outlier = dtw_stats([paths[i] for i in used])  # over the demos the leaf learns from
        nom = int(np.argmin(mean))
        col = np.full(len(names), np.nan)
        col[used] = (dmat[nom] / np.array([len(paths[i]) for i in used])).round(6)
        rows[f"dtw_to_nominal_per_point_{s}"] = col.tolist()
        for k in np.flatnonzero(outlier):
            flags[int(used[k])].append(f"dtw_outlier:{s}")
        for j in sorted(set(range(len(names))) - set(used.tolist())):
            flags[j].append(f"other_grasp:{s}")
    med = float(np.median(dur))
    for j, d in enumerate(dur):
        if not 0.5 * med <= d <= 2.0 * med:
            flags[j].append("duration")
    rows["flags"] = [",".join(f) for f in flags]
    return pd.DataFrame(rows)


def quality_markdown(df: Any, units: str) -> str:
    head = "| " + " | ".join(df.columns) + " |"
    lines = ["# Demonstration quality", "",
             f"Lengths in {units or 'the task unit'}; DTW per point = accumulated DTW to the nominal / samples "
             "(the nominal has the least mean DTW to the others); flags: `dtw_outlier` (mean DTW to the others above "
             "median + 3·1.4826·MAD), `duration` (outside 0.5–2 × the median), `other_grasp` (the demo ends in "
             "another grasp than the goals' and this leaf does not learn from it; no DTW).", "", head,
             "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def _subtask_arrays(procs: list[Processed], raw_x: list[np.ndarray], raw: list[RawDemo], shifts: np.ndarray) -> dict:
    """One subtask's arrays (layout: :mod:`rmpcli.stages.preprocess`); ``raw_x`` unshifted, (T_k, m) each."""
    x, offsets = concat([q.x for q in procs])
    rx, roff = concat([r - sh for r, sh in zip(raw_x, shifts, strict=True)])
    return {
        "x": x,
        "v": np.concatenate([q.v for q in procs]),
        "u": np.concatenate([q.u for q in procs]),
        "t": np.concatenate([q.t for q in procs]),
        "offsets": offsets,
        "shift": shifts,
        "raw_x": rx,
        "raw_t": np.concatenate([d.t for d in raw]),
        "raw_offsets": roff,
        "path_length": np.array([np.linalg.norm(np.diff(q.x, axis=0), axis=1).sum() for q in procs]),
    }


def _log_derived(setting: Any, ths: list[tuple[float, float]], names: list[str], unit: str) -> None:
    if setting == "auto":
        log.info("preprocess: static_threshold=auto (per demo, %.1f %% / %.2f %% of its excursion from its first / "
                 "last sample, at least %g x the noise between two still samples): start %s, end %s %s",
                 AUTO_START * 100, AUTO_END * 100, AUTO_NOISE,
                 ", ".join(f"{n} {a:.3g}" for n, (a, _) in zip(names, ths, strict=True)),
                 ", ".join(f"{b:.3g}" for _, b in ths), unit)


def point_task(cfg: Any, raw: list[RawDemo]) -> tuple[dict, dict]:
    """Demonstrations recorded in the subtask space itself (LASA, user point CSVs)."""
    p = cfg.preprocess
    cleaning = Cleaning.from_config(p)
    procs = [preprocess_one(d.name, d.t, d.x, cleaning, unit=str(cfg.task.units), where=str(d.source)) for d in raw]
    ths = [static_thresholds(d.x, p.static_threshold) for d in raw]
    _log_derived(p.static_threshold, ths, [d.name for d in raw], str(cfg.task.units))
    shifts = shift_to_origin(procs, p.goal_shift)
    sub = _subtask_arrays(procs, [d.x for d in raw], raw, shifts)
    sub["used"], sub["goal"] = np.ones(len(raw), dtype=bool), shifts.mean(axis=0)
    length = sub["path_length"]
    duration = np.array([q.duration for q in procs])
    data = {
        "subtasks": {SUBTASK: sub},
        "demo_names": np.array([d.name for d in raw]),
        "duration": duration,
        "speed": length / duration,
        "path_length": length,
        "n_static_start": np.array([q.n_static_start for q in procs]),
        "n_static_end": np.array([q.n_static_end for q in procs]),
        "static_threshold": np.array(ths),  # (K, 2) start/end thresholds used, task units
    }
    attrs = {"task": cfg.task.name, "units": cfg.task.units, "subtasks": [SUBTASK], "dim": int(sub["x"].shape[1]),
             "robot": cfg.robot.name, "sources": [d.source for d in raw]}
    return data, attrs


def _swap_order(cfg: Any, names: list[str]) -> list[int]:
    """The column order that swaps the hand's turn-symmetric points (finger_left <-> finger_right)."""
    from rmpcli.demos.grasps import symmetric_permutation

    hand = _hand(cfg)
    h = [c for c, n in enumerate(names) if cfg.robot.control_points[n]["link"] == hand.link]
    offs = np.array([list(cfg.robot.control_points[names[c]]["offset"]) for c in h], dtype=np.float64)
    perm = symmetric_permutation(offs, hand.approach_axis)
    order = list(range(len(names)))
    for i, c in enumerate(h):
        order[c] = h[int(perm[i])] if perm is not None else c
    return order


def _hand(cfg: Any) -> Hand:
    """``robot.hand`` (default: no hand link, approach axis +z, not turn-symmetric)."""
    hand = dict(getattr(cfg.robot, "hand", None) or {})
    return Hand(link=hand.get("link"),
                approach_axis=np.asarray(list(hand.get("approach_axis") or [0.0, 0.0, 1.0]), dtype=np.float64),
                turn_symmetric=bool(hand.get("turn_symmetric", False)))


def _grasps(cfg: Any, names: list[str], raw: list[RawDemo], x_proc: list[np.ndarray], frames: np.ndarray,
            q_proc: list[np.ndarray]) -> Grasps:
    """The demos' grasp groups and each control point's goal and demos (rmpcli/demos/grasps.py), logged."""
    from rmpcli.demos.frames import to_object_frame
    from rmpcli.demos.grasps import check_reconcilable, group_grasps, summary
    from rmpcli.eval.curves import dtw_stats

    cps = cfg.robot.control_points
    ends = np.stack([[to_object_frame(x[-1:, c], frames[k])[0] for c in range(len(names))]
                     for k, x in enumerate(x_proc)])  # (K, C, 3) m, object frame
    hand = _hand(cfg)

    def prefer() -> int:  # the demo of least mean DTW (the first control point, object frame)
        return int(np.argmin(dtw_stats([to_object_frame(x[:, 0], frames[k]) for k, x in enumerate(x_proc)])[1]))

    tol = float(cfg.preprocess.grasp_tolerance)
    points = ControlPoints(names, [str(cps[n]["link"]) for n in names],
                           np.array([list(cps[n]["offset"]) for n in names], dtype=np.float64))
    g = group_grasps(points, ends, hand, tolerance=tol, choice=cfg.task.grasp, prefer=prefer,
                     travel=np.array([np.linalg.norm(q[-1] - q[0]) for q in q_proc]))
    demo_names = [d.name for d in raw]
    check_reconcilable(g, demo_names, cfg.task.grasp, tol)
    order = _swap_order(cfg, names) if hand.link else list(range(len(names)))
    pair = next(((names[a], names[b]) for a, b in enumerate(order) if a < b), None)
    g.summary = summary(g, names, demo_names, pair)
    for line in g.summary:
        log.info("preprocess: %s", line)
    return g


class _JointDemos(NamedTuple):
    """K robot demos cleaned in joint space: one time base for every subtask."""

    t: list[np.ndarray]  # (T,) s each, resampled
    q: list[np.ndarray]  # (T, 7) rad each: static removed, smoothed, resampled
    raw_q: list[np.ndarray]  # (T_k, 7) rad each, as recorded
    n_static_start: list[int]  # raw samples removed as static at the start
    n_static_end: list[int]  # ... and at the end
    duration: list[float]  # s, of the moving part
    thresholds: list[tuple[float, float]]  # rad, the static thresholds used at the start / end


def _joint_demos(cfg: Any, raw: list[RawDemo]) -> _JointDemos:
    """Static removal, smoothing and resampling of each demo in joint space, within the joint limits."""
    p = cfg.preprocess
    lower, upper = np.asarray(cfg.robot.lower), np.asarray(cfg.robot.upper)
    out = _JointDemos([], [], [], [], [], [], [])
    for d in raw:
        out.thresholds.append(static_thresholds(d.x, p.static_threshold))
        check_within_limits(d, lower, upper, " rad (the robot's joint limits, robot.lower / robot.upper)")
        t1, q1, n0, n1 = remove_static(d.t, d.x, p.static_threshold, d.source, "rad")
        qs = smooth(q1, p.smooth_window, p.smooth_order, d.source)
        tr, qr = resample(t1, qs, p.n_points)
        out.q.append(qr)
        out.raw_q.append(d.x)
        out.t.append(tr)
        out.n_static_start.append(n0)
        out.n_static_end.append(n1)
        out.duration.append(float(t1[-1]))
    return out


def _control_point_names(cfg: Any) -> list[str]:
    """``task.control_points`` (default: every point of ``robot.control_points``), each one of the robot's."""
    names = list(cfg.task.control_points) if cfg.task.control_points else list(cfg.robot.control_points)
    unknown = [n for n in names if n not in cfg.robot.control_points]
    if unknown:
        raise ConfigError(f"task.control_points: {unknown} not in robot.control_points "
                          f"(valid: {', '.join(cfg.robot.control_points)})")
    return names


def _object_frames(task: Any, raw: list[RawDemo], x_proc: list[np.ndarray], names: list[str]) -> np.ndarray:
    """T_base_object (K, 4, 4) m per demo: ``virtual`` (one frame from the ``frame_point``'s end points, the
    resampled control points ``x_proc`` (T, C, 3) m base frame) or ``measured`` (each demo's pose file)."""
    from rmpcli.demos.frames import measured_frame, virtual_frame

    if task.object_frame == "virtual":
        ends = np.stack([x[-1, names.index(task.frame_point)] for x in x_proc])
        return np.repeat(virtual_frame(ends)[None], len(raw), axis=0)
    if task.object_frame == "measured":
        measured = []
        for d in raw:
            f = Path(d.source)
            pose_file = f.with_name(f.stem + "_poses_world.csv")
            if not pose_file.is_file():
                raise DemoError(f"{f}: task.object_frame=measured needs {pose_file.name} beside it")
            poses = load_door_poses(pose_file)
            measured.append(measured_frame(poses["T_world_base"][0], poses["T_world_handle"][0]))
        return np.stack(measured)
    raise ConfigError(f"task.object_frame={task.object_frame!r}; use virtual or measured")


def _point_subtask(p: Any, c: int, name: str, raw: list[RawDemo], jd: _JointDemos,
                   x: tuple[list[np.ndarray], list[np.ndarray]], frames: np.ndarray,
                   grasps: Grasps) -> tuple[dict, float]:
    """Control point ``c``'s subtask arrays (object frame, shifted to its goal) and its end points' spread (m):
    the largest distance of an end point of a demo it learns from to their mean, within
    ``preprocess.endpoint_tolerance``. ``x``: the (resampled, recorded) control points (T, C, 3) m, base frame."""
    from rmpcli.demos.frames import to_object_frame

    x_proc, x_raw = x
    procs, raws = [], []
    for k, d in enumerate(raw):
        y = to_object_frame(x_proc[k][:, c], frames[k])
        v = velocities(jd.t[k], y)
        procs.append(Processed(d.name, jd.t[k], y, v, unit_directions(v), jd.n_static_start[k], jd.n_static_end[k],
                               jd.duration[k]))
        raws.append(to_object_frame(x_raw[k][:, c], frames[k]))
    used = grasps.used[name]
    ends = np.stack([q.x[-1] for q in procs])[used]
    dist = np.linalg.norm(ends - ends.mean(0), axis=1)
    spread = float(dist.max())
    if p.endpoint_tolerance is not None and spread > p.endpoint_tolerance:
        raise DemoError(
            f"{name}: demonstrated end points in the object frame spread {spread:.4g} m from their mean "
            f"(per demo it learns from: {', '.join(f'{v:.3g}' for v in dist)}), more than "
            f"preprocess.endpoint_tolerance={p.endpoint_tolerance:g}; raise it, drop those demos or split the task"
        )
    shifts = shift_to_origin(procs, p.goal_shift)
    return {**_subtask_arrays(procs, raws, raw, shifts), "used": used, "goal": grasps.goals[name]}, spread


def robot_task(cfg: Any, raw: list[RawDemo], files: list[Path]) -> tuple[dict, dict, list[Path]]:
    """Joint-space robot demonstrations -> each control point's subtask space, object frame.

    Static removal, smoothing and resampling happen in joint space (one time base for every
    subtask and the start configurations for simulation); forward kinematics maps the
    resampled joints to each control point (base frame, m), the object frame's inverse maps
    them into the object's frame, and each demo is shifted to end at the origin.
    """
    from rmpcli.robots.panda import PandaModel

    p, task = cfg.preprocess, cfg.task
    if not is_arm(cfg.robot.name):
        raise ConfigError(f"task {task.name} has joint-space demos: it needs robot=panda or fr3 "
                          f"(got robot={cfg.robot.name})")
    model = PandaModel.from_config(cfg.robot)
    names = _control_point_names(cfg)
    jd = _joint_demos(cfg, raw)
    idx = [model.point_names.index(n) for n in names]

    def fk(q: np.ndarray) -> np.ndarray:  # (T, 7) -> (T, C, 3) base frame, m
        x, _, _ = model.forward(q)
        return x[:, idx]

    x_proc = [fk(q) for q in jd.q]
    x_raw = [fk(q) for q in jd.raw_q]
    frames = _object_frames(task, raw, x_proc, names)
    grasps = _grasps(cfg, names, raw, x_proc, frames, jd.q)
    perm = _swap_order(cfg, names) if grasps.swapped.any() else None
    for i in np.flatnonzero(grasps.swapped):  # the same grasp turned 180°: swap the symmetric points' labels
        x_proc[i], x_raw[i] = x_proc[i][:, perm], x_raw[i][:, perm]
    subs: dict = {}
    spread: dict = {}
    for c, name in enumerate(names):
        subs[name], spread[name] = _point_subtask(p, c, name, raw, jd, (x_proc, x_raw), frames, grasps)
    lengths = subs[names[0]]["path_length"]  # the first control point's (the gripper by default)
    qc, qoff = concat(jd.q)
    rq, rqoff = concat(jd.raw_q)
    data = {
        "subtasks": subs,
        "demo_names": np.array([d.name for d in raw]),
        "duration": np.array(jd.duration),
        "speed": lengths / np.array(jd.duration),
        "path_length": lengths,
        "n_static_start": np.array(jd.n_static_start),
        "n_static_end": np.array(jd.n_static_end),
        "static_threshold": np.array(jd.thresholds),  # (K, 2) start/end thresholds used, rad
        "joints": {"q": qc, "offsets": qoff, "raw_q": rq, "raw_offsets": rqoff},
        "T_base_object": frames,
        "grasp": {"group": grasps.group, "swapped": grasps.swapped},
    }
    _log_derived(p.static_threshold, jd.thresholds, [d.name for d in raw], "rad")
    attrs = {"task": task.name, "units": task.units, "subtasks": names, "dim": 3, "robot": cfg.robot.name,
             "sources": [d.source for d in raw], "object_frame": task.object_frame,
             "end_spread_m": spread, "grasp": {"chosen": grasps.chosen, "n_groups": int(grasps.group.max()) + 1,
                                               "tolerance_m": float(p.grasp_tolerance), "choice": str(task.grasp),
                                               "goal_rule": GOAL_RULE, "summary": grasps.summary}}
    return data, attrs, files + sorted(Path(d.source).with_name(Path(d.source).stem + "_poses_world.csv")
                                      for d in raw if task.object_frame == "measured")
