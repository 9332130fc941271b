"""fit-potential per subtask (QP + the certificate's stationary-point search) on the two Franka
tasks, on an idle machine and while two other CPU-bound processes run.

    python benchmarks/fit_potential_load.py      # prints one line per task and load; JSON to stdout's last line

Runs preprocess and select-nominal first into outputs/bench/fit_potential_load/<task>.
"""

from __future__ import annotations

import json
import time

from rmpcli.bench.perf import Busy
from rmpcli.config.compose import compose
from rmpcli.io import read_artifact
from rmpcli.stages.common import stage_path
from rmpcli.stages.runner import run_stage


def main() -> None:
    out = {}
    for task in ("door_reaching", "drawer_closing"):
        cfg = compose([f"task={task}", f"run_dir=outputs/bench/fit_potential_load/{task}"])
        run_stage("preprocess", cfg, force=True)
        run_stage("select_nominal", cfg, force=True)
        for label, n in (("idle", 0), ("busy, 2 other processes", 2)):
            with Busy(n):
                t0 = time.perf_counter()
                run_stage("fit_potential", cfg, force=True)
                wall = time.perf_counter() - t0
            fit = read_artifact(stage_path(cfg, "fit_potential"), "potential").attrs["fit"]
            row = {"stage_wall_s": round(wall, 3), **{s: round(v["stage_time_s"], 3) for s, v in fit.items()}}
            out[f"{task} / {label}"] = row
            print(task, label, row, flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
