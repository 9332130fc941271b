"""``rmp build-tree``: the tree YAML and the run's learned leaves compiled into one self-contained
``policy.h5`` (kind ``policy``; its layout: docs/artifacts.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.demos.views import goal_rule, mean_final_q
from rmpcli.errors import ConfigError, FitError
from rmpcli.inputs import plain
from rmpcli.learn.stored import learned_leaves
from rmpcli.learn.tree_tune import fine_tune_into
from rmpcli.policy import build_policy
from rmpcli.sim.obstacles import resolve_scene_obstacles
from rmpcli.stages.common import demo_facts, log, split, stage_path, subtasks
from rmpcli.stages.runner import Output
from rmpcli.stages.settings import tree_tune
from rmpcli.tree_spec import validate_tree_spec


def _model_and_spec(cfg: Any) -> tuple[Any, dict]:
    """The robot model and the tree spec with its scene obstacles resolved, validated without the subtasks."""
    from rmpcli.robots.panda import PandaModel, is_arm

    if not is_arm(cfg.robot.name):
        raise ConfigError(f"rmp build-tree compiles a robot policy: robot={cfg.robot.name} has none (robot=panda, fr3)")
    model = PandaModel.from_config(cfg.robot)
    spec_in = resolve_scene_obstacles(plain(cfg.tree), cfg.task.scene)  # {scene: NAME} -> its geometry
    validate_tree_spec(spec_in, control_points=model.point_names[: model.n_control_points], n_spheres=model.n_spheres,
                       subtasks=None)
    return model, spec_in


check = _model_and_spec  # a robot and a valid tree, before any file is read


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    model, spec_in = _model_and_spec(cfg)
    demos: Any = inputs.get("preprocess")
    pot, met = inputs.get("fit_potential"), inputs.get("fit_metric")
    subs = subtasks(demos) if met is not None else []
    spec = validate_tree_spec(spec_in, control_points=model.point_names[: model.n_control_points],
                              n_spheres=model.n_spheres, subtasks=subs)
    postures = [n for n, lf in (spec_in.get("leaves") or {}).items() if lf.get("type") == "posture"
                and lf.get("target", "demo_end") == "demo_end"]
    if postures:  # the mean final configuration (rad) of the demos every learned leaf uses, written into the spec
        end_q = mean_final_q(demos.data, subs or subtasks(demos))
    for name in postures:
        spec["leaves"][name]["target"] = list(end_q)
        log.info("build-tree[%s]: posture target = the demos' mean final configuration [%s] rad", name,
                 ", ".join(f"{v:.3f}" for v in spec["leaves"][name]["target"]))
    data: dict = {"urdf": model.urdf_text, "learned": {}}
    learned, meta, certs = learned_leaves(spec, demos, pot, met, data, bool(cfg.build_tree.allow_uncertified),
                                          stage_path(cfg, "fit_potential"))
    if demos is not None and "T_base_object" in demos.data:
        poses = np.asarray(demos.data["T_base_object"])
        q0 = np.stack([q[0] for q in split(demos.data["joints"]["q"], demos.data["joints"]["offsets"])])
        data["demos"] = demo_facts(demos, str(cfg.task.frame_point))
    else:
        poses, q0 = np.eye(4)[None], np.zeros((0, model.n_joints))
    data.update({"default_object_pose": poses[0], "object_poses": poses, "start_q": q0})
    if not data["learned"]:  # a hand-designed tree
        del data["learned"]
    meta_ft: dict = {}
    if learned and cfg.build_tree.fit.enabled:  # the learned leaves fine-tuned together, through the tree
        learned, meta_ft = fine_tune_into(tree_tune(cfg), demos, learned, meta, data,
                                          lambda parts: build_policy(spec, model, parts, poses[0]), q0, poses)
    policy = build_policy(spec, model, learned, poses[0])  # compile once here: errors surface now
    if len(q0):
        qdd = policy(q0[:1], np.zeros((1, model.n_joints)))
        if not bool(np.isfinite(qdd).all()):
            raise FitError("build-tree: the compiled policy gives a non-finite acceleration at the first demo start")
    attrs = {"task": cfg.task.name, "spec": spec, "robot": plain(cfg.robot), "learned": meta, "certificates": certs,
             **meta_ft, "leaves": policy.leaf_names, **({"goal_rule": goal_rule(demos)} if learned else {})}
    return Output(attrs, data, notes=[f"build-tree: {len(policy.leaf_names)} leaves ({len(learned)} learned) -> "
                                      f"{stage_path(cfg, 'build_tree')}"])

