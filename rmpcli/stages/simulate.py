"""``rmp simulate``: the learned leaves rolled out in their own spaces (``robot=point``,
:func:`rmpcli.sim.rollouts.point_rollouts`) or the compiled policy in PyBullet scenes (``robot=panda, fr3``,
:func:`rmpcli.sim.rollouts.robot_rollouts`); kind ``rollouts`` (docs/artifacts.md).
"""

from __future__ import annotations

from typing import Any

from rmpcli.robots.panda import is_arm
from rmpcli.sim.rollouts import World, point_rollouts, robot_rollouts
from rmpcli.sim.scene import scene_urdf
from rmpcli.stages.common import stage_path
from rmpcli.stages.runner import Output
from rmpcli.stages.settings import leaf_run


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    if is_arm(cfg.robot.name):
        pol_art = inputs["build_tree"]
        facts = pol_art.data["demos"]  # durations, goal shifts, frame-point paths (policy.h5 is self-contained)
        world = World(scene=cfg.task.scene, articulated=cfg.task.articulated, frame_point=str(cfg.task.frame_point),
                      urdf=scene_urdf(cfg.robot), seed=int(cfg.seed))
        data, attrs = robot_rollouts(cfg.simulate, world, pol_art, facts, stage_path(cfg, "build_tree"))
        return Output(attrs, data)
    data, attrs = point_rollouts(leaf_run(cfg), cfg.simulate.max_starts, inputs["preprocess"], inputs["fit_potential"],
                                 inputs["fit_metric"])
    return Output(attrs, data)

