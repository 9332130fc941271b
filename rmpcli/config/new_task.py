"""``rmp new-task NAME --demos PATH``: a task config of your own, in a config folder of your own.

Writes ``<config_dir>/task/NAME.yaml`` (``config_dir`` default ``./rmp_conf``), which every command
finds with ``--config-dir <config_dir>``. The demonstrations are loaded first (the same loaders and
the same one-line errors as ``rmp preprocess``), so a folder that would fail later fails now, and
the kind of task follows from them: joint recordings (CSV ``t,q1..q7``, ROS 2 bags, robomimic,
LeRobot: ``data/README.md``) make a Panda task with the three learned hand leaves, joint limits and damping
and **no scene** (no cabinet, no handle: add your own under ``task.scene``); point paths
(``t,x,y[,z]``) make a point task. The settings are the shipped drawer task's (tuned to 0.6-0.75 m
motions recorded at ~30 Hz) — a starting point, written out in the file so that they can be edited.
"""

from __future__ import annotations

import datetime
import re
from pathlib import Path

from rmpcli.errors import ConfigError, DemoError

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def kind_of(folder: Path) -> str:
    """``point`` for a folder of point-path CSVs, else ``franka`` (joint CSVs, bags, robomimic, LeRobot)."""
    from rmpcli.demos.loaders import FRANKA_ALIASES

    files = sorted(folder.glob("*.csv")) if folder.is_dir() else []
    if not files:
        return "franka"
    lines = files[0].read_text(encoding="utf-8-sig", errors="replace").splitlines()
    header = lines[0] if lines else ""
    cols = {c.strip().lower() for c in header.split(",")}
    joints = {a for k, names in FRANKA_ALIASES.items() if k.startswith("q") for a in names}
    return "franka" if cols & joints else "point"


def write_task(name: str, demos: Path, config_dir: Path, units: str = "m", force: bool = False) -> Path:
    """Write the task file (see the module doc); returns its path. ConfigError / DemoError (one
    line) for a bad name, a bad demo folder or an existing file without ``force``."""
    from rmpcli.demos.loaders import load_demo_folder

    if not _NAME.fullmatch(name):
        raise ConfigError(f"task name {name!r} is not valid; use letters, digits and _ (starting with a letter)")
    if units not in ("m", "mm"):
        raise ConfigError(f"--units {units!r} is not valid; use m or mm")
    from rmpcli.inputs import resolve_data_path

    folder = resolve_data_path(str(Path(demos).expanduser())).resolve()
    if not folder.exists():
        raise DemoError(f"--demos {demos}: demo folder or file not found")
    if kind_of(folder) == "point":
        kind, loaded = "point", load_demo_folder(folder, "point", min_samples=15)
    else:
        from rmpcli.demos.formats import load_joint_demos

        kind, loaded = "franka", load_joint_demos(folder, min_samples=15)
    out = Path(config_dir) / "task" / f"{name}.yaml"
    if out.exists() and not force:
        raise ConfigError(f"{out} already exists; use --force to overwrite it, or another NAME")
    stamp = datetime.date.today().isoformat()
    head = ["# @package _global_",
            f"# Task {name}: written by `rmp new-task` on {stamp} from {folder} ({len(loaded)} demos, {kind}).",
            "# The settings below are the shipped drawer task's (tuned to 0.6-0.75 m motions recorded at",
            "# ~30 Hz): a starting point. Run it with `rmp run --config-dir DIR task=NAME`."]
    if kind == "franka":
        body = ["defaults:", "  - override /robot: panda", "  - override /tree: reach  "
                "# learned leaves on the gripper and both fingertips + joint limits + damping + a joint velocity cap",
                "task:", f"  name: {name}", "  source: franka", f"  demos: {folder}", "  units: m",
                "  object_frame: virtual   # identity rotation at the mean demonstrated end point of the gripper",
                "  frame_point: gripper", "  control_points: null", "  scene: {}          # no scene objects: add "
                "yours (rmpcli/sim/scene.py)", "  articulated: {}",
                "potential:", "  sigma: 0.01       # m", "  eta: 100.0        # 1/m",
                "preprocess:", "  static_threshold: auto   # rad, joint space: per demo, from its excursion",
                "  endpoint_tolerance: 0.05  # m",
                "evaluate:", "  success_tolerance: 0.01   # m", "simulate:", "  dt: 0.001", "  record_every: 20",
                "  horizon_factor: 5.0"]
    else:
        scale = 1.0 if units == "m" else 1000.0
        body = ["task:", f"  name: {name}", "  source: point", f"  demos: {folder}", f"  units: {units}",
                "potential:", f"  sigma: {0.01 * scale:g}", f"  eta: {200 / scale:g}",
                "preprocess:", f"  static_threshold: {0.001 * scale:g}", "evaluate:",
                f"  converge_tolerance: {0.001 * scale:g}"]
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".yaml.tmp")
    tmp.write_text("\n".join(head + body) + "\n")
    tmp.replace(out)
    return out
