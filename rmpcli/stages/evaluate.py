"""``rmp evaluate``: compare each rollout with its demonstration; ``metrics.json`` + CSV.

Per rollout and subtask, after resampling both paths to ``evaluate.n_resample`` points
evenly spaced in arc length (timing is not learned): DTW (accumulated Euclidean cost),
discrete Fréchet distance, swept error area; final distance to the goal after the rollout's
horizon; ``arrived`` (final distance < ``evaluate.converge_tolerance``); time to arrive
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
    events = _events(cfg, ro) if robot else []
    pushed = [e["value"] for e in events if e["kind"] == "push" and e["value"] is not None]
    if pushed:
        agg["max_push_deviation"] = max(pushed)
    result = {"task": ro.attrs["task"], "variant": str(cfg.variant), "per_subtask": per_sub,
              "units": ro.attrs.get("units"), "aggregate": agg,
              "rollouts": rows, "per_rollout": per_rollout, "events": events,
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
    log.info("evaluate: %d/%d rollout%s arrived (within %.3g %s of the goal at the stop), mean DTW per point %.3g "
             "%s (%d points per path)", agg["n_arrived"], n, "" if n == 1 else "s",
             result["converge_tolerance"] * scale, unit, agg["mean_dtw_per_point"] * scale, unit,
             int(cfg.evaluate.n_resample))
    from rmpcli.eval.events import event_lines

    for line in event_lines(events):
        log.info("evaluate: %s", line)
    return out


def _events(cfg: Any, ro: Any) -> list[dict]:
    """The run's events and their effects (:mod:`rmpcli.eval.events`), the hand's points from the
    robot model's kinematics."""
    from rmpcli.eval.events import events_of
    from rmpcli.robots.panda import PandaModel

    if not (ro.data.get("pushes") or ro.data.get("events")):
        return []
    model = PandaModel.from_config(cfg.robot)
    hand = model.point_names.index("gripper") if "gripper" in model.point_names else None
    return events_of(ro, lambda q: model.forward(q)[0], hand)
