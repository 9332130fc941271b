"""How close to the demonstrations can a robot rollout be at best, given that it ends at one goal?

    python benchmarks/goal_offset_floor.py [RUN_DIR ...] [--out docs/benchmarks/goal_offset_floor.md]

RUN_DIR: robot run folders with a preprocess artifact (default: the ``nominal`` runs of
``rmp bench franka``, outputs/bench/franka/<task>/nominal). Each demonstration k of each control
point ends at its own end point e_k; the robot's policy has one goal, their mean ē (build-tree's
``goal_shift``). A rollout from demo k's start can at best follow demo k and correct the offset
ē − e_k on the way. This script deforms each demo by ``p(τ) + τ^n (ē − e_k)`` (τ: arc length / total,
so the offset is ramped in over the path, sooner for small n) and measures the deformed path's DTW
per point to its nearest demonstration, on the evaluation's protocol (250 points even in arc length,
accumulated DTW / 250, :func:`rmpcli.eval.curves.compare_paths`). No policy is involved: the numbers
are what a perfect follower of its own demo would score, i.e. a floor set by the demos' end spread
alone, for each ramp.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rmpcli.eval.curves import compare_paths
from rmpcli.io import read_artifact
from rmpcli.stages.common import split

ROOT = Path(__file__).resolve().parents[1]
POWERS = (1, 2, 4, 8, 16)
N = 250


def floor_rows(run: Path) -> list[dict]:
    demos = read_artifact(run / "01_preprocess/demos.h5", "demos")
    rows = []
    for s in demos.attrs["subtasks"]:
        sub = demos.data["subtasks"][s]
        shift = np.asarray(sub["shift"])  # (K, 3) m: each demo's own end point, object frame
        paths = [p + sh for p, sh in zip(split(np.asarray(sub["raw_x"]), np.asarray(sub["raw_offsets"])), shift,
                                         strict=True)]
        goal = shift.mean(axis=0)
        row = {"task": demos.attrs["task"], "point": s,
               "end_spread_mm": 1e3 * np.linalg.norm(shift - goal, axis=1)}
        for n in POWERS:
            per = []
            for p in paths:
                arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
                q = p + ((arc / arc[-1]) ** n)[:, None] * (goal - p[-1])
                per.append(min(compare_paths(q, other, n=N)["dtw"] / N for other in paths))
            row[n] = 1e3 * np.asarray(per)
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="*")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/benchmarks/goal_offset_floor.md")
    a = ap.parse_args()
    runs = a.runs or [ROOT / f"outputs/bench/franka/{t}/nominal" for t in ("drawer_closing", "door_reaching")]
    lines = ["# The floor the demos' end spread sets on the robot's DTW",
             "",
             "Produced by `python benchmarks/goal_offset_floor.py` (see its docstring) on the `rmp bench franka`",
             "nominal runs. Each demo deformed to end at the mean goal, the offset ramped in as τⁿ over its arc",
             "length; DTW per point (mm, 250 arc-length points) of the deformed demo to its nearest demonstration,",
             "mean / worst over the demos. 'end spread': |e_k − ē| per demo (mm), mean / max.",
             "",
             "| task | point | end spread | " + " | ".join(f"τ^{n}" for n in POWERS) + " |",
             "|---|---|---|" + "---|" * len(POWERS)]
    for run in runs:
        for r in floor_rows(run):
            cells = [f"{r[n].mean():.1f} / {r[n].max():.1f}" for n in POWERS]
            lines.append(f"| {r['task']} | {r['point']} | {r['end_spread_mm'].mean():.1f} / "
                         f"{r['end_spread_mm'].max():.1f} | " + " | ".join(cells) + " |")
    a.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
