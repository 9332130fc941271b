"""The robot run's 3-D view: the Panda moving along a rollout with the control points' paths, the goals, the
scene's bodies and the pushes (:func:`robot_view`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.report.interactive import ARM_RGB

MAX_FRAMES = 120
MAX_PATH = 300  # samples of each rollout path drawn
MAX_DEMO_POINTS = 600  # points of each control point's demonstrations drawn, all demos together
PUSH_M_PER_N = 0.006  # m of arrow per N of push
_POINT_COLOURS = ("#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#17becf")
_ROLE_COLOURS = {"target": "#d98c33", "fixture": "#9a9aa6", "obstacle": "#cc2626"}


def _mesh(o: Any) -> tuple[np.ndarray, list[int], list[int], list[int]]:
    """Vertices (V, 3) in the body's frame and triangles (i, j, k) of a box, sphere or cylinder."""
    if o.shape == "box":
        h = np.asarray(o.dims["half_extents"])
        v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float) * h
        tri = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),
               (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    elif o.shape == "sphere":
        r = float(o.dims["radius"])
        th, ph = np.meshgrid(np.linspace(0, 2 * np.pi, 12, endpoint=False), np.linspace(0, np.pi, 7))
        v = r * np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], -1).reshape(-1, 3)
        tri = [(a * 12 + b, (a + 1) * 12 + b, (a + 1) * 12 + (b + 1) % 12) for a in range(6) for b in range(12)]
        tri += [(a * 12 + b, (a + 1) * 12 + (b + 1) % 12, a * 12 + (b + 1) % 12) for a in range(6) for b in range(12)]
    else:  # cylinder / capsule: a 12-sided prism along z
        r, half = float(o.dims["radius"]), float(o.dims["length"]) / 2
        ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        ring = np.stack([r * np.cos(ang), r * np.sin(ang)], -1)
        v = np.vstack([np.c_[ring, np.full(12, -half)], np.c_[ring, np.full(12, half)]])
        tri = [(b, (b + 1) % 12, 12 + b) for b in range(12)] + [((b + 1) % 12, 12 + (b + 1) % 12, 12 + b)
                                                                for b in range(12)]
    i, j, k = (list(t) for t in zip(*tri, strict=True))
    return v, i, j, k


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def _xyz(p: np.ndarray) -> list[list[float | None]]:
    """(N, 3) -> [xs, ys, zs], NaN rows as gaps (None)."""
    return [[None if not np.isfinite(v) else float(v) for v in p[:, c]] for c in range(3)]


def _arm_segments(scene: Any) -> list[list[float] | None]:
    """The arm at the scene's current joints as a polyline with gaps: each link from its parent
    link's origin, and the two fingers from the hand, 4.5 cm along the approach axis."""
    c, robot = scene.client, scene.robot
    n = c.getNumJoints(robot)
    pos = [np.asarray(c.getLinkState(robot, j, computeForwardKinematics=True)[4]) for j in range(n)]
    names = [c.getJointInfo(robot, j)[12].decode() for j in range(n)]
    parents = [c.getJointInfo(robot, j)[16] for j in range(n)]
    out: list[list[float] | None] = []
    for j in range(n):
        if "finger" in names[j] or "grasptarget" in names[j]:
            continue
        a = np.zeros(3) if parents[j] < 0 else pos[parents[j]]
        out += [a.tolist(), pos[j].tolist(), None]
    hand = next((j for j, nm in enumerate(names) if nm.endswith("hand")), None)
    tip = next((j for j, nm in enumerate(names) if "grasptarget" in nm), None)
    fingers = [j for j, nm in enumerate(names) if "finger" in nm]
    if hand is not None and tip is not None and len(fingers) == 2:
        ax = pos[tip] - pos[hand]
        ax = ax / (np.linalg.norm(ax) or 1.0)
        f0, f1 = pos[fingers[0]], pos[fingers[1]]
        out += [f0.tolist(), f1.tolist(), None, f0.tolist(), (f0 + 0.045 * ax).tolist(), None,
                f1.tolist(), (f1 + 0.045 * ax).tolist(), None]
    return out


def _object_poses(ro: Any, r: int, t: np.ndarray) -> np.ndarray:
    """(F, 4, 4) the object frame at each frame time: the start pose until the first move_object
    event of the rollout, the end pose from then (several moves: the last pose after the first)."""
    d = ro.data
    start, end = np.asarray(d["object_pose_start"][r]), np.asarray(d["object_pose_end"][r])
    ev = d.get("events") or {}
    moves = [float(tt) for rr, tt, k in zip(np.asarray(ev.get("rollout", [])), np.asarray(ev.get("time", [])),
                                            np.asarray(ev.get("kind", [])), strict=True)
             if int(rr) == r and str(k) == "move_object"]
    t_move = min(moves) if moves else np.inf
    return np.stack([end if tt >= t_move - 1e-12 else start for tt in t])


