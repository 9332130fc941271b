"""``rmp evaluate``: compare each rollout with its demonstration; ``metrics.json`` + CSV.

Per rollout and subtask, after resampling both paths to ``evaluate.n_resample`` points
evenly spaced in arc length (timing is not learned): DTW (accumulated Euclidean cost),
discrete Fréchet distance, swept error area; final distance to the goal after the rollout's
horizon; ``converged`` (final distance < ``evaluate.converge_tolerance``); time to converge
(first time after which the rollout stays within the tolerance); ``dtw_per_point`` = DTW /
n_resample, the mean distance per resampled point. All lengths in the task's
unit (mm for LASA), areas in unit², times in s.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.eval.curves import compare_paths
from rmpcli.io import ensure_outputs_free, read_artifact, write_json_atomic, write_text_atomic
from rmpcli.stages.common import log, split, stage_path, subtasks


def evaluate_rollouts(demos: Any, ro: Any, cfg: Any) -> list[dict]:
    tol = float(cfg.evaluate.converge_tolerance)
    t = np.asarray(ro.data["t"])
    rows = []
    for r, (di, hz) in enumerate(zip(ro.data["demo_index"], ro.data["horizon"], strict=True)):
        for s in subtasks(ro):
            sub_d = demos.data["subtasks"][s]
            demo_path = split(sub_d["raw_x"], sub_d["raw_offsets"])[int(di)]
            if "goal_shift" in ro.attrs:  # robot rollouts: the leaf's goal is the mean end point
                demo_path = demo_path + sub_d["shift"][int(di)] - np.asarray(ro.attrs["goal_shift"][s])
            k_end = int(np.searchsorted(t, hz - 1e-9))
            k_end = min(k_end, len(t) - 1)
            path = ro.data["subtasks"][s]["x"][r, : k_end + 1]
            finite = np.isfinite(path).all(1)
            path = path[finite]
            cmp = compare_paths(path, demo_path, n=int(cfg.evaluate.n_resample))
            dist = np.linalg.norm(path, axis=1)
            final = float(dist[-1])
            outside = np.flatnonzero(dist >= tol)
            t_conv = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(dist) else (
                0.0 if not outside.size else None)
            rows.append({
                "rollout": r, "demo": int(di), "subtask": s, "dtw": cmp["dtw"],
                "dtw_per_point": cmp["dtw"] / int(cfg.evaluate.n_resample), "frechet": cmp["frechet"],
                "swept_area": cmp["swept_area"], "final_distance": final, "converged": bool(final < tol),
                "time_to_converge": t_conv, "horizon": float(hz), "stop_reason": str(ro.data["stop_reason"][r]),
            })
    return rows


def run(cfg: Any, force: bool = False) -> Path:
    import pandas as pd

    src = stage_path(cfg, "preprocess")
    rsrc = stage_path(cfg, "simulate")
    out = stage_path(cfg, "evaluate")
    csv = out.with_name("metrics.csv")
    ensure_outputs_free([out, csv], force)
    demos = read_artifact(src, "demos")
    ro = read_artifact(rsrc, "rollouts")
    rows = evaluate_rollouts(demos, ro, cfg)
    df = pd.DataFrame(rows)
    agg = {
        "n_rollouts": int(df["rollout"].nunique()),
        "n_converged": int(df.groupby("rollout")["converged"].all().sum()),
        "mean_dtw": float(df["dtw"].mean()),
        "mean_dtw_per_point": float(df["dtw_per_point"].mean()),
        "mean_frechet": float(df["frechet"].mean()),
        "mean_swept_area": float(df["swept_area"].mean()),
        "max_final_distance": float(df["final_distance"].max()),
        "mean_final_distance": float(df["final_distance"].mean()),
    }
    if "joint_margin" in ro.data:
        agg["min_joint_margin"] = float(np.min(ro.data["joint_margin"]))
        agg["n_limit_violations"] = int((np.asarray(ro.data["joint_margin"]) < 0).sum())
    per_sub = {
        s: {"n": int(len(g)), "n_converged": int(g["converged"].sum()), "dtw": float(g["dtw"].mean()),
            "dtw_per_point": float(g["dtw_per_point"].mean()), "frechet": float(g["frechet"].mean()),
            "max_final_distance": float(g["final_distance"].max())}
        for s, g in df.groupby("subtask", sort=False)
    }
    result = {"task": ro.attrs["task"], "per_subtask": per_sub, "units": ro.attrs.get("units"), "aggregate": agg,
              "rollouts": rows,
              "converge_tolerance": float(cfg.evaluate.converge_tolerance),
              "n_resample": int(cfg.evaluate.n_resample)}
    write_text_atomic(csv, df.to_csv(index=False), force=force)
    write_json_atomic(out, result, force=force)
    log.info("evaluate: %d/%d converged, mean DTW %.4g", agg["n_converged"], agg["n_rollouts"], agg["mean_dtw"])
    return out
