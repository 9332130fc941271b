"""The report's figures (matplotlib, Agg backend; PyBullet snapshots): each adds PNG bytes to a
:class:`Figures` collection that :func:`rmpcli.report.html.build_report` embeds and writes.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.io import read_artifact
from rmpcli.robots.panda import is_arm
from rmpcli.stages.common import STAGE_FILES, STAGE_KIND, split


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


class Figures:
    """Collects (title, PNG bytes, file name): the figures :func:`rmpcli.report.html.build_report` embeds.

    - demonstrations vs reproductions per control point in the object frame (goal at the origin;
      3-D view and the three planar projections for 3-D points, the plane for 2-D ones); robot runs
      add the hand drawn as the triangle through its three points at a few moments;
    - 2-D leaves (LASA, user 2-D demos): the learned vector field (the acceleration direction at
      rest, -M⁻¹∇Φ) with the demonstrations, and the metric M drawn as ellipses;
    - the Lyapunov energy over time; robot runs add joint-limit margin and obstacle clearance over time;
    - robot runs: PyBullet snapshots (TinyRenderer, offscreen) of the first rollout at 4 moments, and
      in a dynamics run the articulations' openings and the torques.
    """

    def __init__(self) -> None:
        self.items: list[tuple[str, bytes, str]] = []

    def add(self, fig: Any, title: str, name: str) -> None:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
        _plt().close(fig)
        self.items.append((title, buf.getvalue(), name))


def load_stage(run: Path, stage: str):
    path = run.joinpath(*STAGE_FILES[stage])
    return read_artifact(path, STAGE_KIND[stage]) if path.is_file() else None


def demo_paths(demos: Any, s: str, goal_shift: np.ndarray | None) -> list[np.ndarray]:
    sub = demos.data["subtasks"][s]
    paths = split(sub["raw_x"], sub["raw_offsets"])
    if goal_shift is None:
        return paths
    return [p + sub["shift"][i] - goal_shift for i, p in enumerate(paths)]


def rollout_paths(ro: Any, s: str) -> list[np.ndarray]:
    x = np.asarray(ro.data["subtasks"][s]["x"])
    return [xi[np.isfinite(xi).all(1)] for xi in x]


def paths_figure(figs: Figures, s: str, demos: list[np.ndarray], repro: list[np.ndarray], unit: str,
                  triangles: list[np.ndarray] | None = None) -> None:
    plt = _plt()
    dim = demos[0].shape[1]
    if dim == 2:
        fig, ax = plt.subplots(figsize=(5, 4.5))
        for i, p in enumerate(demos):
            ax.plot(p[:, 0], p[:, 1], color="0.6", lw=1, label="demonstrations" if i == 0 else None)
        for i, p in enumerate(repro):
            ax.plot(p[:, 0], p[:, 1], color="C0", lw=1.5, label="reproductions" if i == 0 else None)
            ax.plot(*p[0], "o", color="C0", ms=3)
        ax.plot(0, 0, "k*", ms=10, label="goal")
        ax.set_xlabel(f"x ({unit})")
        ax.set_ylabel(f"y ({unit})")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
        figs.add(fig, f"{s}: demonstrations vs reproductions", f"paths_{s}.png")
        return
    fig = plt.figure(figsize=(15, 3.8))
    grid = fig.add_gridspec(1, 4, width_ratios=[1.3, 1, 1, 1], wspace=0.38, left=0.02, right=0.99)
    ax3 = fig.add_subplot(grid[0], projection="3d")
    ax3.set_box_aspect(None, zoom=0.78)  # room inside its own panel for the z label
    for p in demos:
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color="0.6", lw=0.8)
    for p in repro:
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color="C0", lw=1.2)
    for tri in triangles or []:
        closed = np.vstack([tri, tri[:1]])
        ax3.plot(closed[:, 0], closed[:, 1], closed[:, 2], color="C3", lw=1)
    ax3.set_title("3-D", fontsize=9)
    for axis, name in zip((ax3.set_xlabel, ax3.set_ylabel, ax3.set_zlabel), "xyz", strict=True):
        axis(f"{name} ({unit})", fontsize=8)
    for k, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
        ax = fig.add_subplot(grid[k + 1])
        for i, p in enumerate(demos):
            ax.plot(p[:, a], p[:, b], color="0.6", lw=0.8, label="demonstrations" if i == 0 else None)
        for i, p in enumerate(repro):
            ax.plot(p[:, a], p[:, b], color="C0", lw=1.2, label="reproductions" if i == 0 else None)
        for j, tri in enumerate(triangles or []):
            closed = np.vstack([tri, tri[:1]])
            label = "hand (3 points)" if j == 0 and k == 0 else None
            ax.plot(closed[:, a], closed[:, b], color="C3", lw=1, label=label)
        ax.plot(0, 0, "k*", ms=8)
        ax.set_xlabel(f"{'xyz'[a]} ({unit})")
        ax.set_ylabel(f"{'xyz'[b]} ({unit})")
        ax.set_aspect("equal", adjustable="datalim")
        if k == 0:
            ax.legend(fontsize=6)
    figs.add(fig, f"{s}: demonstrations vs reproductions (object frame, goal at the origin)", f"paths_{s}.png")


def field_figure(figs: Figures, s: str, pot_art: Any, met_art: Any, demos: list[np.ndarray], unit: str) -> None:
    from rmpcli.learn.stored import load_metric, load_potential

    plt = _plt()
    pot = load_potential(pot_art, s)
    metric = load_metric(met_art, s) if met_art is not None else None
    allp = np.concatenate(demos)
    lo, hi = allp.min(0), allp.max(0)
    pad = 0.15 * (hi - lo)
    gx, gy = np.meshgrid(np.linspace(lo[0] - pad[0], hi[0] + pad[0], 40),
                         np.linspace(lo[1] - pad[1], hi[1] + pad[1], 40))
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    g = pot.grad(pts)
    a = -np.linalg.solve(metric.M(pts), g[..., None])[..., 0] if metric is not None else -g
    fig, ax = plt.subplots(figsize=(5.5, 4.8))
    ax.streamplot(gx, gy, a[:, 0].reshape(gx.shape), a[:, 1].reshape(gx.shape), color="C0", density=1.2,
                  linewidth=0.6, arrowsize=0.7)
    for p in demos:
        ax.plot(p[:, 0], p[:, 1], color="k", lw=1)
    if metric is not None:  # ellipses x(θ) = c + r·L⁻ᵀ[cos θ, sin θ]: the unit ball of the norm ẋᵀMẋ
        from matplotlib.patches import Polygon

        th = np.linspace(0, 2 * np.pi, 40)
        circle = np.stack([np.cos(th), np.sin(th)])
        centers = np.concatenate(demos)[:: max(1, len(allp) // 40)]
        Ms = metric.M(centers)
        r = 0.04 * float(np.max(hi - lo))
        for c, Mi in zip(centers, Ms, strict=True):
            w, v = np.linalg.eigh(Mi)
            shape = v @ np.diag(1 / np.sqrt(w / w.max())) @ circle  # relative: longest axis = r
            ax.add_patch(Polygon((c[:, None] + r * shape / np.abs(shape).max()).T, closed=True, fill=False,
                                 ec="C3", lw=0.6))
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("learned field (acceleration at rest) and metric ellipses", fontsize=9)
    figs.add(fig, f"{s}: learned vector field and metric", f"field_{s}.png")


def event_times(ro: Any) -> list[tuple[float, str]]:
    """(time s, kind) of every event of every rollout: pushes, moved objects, added obstacles."""
    d = ro.data
    pushes, ev = d.get("pushes") or {}, d.get("events") or {}
    out = [(float(t), "push") for t in np.asarray(pushes.get("start", []))]
    out += [(float(t), str(k).replace("_", " ")) for t, k in zip(np.asarray(ev.get("time", [])),
                                                                 np.asarray(ev.get("kind", [])), strict=True)]
    return sorted(set(out))


def mark_events(axes: Any, marks: list[tuple[float, str]]) -> None:
    """A dashed vertical line at each event on every time axis (legend: one entry per kind)."""
    colours = {"push": "C3", "move object": "C4", "add obstacle": "C1"}
    for ax in np.ravel(axes):
        seen: set[str] = set()
        for t, kind in marks:
            ax.axvline(t, color=colours.get(kind, "k"), ls="--", lw=0.8,
                       label=None if kind in seen else kind)
            seen.add(kind)
        if marks:
            ax.legend(fontsize=7)


def time_figures(figs: Figures, ro: Any, policy: Any) -> None:
    plt = _plt()
    t = np.asarray(ro.data["t"])
    subs = list(ro.attrs["subtasks"])
    energy = np.asarray(ro.data["subtasks"][subs[0]]["energy"])  # (R, S)
    robot = is_arm(ro.attrs.get("robot"))
    clear = np.asarray(ro.data.get("clearance", np.zeros((0, 0, 0))))
    names = list(ro.attrs.get("obstacles", []))
    with_clearance = bool(clear.size and names)
    n = (2 + with_clearance) if robot else 1
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.2), squeeze=False, layout="constrained")
    ax = axes[0, 0]
    for e in energy:
        ax.semilogy(t[: len(e)], np.where(e > 0, e, np.nan), lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("Lyapunov energy")
    ax.set_title("energy (non-increasing)", fontsize=9)
    if robot:
        q = np.asarray(ro.data["q"])
        lo = np.asarray(policy.attrs["robot"]["lower"]) if policy is not None else -np.inf
        hi = np.asarray(policy.attrs["robot"]["upper"]) if policy is not None else np.inf
        margin = np.minimum(q - lo, hi - q).min(-1)  # (R, S) rad
        ax = axes[0, 1]
        for m in margin:
            ax.plot(t[: len(m)], m * 1e3, lw=0.8)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("min joint-limit margin (mrad)")
        ax.set_title("joint limits", fontsize=9)
        if with_clearance:  # no panel where there is no obstacle
            ax = axes[0, 2]
            for r in range(clear.shape[0]):
                for k, name in enumerate(names):
                    ax.plot(t[: clear.shape[1]], clear[r, :, k] * 1e3, lw=0.8, label=name if r == 0 else None)
            ax.axhline(0, color="k", lw=0.8)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("clearance (mm)")
            ax.set_title("obstacle clearance (PyBullet)", fontsize=9)
            ax.legend(fontsize=7)
    marks = event_times(ro) if robot else []
    mark_events(axes, marks)
    title = "energy and joint-limit margin over time" + (", obstacle clearance" if with_clearance else "")
    figs.add(fig, title + " (dashed: events)" * bool(marks), "time.png")


_FOV_DEG = 40.0


def snapshot_camera(q: np.ndarray, scene: Any, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera eye and target (3,) m, world frame, that frame the whole rollout and the scene.

    The points framed: the robot's link origins over the rollout's joint states ``q`` (T, 7) rad, the
    base, and the scene objects' centres (``pose``: (4, 4) object pose, m). The camera looks at their
    bounding box centre from the side — horizontally at right angles to the line from the base to the
    objects, so that robot and object stand side by side — 20° above, at the distance where the
    box's largest extent fills ~80 % of the field of view."""
    found = [np.zeros(3)]
    for k in np.linspace(0, len(q) - 1, min(len(q), 12)).astype(int):
        scene.set_q(q[k])
        found += scene.link_positions()
    scene.place_objects(pose)
    centres = [scene.pose(o.name)[:3, 3] for o in scene.objects]
    pts = np.asarray(found + centres)
    lo, hi = pts.min(0), pts.max(0)
    target = 0.5 * (lo + hi)
    ahead = (np.mean(centres, axis=0) if centres else target)[:2]
    ahead = ahead / (np.linalg.norm(ahead) or 1.0)
    side = np.array([-ahead[1], ahead[0]])
    elev = np.radians(20.0)
    direction = np.array([side[0] * np.cos(elev), side[1] * np.cos(elev), np.sin(elev)])
    extent = float(np.max(hi - lo)) + 0.3  # m, a margin for the links' bodies around their origins
    dist = 0.5 * extent / np.tan(np.radians(_FOV_DEG) / 2) / 0.8
    return target + dist * direction, target


