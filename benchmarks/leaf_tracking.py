"""How closely each learned leaf, alone, follows the demonstrations: where the robot's DTW comes from.

    python benchmarks/leaf_tracking.py [RUN_DIR ...] [--out docs/benchmarks/leaf_tracking.md]

RUN_DIR: robot run folders with every stage done (default: the ``nominal`` runs of
``rmp bench franka``, outputs/bench/franka/<task>/nominal). For every learned leaf of a run:

- **leaf alone**: the leaf's own policy (docs/method.md eq. 1, the learned potential, metric,
  gain and damping) integrated in its subtask space (point robot, semi-implicit Euler,
  2 ms steps, 3x the longest demo's duration) from each demo's start. The start is taken
  (a) where the demo really started, in the object frame, relative to the leaf's goal,
  which is where the robot's rollouts start, and (b) in the training frame, where each
  demo is shifted to end exactly at the origin. DTW per point (m, 250 arc-length points) is
  measured to the same demo in the same frame.
- **robot**: DTW per point of the whole-robot rollouts (from the run's metrics.json, to the
  nearest demo).
- **direction fit**: the angle (deg) between -M⁻¹∇Φ and the demonstrated unit direction at
  the training points, leaving out each demo's first 10 and last 20 samples (near the goal
  ∇Φ → 0). The same angle for -∇Φ alone (M = I) is given for comparison.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rmpcli.engine.metric import MetricPack
from rmpcli.engine.point import LearnedLeaf
from rmpcli.eval.curves import compare_paths
from rmpcli.io import read_artifact
from rmpcli.learn.potential import Potential
from rmpcli.stages.common import split

N_RESAMPLE = 250
DT = 0.002  # s


def _angles(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Angle in degrees between the rows of p and the unit rows of u."""
    cos = (p * u).sum(1) / np.maximum(np.linalg.norm(p, axis=1), 1e-300)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def leaf_rows(run: Path) -> list[dict]:
    policy = read_artifact(run / "05_build_tree/policy.h5", "policy")
    demos = read_artifact(run / "01_preprocess/demos.h5", "demos")
    metrics = json.loads((run / "07_evaluate/metrics.json").read_text())
    duration = float(np.max(np.asarray(demos.data["duration"])))
    n_steps = int(round(3 * duration / DT))
    rows = []
    for name, meta in policy.attrs["learned"].items():
        arr = policy.data["learned"][name]
        s = meta["subtask"]
        pot = Potential(arr["centers"], arr["biases"], meta["sigma"], meta["eta"], arr["tilt"])
        if "metric" not in arr:
            continue  # identity metric: nothing learned to judge
        met = MetricPack.from_arrays(meta["metric_arch"], arr["metric"])
        leaf = LearnedLeaf(pot, met, meta["gain"], meta["damping"])
        sub = demos.data["subtasks"][s]
        goal_shift = np.asarray(arr["goal_shift"])
        trained = split(np.asarray(sub["raw_x"]), np.asarray(sub["raw_offsets"]))  # each ends at the origin
        real = [p + sh - goal_shift for p, sh in zip(trained, np.asarray(sub["shift"]), strict=True)]
        dtw = {}
        for frame, paths in (("real", real), ("training", trained)):
            ro = leaf.rollout(np.stack([p[0] for p in paths]), dt=DT, n_steps=n_steps, record_every=10, guard=False)
            dtw[frame] = [compare_paths(ro.x[:, i], p, n=N_RESAMPLE)["dtw"] / N_RESAMPLE for i, p in enumerate(paths)]
        x = np.asarray(sub["x"])
        u = np.asarray(sub["u"])
        off = np.asarray(sub["offsets"])
        g = pot.grad(x)
        pred = -np.linalg.solve(met.M(x), g[..., None])[..., 0]
        mid = np.concatenate([np.arange(off[i] + 10, off[i + 1] - 20) for i in range(len(off) - 1)])
        ang, ang0 = _angles(pred[mid], u[mid]), _angles(-g[mid], u[mid])
        rows.append({
            "run": str(run), "task": metrics.get("task"), "leaf": name,
            "leaf_dtw_real_m": float(np.mean(dtw["real"])), "leaf_dtw_training_m": float(np.mean(dtw["training"])),
            "leaf_dtw_real_per_demo_m": [float(v) for v in dtw["real"]],
            "robot_dtw_m": float(metrics["per_subtask"][s]["dtw_per_point"]),
            "angle_p50_deg": float(np.percentile(ang, 50)), "angle_p90_deg": float(np.percentile(ang, 90)),
            "angle_identity_p50_deg": float(np.percentile(ang0, 50)),
            "angle_identity_p90_deg": float(np.percentile(ang0, 90)),
        })
    return rows


def markdown(rows: list[dict]) -> str:
    lines = [
        "# Learned leaves alone: how closely they follow the demonstrations",
        "",
        "Produced by `python benchmarks/leaf_tracking.py` on the `rmp bench franka` nominal runs (seed 0).",
        "DTW per point in mm (250 arc-length points, to the demo the start came from). 'leaf alone' integrates",
        "one learned leaf in its own space from the real demo start (as the robot starts) and from the",
        "training-frame start (each demo shifted to end at the origin); 'robot' is the whole policy's DTW",
        "to the nearest demo. Direction fit: angle between −M⁻¹∇Φ and the demonstrated direction along",
        "the demos (first 10 and last 20 samples left out), median / 90th percentile; M = I for comparison.",
        "",
        "| task | leaf | leaf alone, real start (mm) | leaf alone, training frame (mm) | robot (mm) | "
        "direction error, learned M (deg) | direction error, M = I (deg) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['task']} | {r['leaf']} | {r['leaf_dtw_real_m'] * 1e3:.1f} | "
                     f"{r['leaf_dtw_training_m'] * 1e3:.1f} | {r['robot_dtw_m'] * 1e3:.1f} | "
                     f"{r['angle_p50_deg']:.0f} / {r['angle_p90_deg']:.0f} | "
                     f"{r['angle_identity_p50_deg']:.0f} / {r['angle_identity_p90_deg']:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="*", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks/leaf_tracking.md"))
    args = ap.parse_args()
    runs = args.runs or [Path("outputs/bench/franka") / t / "nominal" for t in ("drawer_closing", "door_reaching")]
    rows = [r for run in runs for r in leaf_rows(run)]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(markdown(rows))
    args.out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    print(args.out.read_text())


if __name__ == "__main__":
    main()
