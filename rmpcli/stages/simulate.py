"""``rmp simulate`` (``robot=point``): roll out the learned leaf from each demo's start.

The point robot's root is the subtask space itself, so system (1) is integrated directly:
a = -M⁻¹(k∇Φ + ξ_M) - γ_d ẋ. Layout (kind ``rollouts``): ``t`` (S,) s; per subtask
``subtasks/s/x`` (R, S, m) positions (subtask unit, goal at the origin), ``xd`` (R, S, m)
unit/s, ``energy`` (R, S) the Lyapunov function ½ẋᵀMẋ + kΦ; ``demo_index`` (R,) the demo
each rollout starts from; ``horizon`` (R,) s, the simulated time that counts for rollout r
(horizon_factor × its demo's duration); ``stop_reason`` (R,) str.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from rmpcli.io import ensure_outputs_free, read_artifact, write_artifact
from rmpcli.progress import progress_bar
from rmpcli.rmp.learned import LearnedLeaf
from rmpcli.sim.point import rollout
from rmpcli.stages.common import log, new_artifact, split, stage_path, subtasks
from rmpcli.stages.fit_metric import load_metric
from rmpcli.stages.fit_potential import load_potential


def run(cfg: Any, force: bool = False) -> Path:
    src = stage_path(cfg, "preprocess")
    psrc, msrc = stage_path(cfg, "fit_potential"), stage_path(cfg, "fit_metric")
    out = stage_path(cfg, "simulate")
    ensure_outputs_free([out], force)
    if cfg.robot.name == "panda":
        return _run_robot(cfg, out, force)
    demos = read_artifact(src, "demos")
    pot_art = read_artifact(psrc, "potential")
    met_art = read_artifact(msrc, "metric")
    sc = cfg.simulate
    torch.set_num_threads(1)
    n_demos = len(demos.data["demo_names"])
    idx = np.arange(n_demos if sc.max_starts is None else min(n_demos, int(sc.max_starts)))
    durations = np.asarray(demos.data["duration"])[idx]
    horizon = sc.horizon_factor * durations
    n_steps = int(np.ceil(horizon.max() / sc.dt))
    gains: dict[str, float] = {}
    data: dict = {"subtasks": {}, "demo_index": idx, "horizon": horizon}
    reasons = np.array(["timeout"] * len(idx), dtype=object)
    t = None
    for s in subtasks(demos):
        sub = demos.data["subtasks"][s]
        starts = np.stack([p[0] for p in split(sub["raw_x"], sub["raw_offsets"])])[idx]
        if sc.speed == "auto":  # the demos' mean speed in this subtask space
            lengths = sub.get("path_length", demos.data["path_length"])
            speed = float(np.mean(np.asarray(lengths) / np.asarray(demos.data["duration"])))
        else:
            speed = float(sc.speed)
        gain = gains[s] = sc.damping * speed
        leaf = LearnedLeaf(load_potential(pot_art, s), load_metric(met_art, s), gain=gain, damping=sc.damping)
        scale = float(np.abs(sub["raw_x"]).max())
        with progress_bar(f"simulate [{s}]", n_steps) as advance:
            ro = rollout(leaf.accel, starts, dt=sc.dt, n_steps=n_steps, energy=leaf.energy,
                         record_every=sc.record_every, diverge_radius=1e3 * scale, progress=advance)
        t = ro.t
        data["subtasks"][s] = {"x": ro.x.transpose(1, 0, 2), "xd": ro.xd.transpose(1, 0, 2),
                               "energy": ro.energy.T}
        for r, why in enumerate(ro.stop_reason):
            if why != "timeout":
                reasons[r] = why
        log.info("simulate[%s]: %d rollouts x %d steps (dt=%g s, gain %.3g, damping %.3g)", s, len(idx),
                 n_steps, sc.dt, gain, sc.damping)
    data["t"] = t
    data["stop_reason"] = reasons.astype(str)
    attrs = {"task": demos.attrs["task"], "subtasks": subtasks(demos), "robot": "point",
             "space": "subtask", "demo_robot": demos.attrs.get("robot", "point"), "dt": sc.dt,
             "gain": gains, "damping": sc.damping, "units": demos.attrs["units"]}
    write_artifact(out, new_artifact("rollouts", cfg, [src, psrc, msrc], attrs, data), force=force)
    return out


def _run_robot(cfg: Any, out: Path, force: bool) -> Path:
    """Whole-robot rollouts of the compiled policy (kinematic: q̈ integrated in torch).

    Extra layout for ``robot=panda``: ``q``, ``qd`` (R, S, 7) rad, rad/s; ``joint_margin``
    (R,) rad, the smallest distance to a joint limit over the rollout; per subtask ``x`` (R, S, 3)
    m in the learned leaf's frame (object frame shifted by the leaf's goal, so the goal is the
    origin); attrs ``goal_shift`` {subtask: (3,) m}.
    """
    from rmpcli.policy import load_policy

    src, tsrc = stage_path(cfg, "preprocess"), stage_path(cfg, "build_tree")
    demos = read_artifact(src, "demos")
    pol_art = read_artifact(tsrc, "policy")
    policy = load_policy(tsrc)
    sc = cfg.simulate
    torch.set_num_threads(1)
    q0 = np.asarray(pol_art.data["start_q"])
    idx = np.arange(len(q0) if sc.max_starts is None else min(len(q0), int(sc.max_starts)))
    horizon = sc.horizon_factor * np.asarray(demos.data["duration"])[idx]
    n_steps = int(np.ceil(horizon.max() / sc.dt))
    poses = np.asarray(pol_art.data["object_poses"])[idx]
    policy.set_object_pose(np.repeat(poses, 1, axis=0) if len(poses) == len(idx) else poses[0])
    with progress_bar("simulate [panda]", n_steps) as advance:
        ro = rollout(lambda q, qd: policy.tree.evaluate(q, qd), q0[idx], dt=sc.dt, n_steps=n_steps,
                     energy=policy.tree.energy, record_every=sc.record_every, diverge_radius=50.0, progress=advance)
    model = policy.model
    lower, upper = model.lower.numpy(), model.upper.numpy()
    q = ro.x.transpose(1, 0, 2)  # (R, S, 7)
    margin = np.minimum(q - lower, upper - q).min(axis=(1, 2))
    data: dict = {"subtasks": {}, "demo_index": idx, "horizon": horizon, "t": ro.t, "q": q,
                  "qd": ro.xd.transpose(1, 0, 2), "joint_margin": margin}
    shifts = {}
    with torch.no_grad():
        pts, _, _ = model.forward(torch.as_tensor(q.reshape(-1, 7), dtype=model.dtype))
    pts = pts.numpy().reshape(q.shape[0], q.shape[1], -1, 3)
    for name, meta in pol_art.attrs["learned"].items():
        s = meta["subtask"]
        k = model.point_names.index(s)
        gshift = np.asarray(pol_art.data["learned"][name]["goal_shift"])
        R, t = poses[:, :3, :3], poses[:, :3, 3]
        y = np.einsum("rji,rsj->rsi", R, pts[:, :, k] - t[:, None]) - gshift
        data["subtasks"][s] = {"x": y, "xd": np.zeros_like(y), "energy": ro.energy.T}
        shifts[s] = gshift.tolist()
    reasons = np.array(ro.stop_reason)
    reasons[(reasons == "timeout") & (margin < 0)] = "limit"
    data["stop_reason"] = reasons.astype(str)
    attrs = {"task": demos.attrs["task"], "subtasks": list(data["subtasks"]), "robot": "panda",
             "space": "joint", "dt": sc.dt, "units": demos.attrs["units"], "goal_shift": shifts,
             "integration": "kinematic (torch), no pybullet"}
    write_artifact(out, new_artifact("rollouts", cfg, [src, tsrc], attrs, data), force=force)
    log.info("simulate[panda]: %d rollouts x %d steps, min joint margin %.3f rad", len(idx), n_steps, margin.min())
    return out
