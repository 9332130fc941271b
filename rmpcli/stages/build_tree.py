"""``rmp build-tree``: compile the tree YAML + the run's learned artifacts into ``policy.h5``.

Layout (kind ``policy``): ``urdf`` (str) the robot's URDF text; ``default_object_pose``
(4, 4) T_base_object; ``object_poses`` (K, 4, 4) the demonstrations' object poses;
``start_q`` (K, 7) rad, the demonstrations' start configurations; per learned leaf
``learned/<leaf>/{centers (T,3) m, biases (T,) m, tilt (3,), goal_shift (3,) m, metric/...}`` and, with
``metric.warp.type=residual``, ``learned/<leaf>/warp/{centers (K,3) m, weights (K,3) m, length () m}``.
attrs: ``spec`` the validated tree spec, ``robot`` the robot config, ``learned`` {leaf: sigma,
eta, gain (m/s²), damping (1/s), metric_arch, subtask}, ``certificates`` {leaf: {...}}.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.demos.tasks import mean_speed
from rmpcli.demos.views import goal_rule, learning_view, mean_final_q
from rmpcli.errors import ConfigError, FitError
from rmpcli.inputs import plain
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.learn.stored import leaf_certificate
from rmpcli.policy import LearnedParts, build_policy
from rmpcli.sim.obstacles import resolve_scene_obstacles
from rmpcli.stages.common import demo_facts, demo_goal, log, new_artifact, read_input, split, stage_path, subtasks
from rmpcli.stages.tree_fit import fine_tune_into
from rmpcli.tree_spec import validate_tree_spec


def run(cfg: Any, force: bool = False) -> Path:
    from rmpcli.robots.panda import PandaModel, is_arm

    out = stage_path(cfg, "build_tree")
    ensure_outputs_free([out], force)
    if not is_arm(cfg.robot.name):
        raise ConfigError(f"rmp build-tree compiles a robot policy: robot={cfg.robot.name} has none (robot=panda, fr3)")
    model = PandaModel.from_config(cfg.robot)
    spec_in = resolve_scene_obstacles(plain(cfg.tree), cfg.task.scene)  # {scene: NAME} -> its geometry
    cps = model.point_names[: model.n_control_points]
    validate_tree_spec(spec_in, control_points=cps, n_spheres=model.n_spheres, subtasks=None)  # before any I/O
    learned_kinds = [n for n, lf in (spec_in.get("leaves") or {}).items() if lf.get("type") == "learned"]
    postures = [n for n, lf in (spec_in.get("leaves") or {}).items() if lf.get("type") == "posture"
                and lf.get("target", "demo_end") == "demo_end"]
    src, psrc, msrc = (stage_path(cfg, s) for s in ("preprocess", "fit_potential", "fit_metric"))
    inputs: list[Path] = []
    demos: Any = None
    pot: Any = None
    met: Any = None
    subs: list[str] = []
    if learned_kinds:
        demos, pot, met = read_input(cfg, "preprocess"), read_input(cfg, "fit_potential"), read_input(cfg, "fit_metric")
        subs = subtasks(demos)
        inputs = [src, psrc, msrc]
    if postures and demos is None:
        demos, inputs = read_input(cfg, "preprocess"), [src]
    spec = validate_tree_spec(spec_in, control_points=cps, n_spheres=model.n_spheres, subtasks=subs)
    if postures:  # the mean final configuration (rad) of the demos every learned leaf uses, written into the spec
        end_q = mean_final_q(demos.data, subs or subtasks(demos))
    for name in postures:
        spec["leaves"][name]["target"] = list(end_q)
        log.info("build-tree[%s]: posture target = the demos' mean final configuration [%s] rad", name,
                 ", ".join(f"{v:.3f}" for v in spec["leaves"][name]["target"]))
    learned: dict[str, LearnedParts] = {}
    data: dict = {"urdf": model.urdf_text, "learned": {}}
    meta: dict = {}
    certs: dict = {}
    meta_ft: dict = {}
    for name, leaf in spec["leaves"].items():
        if leaf["type"] != "learned":
            continue
        s = leaf["subtask"]
        certs[name] = leaf_certificate(pot, met, s, f"tree.leaves.{name}", bool(cfg.build_tree.allow_uncertified))
        sub = demos.data["subtasks"][s]
        goal_shift = demo_goal(sub)  # (3,) m, object frame
        speed = mean_speed(learning_view(demos, s).demos.data, s) if leaf["speed"] == "auto" else float(leaf["speed"])
        log.info("build-tree[%s]: speed %.3g m/s (%s), gain %.3g m/s² at damping %g 1/s", name, speed,
                 "auto: the demos' mean path length / duration" if leaf["speed"] == "auto" else "set",
                 float(leaf["damping"]) * speed, float(leaf["damping"]))
        fit = pot.attrs["fit"][s]
        arch = met.attrs["architecture"][s]
        marr = None if arch["type"] == "identity" else {k: v for k, v in met.data["subtasks"][s].items()
                                                        if k in ("layers", "shift", "scale")}
        psub = pot.data["subtasks"][s]
        dim = int(np.asarray(psub["centers"]).shape[1])
        if dim != 3:
            raise ConfigError(f"tree.leaves.{name}: learned leaf {s!r} is {dim}-D ({psrc}) but control point "
                              f"{s!r} is 3-D: dimension mismatch")
        warp = met.data["subtasks"][s].get("warp")
        warp = None if warp is None else dict(warp)
        parts = LearnedParts(psub["centers"], psub["biases"], psub["tilt"], float(fit["sigma"]), float(fit["eta"]),
                             arch, marr, float(leaf["damping"]) * speed, float(leaf["damping"]), goal_shift, warp)
        learned[name] = parts
        data["learned"][name] = {"centers": parts.centers, "biases": parts.biases, "tilt": parts.tilt,
                                 "goal_shift": goal_shift, **({"metric": marr} if marr is not None else {}),
                                 **({"warp": warp} if warp is not None else {})}
        meta[name] = {"subtask": s, "sigma": parts.sigma, "eta": parts.eta, "gain": parts.gain,
                      "damping": parts.damping, "metric_arch": arch, "warp": "none" if warp is None else "residual"}
    if demos is not None and "T_base_object" in demos.data:
        poses = np.asarray(demos.data["T_base_object"])
        q0 = np.stack([q[0] for q in split(demos.data["joints"]["q"], demos.data["joints"]["offsets"])])
        data["demos"] = demo_facts(demos, str(cfg.task.frame_point))
    else:
        poses, q0 = np.eye(4)[None], np.zeros((0, model.n_joints))
    data.update({"default_object_pose": poses[0], "object_poses": poses, "start_q": q0})
    if learned and cfg.build_tree.fit.enabled:  # the learned leaves fine-tuned together, through the tree
        learned, meta_ft = fine_tune_into(cfg, demos, learned, meta, data,
                                          lambda parts: build_policy(spec, model, parts, poses[0]), q0, poses)
    policy = build_policy(spec, model, learned, poses[0])  # compile once here: errors surface now
    if len(q0):
        qdd = policy(q0[:1], np.zeros((1, model.n_joints)))
        if not bool(np.isfinite(qdd).all()):
            raise FitError("build-tree: the compiled policy gives a non-finite acceleration at the first demo start")
    robot = plain(cfg.robot)
    attrs = {"task": cfg.task.name, "spec": spec, "robot": robot, "learned": meta, "certificates": certs, **meta_ft,
             "leaves": policy.leaf_names, **({"goal_rule": goal_rule(demos)} if learned else {})}
    write_artifact(out, new_artifact("policy", cfg, inputs, attrs, data), force=force)
    log.info("build-tree: %d leaves (%d learned) -> %s", len(policy.leaf_names), len(learned), out)
    return out