def scene_objects(ro: Any, policy: Any, cfg: dict) -> list[Any]:
    from rmpcli.sim.obstacles import obstacle_objects
    from rmpcli.sim.scene import parse_task_objects

    objects = parse_task_objects((cfg.get("task") or {}).get("scene") or {})
    return objects + (obstacle_objects(policy.attrs["spec"].get("obstacles", {})) if policy is not None else [])


def _added_obstacles(ro: Any) -> dict[tuple[int, str], float]:
    """{(rollout, obstacle): time s} of the add_obstacle events."""
    ev = ro.data.get("events") or {}
    return {(int(r), str(w)): float(t) for r, t, k, w in zip(
        np.asarray(ev.get("rollout", [])), np.asarray(ev.get("time", [])), np.asarray(ev.get("kind", [])),
        np.asarray(ev.get("what", [])), strict=True) if str(k) == "add_obstacle"}


def _pushes_at(ro: Any, r: int, t: float) -> list[np.ndarray]:
    """The push forces (3,) N acting on rollout r's hand at time t (drawn for at least 40 ms)."""
    p = ro.data.get("pushes") or {}
    return [np.asarray(p["force"][j]) for j in range(len(np.asarray(p.get("rollout", []))))
            if int(p["rollout"][j]) == r and p["start"][j] <= t <= p["start"][j] + max(float(p["duration"][j]), 0.04)]


