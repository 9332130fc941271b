"""Write ``drawer_gripper_paths/``: the README's example of "your own demonstrations".

Each shipped drawer-closing demonstration (``data/franka/drawer_closing/demo_*.csv``, real
kinesthetic Franka demos, MIT licence: ``data/franka/LICENSE``) mapped through the Panda's forward
kinematics to its gripper-centre path: ``t,x,y,z`` with t in s (the recorded samples only,
``record_on = 1``, time from the first of them) and x, y, z in m in the robot's base frame. It is a
3-D point task (``task.source=point``) made of real human demonstrations.

Run from the repository root: ``python data/examples/make_gripper_paths.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rmpcli.config.compose import compose
from rmpcli.demos.loaders import load_franka_csv
from rmpcli.robots.panda import PandaModel

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    cfg = compose(["task=drawer_closing"])
    model = PandaModel.from_config(cfg.robot)
    gripper = list(model.point_names).index("gripper")
    out = ROOT / "data/examples/drawer_gripper_paths"
    out.mkdir(parents=True, exist_ok=True)
    for src in sorted((ROOT / "data/franka/drawer_closing").glob("demo_*.csv")):
        demo = load_franka_csv(src)
        on = np.asarray(demo.extra["record_on"], dtype=bool)
        t = np.asarray(demo.t)[on]
        x = model.forward(np.asarray(demo.x)[on])[0][:, gripper]  # (T, 3) m, base frame
        rows = np.column_stack([t - t[0], x])
        np.savetxt(out / src.name, rows, delimiter=",", header="t,x,y,z", comments="", fmt="%.6f")
        print(out / src.name, len(rows))


if __name__ == "__main__":
    main()
