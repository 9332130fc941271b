"""``rmp simulate``: ``robot=point`` rolls the learned leaves out in their own spaces from each
demo's start; ``robot=panda`` runs the compiled policy in PyBullet scenes
(:func:`rmpcli.sim.rollouts.robot_rollouts`, whose doc has that layout).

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

from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.robots.panda import is_arm
from rmpcli.sim.rollouts import point_rollouts, robot_rollouts
from rmpcli.stages.common import demo_facts, new_artifact, read_input, stage_path


def run(cfg: Any, force: bool = False) -> Path:
    out = stage_path(cfg, "simulate")
    ensure_outputs_free([out], force)
    if is_arm(cfg.robot.name):
        tsrc = stage_path(cfg, "build_tree")
        pol_art = read_input(cfg, "build_tree")
        facts = _demo_facts(cfg, pol_art)  # from policy.h5 (self-contained) or, for a hand-designed tree, demos.h5
        data, attrs = robot_rollouts(cfg, pol_art, facts, tsrc)
        write_artifact(out, new_artifact("rollouts", cfg, facts["inputs"] + [tsrc], attrs, data), force=force)
        return out
    src = stage_path(cfg, "preprocess")
    psrc, msrc = stage_path(cfg, "fit_potential"), stage_path(cfg, "fit_metric")
    data, attrs = point_rollouts(cfg, read_input(cfg, "preprocess"), read_input(cfg, "fit_potential"),
                                 read_input(cfg, "fit_metric"))
    write_artifact(out, new_artifact("rollouts", cfg, [src, psrc, msrc], attrs, data), force=force)
    return out


def _demo_facts(cfg: Any, pol_art: Any) -> dict:
    """Durations, goal shifts and frame-point paths of the demonstrations
    (:func:`~rmpcli.stages.common.demo_facts`): stored in policy.h5 when it has learned leaves; a
    hand-designed policy takes them from this run's demos.h5. ``inputs``: the extra files read."""
    if "demos" in pol_art.data:
        return {**pol_art.data["demos"], "inputs": []}
    return {**demo_facts(read_input(cfg, "preprocess"), str(cfg.task.frame_point)),
            "inputs": [stage_path(cfg, "preprocess")]}
