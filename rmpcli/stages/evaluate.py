"""``rmp evaluate``: each rollout compared with the demonstrations (:mod:`rmpcli.eval.rollouts`);
``metrics.json`` and ``metrics.csv`` (docs/artifacts.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rmpcli.eval.rollouts import aggregate, evaluate_robot, evaluate_rollouts
from rmpcli.robots.panda import is_arm
from rmpcli.stages.common import stage_path
from rmpcli.stages.runner import Output

ALSO_WRITES = ("metrics.csv",)


def output(cfg: Any) -> Path:
    """metrics.json of simulate's rollouts, or (``evaluate.source=deploy``) beside the robot's recording."""
    if str(cfg.evaluate.source) == "simulate":
        return stage_path(cfg, "evaluate")
    return stage_path(cfg, "deploy").with_name("metrics.json")


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    import pandas as pd

    demos, ro = inputs["preprocess"], inputs[str(cfg.evaluate.source)]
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
              "n_resample": int(cfg.evaluate.n_resample)}
    if robot:  # one CSV row per rollout × control point, with that rollout's outcome
        extra = pd.DataFrame(per_rollout).drop(columns=["demo", "stop_reason", "contact_bodies"])
        df = df.merge(extra, on="rollout", how="left")
    unit = result["units"] or "units"
    scale, unit = (1e3, "mm") if unit == "m" else (1.0, unit)
    n = agg["n_rollouts"]
    notes = [f"evaluate: {agg['n_arrived']}/{n} rollout{'' if n == 1 else 's'} arrived (within "
             f"{result['converge_tolerance'] * scale:.3g} {unit} of the goal at the stop), mean DTW per point "
             f"{agg['mean_dtw_per_point'] * scale:.3g} {unit} ({int(cfg.evaluate.n_resample)} points per path)"]
    from rmpcli.eval.events import event_lines

    notes += [f"evaluate: {line}" for line in event_lines(events)]
    return Output(result=result, texts={"metrics.csv": df.to_csv(index=False)}, notes=notes)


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