def dynamics_figure(figs: Figures, ro: Any) -> None:
    """Dynamics runs: each articulation's opening (mm) over time beside the gripper's distance to
    its goal (mm), the joint tracking error (rad) and the applied torque of the most loaded joint
    relative to its limit."""
    objects = ro.data.get("objects") or {}
    plt = _plt()
    t = np.asarray(ro.data["t"])
    n = 3 + bool(objects)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.0), layout="constrained")
    k = 0
    for name, obj in objects.items():
        for r, qo in enumerate(np.asarray(obj["q"])):
            axes[k].plot(t, qo * 1e3, lw=1, label=f"rollout {r}" if r < 6 else None)
        axes[k].set_title(f"{name}: opening (0 = closed)", fontsize=9)
        axes[k].set_ylabel("opening (mm)")
    k += bool(objects)
    x = np.asarray(ro.data["subtasks"]["gripper"]["x"]) if "gripper" in ro.data["subtasks"] else None
    if x is not None:
        for r in range(len(x)):
            axes[k].plot(t, np.linalg.norm(x[r], axis=-1) * 1e3, lw=1)
        axes[k].set_title("gripper: distance to its goal", fontsize=9)
        axes[k].set_ylabel("distance (mm)")
    dyn = ro.data["dynamics"]
    for e in np.asarray(dyn["tracking_error"]):
        axes[k + 1].semilogy(t, np.maximum(e, 1e-9), lw=1)
    axes[k + 1].set_title("tracking error max_j |q − q_desired|", fontsize=9)
    axes[k + 1].set_ylabel("rad")
    limit = np.asarray(ro.attrs["controller"]["torque_limit"])
    for tau in np.asarray(dyn["tau_applied"]):
        axes[k + 2].plot(t, np.abs(tau / limit).max(axis=-1), lw=1)
    axes[k + 2].set_title("applied torque / limit, most loaded joint", fontsize=9)
    axes[k + 2].set_ylim(0, 1.05)
    for ax in axes:
        ax.set_xlabel("t (s)")
    mark_events(axes, event_times(ro))
    figs.add(fig, "dynamics: the drawer, the hand, tracking and torques over time", "dynamics.png")


