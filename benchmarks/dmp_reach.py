"""A DMP of the mean demo beside ``rmp``'s policy, on the hand paths of finished ``rmp run`` folders.

    python benchmarks/dmp_reach.py RUN [RUN ...] [--out docs/benchmarks/dmp_reach.md]

For each run (a robot task's run folder with ``07_evaluate/metrics.json``): the gripper centre's demonstrated
paths in the frame of its leaf's goal (object frame, m; as ``rmp evaluate`` compares them), one
``movement_primitives`` DMP (``rmpcli.bench.baselines.dmp_rollouts``, 50 weights per dimension, ridge 1e-4,
the ``bench`` extra) imitating their mean, rolled out open loop from each demo's start to the goal for 5x that
demo's duration (``franka_reach``'s horizon), and the same measure ``rmp evaluate`` gives the policy: DTW per
point to the nearest demo (250 arc-length points), the final distance to the goal. The DMP is a task-space
path of one point with no robot under it (no joint limits, no other control point): a lower bound on what a
DMP-based controller would track.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rmpcli.bench.baselines import dmp_rollouts
from rmpcli.eval.curves import compare_paths
from rmpcli.io import read_artifact
from rmpcli.io.ragged import split

N = 250


def one_run(run: Path, point: str = "gripper") -> dict:
    demos = read_artifact(run / "01_preprocess/demos.h5", "demos")
    metrics = json.loads((run / "07_evaluate/metrics.json").read_text())
    sub = demos.data["subtasks"][point]
    goal = np.asarray(sub["goal"], dtype=np.float64)
    paths = [p + sub["shift"][i] - goal for i, p in enumerate(split(sub["raw_x"], sub["raw_offsets"]))]
    times = split(sub["raw_t"], sub["raw_offsets"])
    ro = dmp_rollouts(paths, times, horizon_factor=5.0, regularization_coefficient=1e-4)
    dtw = [min(compare_paths(r, d, n=N)["dtw"] for d in paths) / N for r in ro]
    return {"run": str(run), "n": len(ro), "dmp_dtw_per_point_mm": 1e3 * float(np.mean(dtw)),
            "dmp_final_mm_max": 1e3 * float(max(np.linalg.norm(r[-1]) for r in ro)),
            "rmp_dtw_per_point_mm": 1e3 * float(metrics["per_subtask"][point]["dtw_per_point"]),
            "rmp_success": f"{metrics['aggregate']['n_success']}/{metrics['aggregate']['n_rollouts']}",
            "path_length_m": float(np.mean(sub["path_length"]))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--labels", nargs="*", default=None, help="a name per run (default: the folder)")
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks/dmp_reach.md"))
    a = ap.parse_args()
    labels = a.labels or [r.name for r in a.runs]
    rows = [{**one_run(r), "label": lab} for r, lab in zip(a.runs, labels, strict=True)]
    lines = ["# The gripper centre's path: rmp's policy beside a DMP of the mean demo", "",
             "Produced by `python benchmarks/dmp_reach.py` on the run folders named below (see its docstring). DTW "
             "per point to the nearest demo, mm, mean over the rollouts from the demo starts; the DMP's worst final "
             "distance to the goal, mm.", "",
             "| set | mean path length (m) | rmp: success | rmp: DTW per point (mm) | DMP: DTW per point (mm) | "
             "DMP: worst final distance (mm) |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['path_length_m']:.2f} | {r['rmp_success']} | {r['rmp_dtw_per_point_mm']:.1f}"
                     f" | {r['dmp_dtw_per_point_mm']:.1f} | {r['dmp_final_mm_max']:.2f} |")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(lines) + "\n")
    a.out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
