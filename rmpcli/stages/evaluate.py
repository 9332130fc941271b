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

from rmpcli.config.compose import to_yaml
from rmpcli.eval.rollouts import aggregate, evaluate_robot, evaluate_rollouts
from rmpcli.io import ensure_outputs_free, make_provenance, write_json_atomic, write_text_atomic
from rmpcli.robots.panda import is_arm
from rmpcli.stages.common import log, read_input, stage_path


def run(cfg: Any, force: bool = False) -> Path:
    import pandas as pd

    source = str(cfg.evaluate.source)  # simulate, or deploy: the robot's recording, evaluated beside it
    out = stage_path(cfg, "evaluate") if source == "simulate" else stage_path(cfg, "deploy").with_name("metrics.json")
    csv = out.with_name("metrics.csv")
    ensure_outputs_free([out, csv], force)
    demos = read_input(cfg, "preprocess")
    ro = read_input(cfg, source)
    robot = is_arm(ro.attrs.get("robot"))
    if robot:
        rows, per_rollout = evaluate_robot(demos, ro, cfg)
    else:
        rows, per_rollout = evaluate_rollouts(demos, ro, cfg), []
    df = pd.DataFrame(rows)
    agg, per_sub = aggregate(df, per_rollout, robot, ro)
    result = {"task": ro.attrs["task"], "variant": str(cfg.variant), "per_subtask": per_sub,
              "units": ro.attrs.get("units"), "aggregate": agg,
              "rollouts": rows, "per_rollout": per_rollout,
              "converge_tolerance": float(cfg.evaluate.success_tolerance if robot else cfg.evaluate.converge_tolerance),
              "n_resample": int(cfg.evaluate.n_resample),
              # what this file was made from (rmpcli.stages.staleness: rmp run reruns a stale evaluate)
              "provenance": make_provenance(to_yaml(cfg), [stage_path(cfg, "preprocess"), stage_path(cfg, source)],
                                            int(cfg.seed))}
    if robot:  # one CSV row per rollout × control point, with that rollout's outcome
        extra = pd.DataFrame(per_rollout).drop(columns=["demo", "stop_reason", "contact_bodies"])
        df = df.merge(extra, on="rollout", how="left")
    write_text_atomic(csv, df.to_csv(index=False), force=force)
    write_json_atomic(out, result, force=force)
    unit = result["units"] or "units"
    scale, unit = (1e3, "mm") if unit == "m" else (1.0, unit)
    n = agg["n_rollouts"]
    # "end within": the stop reasons' "converged" (settled within simulate.stop_tolerance) is another test
    log.info("evaluate: %d/%d rollout%s end within %.3g %s of the goal, mean DTW per point %.3g %s (%d points per "
             "path)", agg["n_converged"], n, "" if n == 1 else "s", result["converge_tolerance"] * scale, unit,
             agg["mean_dtw_per_point"] * scale, unit, int(cfg.evaluate.n_resample))
    return out