def snapshots_figure(figs: Figures, run: Path, ro: Any, policy: Any, cfg_yaml: str) -> None:
    """PyBullet TinyRenderer images of rollout 0 at 4 moments (robot runs)."""
    import yaml

    from rmpcli.sim.obstacles import obstacle_objects
    from rmpcli.sim.scene import Scene, parse_task_objects

    cfg = yaml.safe_load(cfg_yaml) or {}
    objects = parse_task_objects((cfg.get("task") or {}).get("scene") or {})
    objects += obstacle_objects(policy.attrs["spec"].get("obstacles", {})) if policy is not None else []
    q = np.asarray(ro.data["q"])[0]
    keep = np.flatnonzero(np.isfinite(q).all(1))
    if not len(keep):
        return
    plt = _plt()
    pose0 = np.asarray(ro.data["object_pose_start"])[0]
    pose1 = np.asarray(ro.data["object_pose_end"])[0]
    t = np.asarray(ro.data["t"])
    moments = np.unique(np.linspace(0, keep[-1], 4).astype(int))
    fig, axes = plt.subplots(1, len(moments), figsize=(3.2 * len(moments), 3.0), squeeze=False)
    urdf = (policy.attrs.get("robot") or {}).get("urdf") if policy is not None else None
    arts, openings = [], {}
    if ro.attrs.get("mode") == "dynamics":  # show the drawer as open as it was at each moment
        from rmpcli.sim.articulated import parse_articulated

        spec = {k: {kk: vv for kk, vv in v.items() if kk != "opening"} for k, v in
                (ro.attrs.get("articulated") or {}).items()}
        arts = parse_articulated(spec, [o.name for o in objects])
        openings = {a: np.asarray(ro.data["objects"][a]["q"])[0] for a in spec}
    with Scene(objects, pose0, urdf=urdf, dynamics=bool(arts), articulations=arts) as sc:
        c = sc.client
        eye, target = snapshot_camera(q[keep], sc, pose0)
        view = c.computeViewMatrix(cameraEyePosition=eye.tolist(), cameraTargetPosition=target.tolist(),
                                   cameraUpVector=[0, 0, 1])
        proj = c.computeProjectionMatrixFOV(fov=_FOV_DEG, aspect=1.0, nearVal=0.05, farVal=8.0)
        for ax, k in zip(axes[0], moments, strict=True):
            sc.set_q(q[k])
            sc.place_objects(pose0 if k == moments[0] else pose1)  # a moved object: shown at its final pose
            for a, series in openings.items():
                sc.set_joint_position(a, float(series[k]))
            w, h, rgb, _, _ = c.getCameraImage(320, 320, viewMatrix=view, projectionMatrix=proj,
                                               renderer=c.ER_TINY_RENDERER)[:5]
            img = np.reshape(np.asarray(rgb, dtype=np.uint8), (h, w, 4))[:, :, :3]
            ax.imshow(img)
            ax.set_title(f"t = {t[k]:.1f} s", fontsize=9)
            ax.axis("off")
    figs.add(fig, "PyBullet snapshots of rollout 0 (TinyRenderer)", "snapshots.png")


def fine_tune_figure(figs: Figures, policy: Any) -> None:
    """``build_tree.fit``: the fine-tune's loss and its windows' path error per update (mm), and its outcome."""
    hist = (policy.data.get("fine_tune") or {}) if policy is not None else {}
    rec = policy.attrs.get("fine_tune") if policy is not None else None
    if not rec or "loss_history" not in hist or not len(hist["loss_history"]):
        return
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.0, 3.0), layout="constrained")
    ax.plot(np.asarray(hist["loss_history"]) * 1e3, lw=1.2, label="loss")
    ax.plot(np.asarray(hist["path_error_history"]) * 1e3, lw=1.2, label="path error of the windows")
    ax.set_xlabel("update")
    ax.set_ylabel("mm")
    ax.legend(fontsize=8)
    b, a = rec["before"], rec["after"]
    ax.set_title(f"{'kept' if rec['kept'] else 'not kept'}: DTW per point from the demo starts "
                 f"{b['dtw_per_point'] * 1e3:.1f} → {a['dtw_per_point'] * 1e3:.1f} mm; "
                 f"{rec['time_per_update_s']:.2f} s per update", fontsize=8)
    figs.add(fig, "fine-tune through the tree: loss per update", "fine_tune.png")