class _View:
    """What every rollout of one run shares: its control points, their goals, the scene's bodies
    and which move (articulations) or appear (events)."""

    def __init__(self, ro: Any, demos: Any, policy: Any, cfg: dict) -> None:
        from rmpcli.report.figures import demo_paths

        self.ro, self.d = ro, ro.data
        self.subs = list(ro.attrs["subtasks"])
        self.shifts = {s: np.asarray(ro.attrs["goal_shift"][s]) for s in self.subs}
        self.objects = scene_objects(ro, policy, cfg)
        arts = {str(k): v for k, v in (ro.attrs.get("articulated") or {}).items()}
        self.moving = {v["moving"]: (k, np.asarray(v["axis"], float)) for k, v in arts.items()}
        self.added = _added_obstacles(ro)
        self.pending = {w for (_, w) in self.added}
        self.demo_sets = {s: demo_paths(demos, s, self.shifts[s]) for s in self.subs}

    def world(self, s: str, r: int, ks: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(len(ks), 3) m: control point s of rollout r at samples ks, object poses (len(ks), 4, 4)."""
        x = np.asarray(self.d["subtasks"][s]["x"][r])[ks] + self.shifts[s]
        return np.einsum("kij,kj->ki", poses[:, :3, :3], x) + poses[:, :3, 3]

    def demos_in(self, P0: np.ndarray) -> list[list[list[float | None]]]:
        out = []
        for s in self.subs:
            step = max(1, sum(len(p) for p in self.demo_sets[s]) // MAX_DEMO_POINTS)
            pts = [np.vstack([_apply(P0, p[::step] + self.shifts[s]), _apply(P0, p[-1:] + self.shifts[s]),
                              np.full((1, 3), np.nan)]) for p in self.demo_sets[s]]  # NaN: a gap between demos
            out.append(_xyz(np.vstack(pts)))
        return out

    def body(self, o: Any, r: int, t: np.ndarray, poses: np.ndarray, fr: np.ndarray) -> list[Any]:
        """The body's vertices [xs, ys, zs] per frame (None: not there yet); one entry if it never moves."""
        v, *_ = _mesh(o)
        art = self.moving.get(o.name)
        opening = np.asarray(self.d["objects"][art[0]]["q"][r])[fr] if art is not None and "objects" in self.d \
            else None
        series: list[Any] = []
        for i, tt in enumerate(t):
            appear = self.added.get((r, o.name))
            if o.name in self.pending and (appear is None or tt < appear):
                series.append(None)
                continue
            T = poses[i] @ o.T_local if o.frame == "object" else o.T_local
            if opening is not None and art is not None:
                slide = np.eye(4)
                slide[:3, 3] = art[1] * float(opening[i])  # the drawer's opening along its axis, object frame
                T = poses[i] @ slide @ o.T_local
            series.append(_xyz(_apply(T, v)))
        return series[:1] if all(x == series[0] for x in series) else series

    def rollout(self, sc: Any, r: int) -> dict | None:
        d, subs = self.d, self.subs
        q = np.asarray(d["q"][r])
        keep = np.flatnonzero(np.isfinite(q).all(1))
        if not len(keep):
            return None
        t_all = np.asarray(d["t"])
        fr = np.unique(np.linspace(0, keep[-1], min(MAX_FRAMES, len(keep))).astype(int))
        t = t_all[fr]
        poses = _object_poses(self.ro, r, t)
        arm = []
        for k in fr:
            sc.set_q(q[k])
            arm.append(_arm_segments(sc))
        now = {s: self.world(s, r, fr, poses) for s in subs}
        ks = np.unique(np.linspace(0, keep[-1], min(MAX_PATH, keep[-1] + 1)).astype(int))
        pose_ks = _object_poses(self.ro, r, t_all[ks])
        P0 = np.asarray(d["object_pose_start"][r])
        push, note = [], []
        for i, tt in enumerate(t):
            forces = _pushes_at(self.ro, r, float(tt))
            h = now[subs[0]][i]
            push.append([x for f in forces[:1] for x in ((h - PUSH_M_PER_N * f).tolist(), h.tolist(), None)])
            words = [f"push {np.linalg.norm(f):.0f} N" for f in forces[:1]]
            note.append("; ".join(words + (["object moved"] if not np.allclose(poses[i], P0) else [])))
        return {"t": t.tolist(), "arm": arm, "points": [[now[s][i].tolist() for s in subs] for i in range(len(t))],
                "push": push, "note": note, "paths": [_xyz(self.world(s, r, ks, pose_ks)) for s in subs],
                "demos": self.demos_in(P0), "goals": [[_apply(P, self.shifts[s][None])[0].tolist() for P in poses]
                                                      for s in subs],
                "objects": [self.body(o, r, t, poses, fr) for o in self.objects]}


def _figure(subs: list[str], objects: list[Any]) -> tuple[Any, dict[str, Any]]:
    """The empty figure: one trace per part the player fills, and their indices."""
    import plotly.graph_objects as go

    fig = go.Figure()
    trace: dict[str, Any] = {"demos": [], "paths": [], "goals": [], "objects": []}

    def add(part: str, tr: Any) -> None:
        n = len(fig.data)
        if isinstance(trace.get(part), list):
            trace[part].append(n)
        else:
            trace[part] = n
        fig.add_trace(tr)

    for s in subs:
        add("demos", go.Scatter3d(x=[], y=[], z=[], mode="lines", name=f"{s}: demonstrations",
                                  line={"color": "rgb(150,150,150)", "width": 2}))
    for k, s in enumerate(subs):
        add("paths", go.Scatter3d(x=[], y=[], z=[], mode="lines", name=f"{s}: rollout",
                                  line={"color": _POINT_COLOURS[k % 5], "width": 4}))
    for k, s in enumerate(subs):
        add("goals", go.Scatter3d(x=[], y=[], z=[], mode="markers", name=f"{s}: goal",
                                  marker={"symbol": "diamond", "size": 5, "color": _POINT_COLOURS[k % 5]}))
    for o in objects:
        _, i, j, k_ = _mesh(o)
        add("objects", go.Mesh3d(x=[], y=[], z=[], i=i, j=j, k=k_, name=o.name, color=_ROLE_COLOURS[o.role],
                                 opacity=0.55 if o.role != "obstacle" else 0.7, showlegend=True, flatshading=True))
    arm = "rgb({},{},{})".format(*ARM_RGB)
    add("arm", go.Scatter3d(x=[], y=[], z=[], mode="lines+markers", name="Panda", line={"color": arm, "width": 14},
                            marker={"size": 3, "color": arm}))
    add("points", go.Scatter3d(x=[], y=[], z=[], mode="markers", name="control points now",
                               marker={"size": 4, "color": "black"}))
    add("push", go.Scatter3d(x=[], y=[], z=[], mode="lines", name="push on the hand",
                             line={"color": "rgb(220,0,0)", "width": 10}))
    fig.update_layout(scene={"xaxis_title": "x (m)", "yaxis_title": "y (m)", "zaxis_title": "z (m)",
                             "aspectmode": "data", "camera": {"eye": {"x": 1.4, "y": -1.4, "z": 0.8}}},
                      margin={"l": 0, "r": 0, "t": 10, "b": 0}, legend={"font": {"size": 10}}, uirevision="keep")
    return fig, trace


def robot_view(ro: Any, demos: Any, policy: Any, cfg: dict, label: str = "rollout") -> tuple[Any, dict, list[str]]:
    """The plotly figure (static parts and placeholders), the per-rollout animation data for
    :func:`rmpcli.report.interactive.player_html`, and the rollouts' names.

    The Panda (its links as solid segments, PyBullet's forward kinematics of the recorded joints) moving
    along a rollout, every control point's demonstrated and simulated path, the goals, the scene's bodies
    (the drawer at its current opening, a moved handle after its event, an added obstacle once it appears)
    and the pushes on the hand while they act. Everything is in the robot's base (world) frame, m. Frames:
    up to ``MAX_FRAMES`` per rollout, evenly spaced in the recorded samples up to the stop."""
    from rmpcli.sim.scene import Scene

    view = _View(ro, demos, policy, cfg)
    d = ro.data
    urdf = (policy.attrs.get("robot") or {}).get("urdf") if policy is not None else None
    rollouts, names = [], []
    with Scene([], np.eye(4), urdf=urdf) as sc:
        for r in range(len(d["q"])):
            one = view.rollout(sc, r)
            if one is None:
                continue
            rollouts.append(one)
            stop = float(d["stop_time"][r]) if "stop_time" in d else float(one["t"][-1])
            names.append(f"{label} {r} (demo {int(d['demo_index'][r])}): {d['stop_reason'][r]} at {stop:.1f} s")
    fig, trace = _figure(view.subs, view.objects)
    return fig, {"trace": trace, "rollouts": rollouts}, names
