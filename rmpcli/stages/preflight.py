"""Every config rule across sections, checked before any stage runs (``rmp run`` and each stage command);
the per-field rules are :func:`rmpcli.config.rules.validate`'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.robots.panda import is_arm


def preflight(cfg: Any) -> None:
    """Raise ConfigError (one line) on the first rule broken; robot runs of joint-space tasks only
    (point tasks have no tree, scene or robot rates; point demonstrations with robot=panda are
    refused by the stages themselves, naming the mismatch)."""
    if not is_arm(cfg.robot.name) or cfg.task.source != "franka":
        return
    from rmpcli.inputs import plain
    from rmpcli.robots.panda import PandaModel
    from rmpcli.sim.obstacles import resolve_scene_obstacles
    from rmpcli.sim.scene import parse_task_objects
    from rmpcli.sim.settings import parse_events, steps_per
    from rmpcli.sim.starts import robot_starts
    from rmpcli.tree_spec import validate_tree_spec

    sc = cfg.simulate
    for key in ("learned_rate", "hand_rate", "check_rate"):
        steps_per(getattr(sc, key), sc.dt, f"simulate.{key}")
    objects = parse_task_objects(cfg.task.scene)
    model = PandaModel.from_config(cfg.robot)
    tree = resolve_scene_obstacles(plain(cfg.tree), cfg.task.scene)  # {scene: NAME} -> that body's geometry
    spec = validate_tree_spec(tree, control_points=model.point_names[: model.n_control_points],
                              n_spheres=model.n_spheres, subtasks=None)
    parse_events(sc, np.eye(4)[None], np.ones(1), spec.get("obstacles") or {})
    if sc.starts == "explicit":
        robot_starts(sc, np.zeros((1, model.n_joints)), np.ones(1), model.lower, model.upper, int(cfg.seed))
    if sc.mode == "dynamics":
        from rmpcli.sim.articulated import parse_articulated
        from rmpcli.sim.pushes import parse_pushes

        parse_articulated(cfg.task.articulated or {}, [o.name for o in objects])
        parse_pushes(sc.pushes)
