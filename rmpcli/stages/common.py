"""Paths, provenance and helpers shared by the stages."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.config.compose import to_yaml
from rmpcli.io import SCHEMA_VERSION, Artifact, make_provenance
from rmpcli.io.ragged import concat, split  # noqa: F401  (the stages' ragged arrays)
from rmpcli.robots.panda import is_arm
from rmpcli.stages.table import STAGE_FILES, STAGE_KIND, stage_path  # noqa: F401  (views of the stage table)
from rmpcli.tree_spec import tree_learned_subtasks

log = logging.getLogger("rmpcli")


def read_input(cfg: Any, stage: str) -> Artifact:
    """Read the artifact ``stage`` wrote in this run folder and check it belongs to this run:
    same task, robot demonstrations for a robot run, not stale (made from files that changed
    since; :mod:`rmpcli.stages.staleness`), and in its kind's layout (``read_artifact`` checks
    :mod:`rmpcli.io.kinds`). ArtifactError or StaleInputError (one line) otherwise."""
    from rmpcli.errors import ArtifactError
    from rmpcli.io import read_artifact
    from rmpcli.stages.staleness import check_fresh

    path = stage_path(cfg, stage)
    art = read_artifact(path, STAGE_KIND[stage])
    check_fresh(cfg, stage, art.provenance)
    task = art.attrs.get("task")
    if task is not None and task != cfg.task.name:
        raise ArtifactError(f"{path} was made for task {task!r}, but this run is task={cfg.task.name}; use a "
                            f"separate --run-dir per task, or rerun `rmp {stage.replace('_', '-')}` with --force")
    if stage == "preprocess" and is_arm(cfg.robot.name) and not is_arm(art.attrs.get("robot")):
        raise ArtifactError(f"{path} holds {art.attrs.get('robot')!r} demonstrations, but this run is "
                            f"robot={cfg.robot.name}; "
                            "rerun `rmp preprocess` with --force for a robot task")
    built = (art.attrs.get("robot") or {}).get("name", "panda") if stage == "build_tree" else None
    if built is not None and built != cfg.robot.name:
        raise ArtifactError(f"{path} was built for robot={built}, but this run is robot={cfg.robot.name}: a policy "
                            f"runs on the robot it was built for; pass robot={built}, or rebuild it with "
                            f"`rmp build-tree robot={cfg.robot.name} --force`")
    return art


def new_artifact(kind: str, cfg: Any, inputs: list[Path], attrs: dict, data: dict) -> Artifact:
    return Artifact(
        kind=kind,
        schema_version=SCHEMA_VERSION[kind],
        attrs=attrs,
        data=data,
        provenance=make_provenance(to_yaml(cfg), inputs, int(cfg.seed)),
    )


def subtasks(art: Artifact) -> list[str]:
    return list(art.attrs["subtasks"])


def learned_subtasks(cfg: Any, demos: Artifact) -> list[str]:
    """The subtasks a metric is fitted for: those the tree's learned leaves use (``tree=drawer_gripper``:
    the gripper alone), in the demos' order; every subtask where the tree has no learned leaf (point
    tasks)."""
    used = tree_learned_subtasks(cfg.tree)
    subs = subtasks(demos)
    return [s for s in subs if s in used] if used else subs


def demo_goal(sub: dict) -> np.ndarray:
    """A subtask's goal (m,), subtask unit and frame: ``subtasks/<s>/goal`` of a demos artifact."""
    return np.asarray(sub["goal"], dtype=np.float64)


def demo_facts(demos: Any, frame_point: str) -> dict:
    """What ``rmp simulate`` needs of the demonstrations, so that policy.h5 is self-contained:
    ``duration`` (K,) s; ``goal_shift/<subtask>`` (3,) m, each control point's goal (object frame,
    :func:`demo_goal`); ``frame_point/{x (N, 3) m, offsets (K+1,)}``
    the frame point's demonstrated paths (object frame, shifted to end at the origin: the
    dynamics mode's demonstrated push)."""
    out: dict = {"duration": np.asarray(demos.data["duration"], dtype=np.float64),
                 "goal_shift": {s: demo_goal(demos.data["subtasks"][s]) for s in subtasks(demos)}}
    if frame_point in demos.data["subtasks"]:
        fp = demos.data["subtasks"][frame_point]
        out["frame_point"] = {"x": np.asarray(fp["x"]), "offsets": np.asarray(fp["offsets"])}
    return out
