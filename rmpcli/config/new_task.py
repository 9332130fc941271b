"""``rmp new-task NAME --demos PATH``: a task config of your own, in a config folder of your own
(``<config_dir>/task/NAME.yaml``, found with ``--config-dir``).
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
    """Write the task file; returns its path. ConfigError / DemoError (one line) for a bad name, a bad
    demo folder or an existing file without ``force``.

    Writes ``<config_dir>/task/NAME.yaml`` (``config_dir`` default ``./rmp_conf``), which every command
    finds with ``--config-dir <config_dir>``. The demonstrations are loaded first (the same loaders and
    the same one-line errors as ``rmp preprocess``), so a folder that would fail later fails now, and
    the kind of task follows from them: joint recordings (CSV ``t,q1..q7``, ROS 2 bags, robomimic,
    LeRobot: ``data/README.md``) make a Panda task that *extends* ``task=franka_reach`` (its defaults line:
    the three learned hand leaves, joint limits, damping and the joint velocity cap, **no scene**, and
    every setting derived or chosen there, ``docs/own-demos.md``), so that the file holds only what is
    yours — the name and the demonstrations — and a commented list of the settings most often changed;
    point paths (``t,x,y[,z]``) make a point task with its settings written out.
    """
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
            "# Run it with `rmp run --config-dir DIR task=NAME`; `--cfg job` prints every setting it composes to."]
    if kind == "franka":
        from rmpcli.config.compose import compose

        ref = compose(["task=franka_reach"])  # the commented values are franka_reach's own, read from its file
        pot, pre, ev, sim = ref.potential, ref.preprocess, ref.evaluate, ref.simulate
        body = ["defaults:",
                "  - /task/franka_reach   # the generic task: robot, tree, settings (conf/task/franka_reach.yaml)",
                "task:", f"  name: {name}", f"  demos: {folder}",
                "  # scene: {}          # no scene objects: add yours (rmpcli/sim/scene.py)",
                "# Settings most often changed (franka_reach's values; uncomment to change):",
                "# potential:",
                f"#   sigma: {pot.sigma}          # m, width of the potential's bases; auto: from the path length",
                f"#   eta: {pot.eta}           # 1/m; auto: 1/sigma",
                "# preprocess:",
                f"#   static_threshold: {pre.static_threshold}   # rad, joint space; or a number",
                f"#   endpoint_tolerance: {pre.endpoint_tolerance:g} # m: demos ending further away are refused",
                "# evaluate:",
                f"#   success_tolerance: {ev.success_tolerance:g}  # m",
                "# simulate:",
                f"#   horizon_factor: {sim.horizon_factor:g}      # timeout = this x the demo's duration"]
    else:
        scale = 1.0 if units == "m" else 1000.0
        body = ["task:", f"  name: {name}", "  source: point", f"  demos: {folder}", f"  units: {units}",
                "potential:", f"  sigma: {0.01 * scale:g}", f"  eta: {200 / scale:g}",
                "preprocess:", f"  static_threshold: {0.001 * scale:g}", "evaluate:",
                f"  converge_tolerance: {0.001 * scale:g}"]
    from rmpcli.io import write_text_atomic

    return write_text_atomic(out, "\n".join(head + body) + "\n", force=True)  # a full disk: one line, nothing half
