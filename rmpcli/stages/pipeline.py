"""``rmp run``: every stage in order into one run folder, then a summary."""

from __future__ import annotations

import importlib
import json
import time
from typing import Any

from rmpcli.io import ensure_outputs_free
from rmpcli.stages.common import STAGE_FILES, log, stage_path

ORDER = ("preprocess", "select_nominal", "fit_potential", "fit_metric", "build_tree", "simulate", "evaluate")


def run_all(cfg: Any, force: bool = False, quiet: bool = False) -> dict:
    order = ORDER if cfg.robot.name == "panda" else tuple(s for s in ORDER if s != "build_tree")
    outs = [stage_path(cfg, s) for s in order]
    outs.append(stage_path(cfg, "evaluate").with_name("metrics.csv"))
    ensure_outputs_free(outs, force)  # refuse before any work
    times = {}
    for stage in order:
        t0 = time.perf_counter()
        importlib.import_module(f"rmpcli.stages.{stage}").run(cfg, force=force)
        times[stage] = time.perf_counter() - t0
        log.debug("%s: %.2f s", stage, times[stage])
    metrics = json.loads(stage_path(cfg, "evaluate").read_text())
    summary = _summary(cfg, metrics, times)
    (stage_path(cfg, "evaluate").parent / "summary.md").write_text(summary)
    if not quiet:
        from rich.console import Console
        from rich.markdown import Markdown

        Console(stderr=False).print(Markdown(summary))
    return metrics


def _summary(cfg: Any, metrics: dict, times: dict) -> str:
    agg = metrics["aggregate"]
    u = metrics.get("units") or ""
    lines = [
        f"# rmp run: {metrics['task']} ({cfg.profile_name} profile)",
        "",
        f"Run folder: `{cfg.run_dir}`",
        "",
        *(["Whole-robot rollouts of the compiled RMPflow policy (kinematic integration of q̈ in torch; "
           "PyBullet scenes come next). Minimum joint-limit margin: "
           f"{metrics['aggregate'].get('min_joint_margin', float('nan')):.3f} rad.", ""]
          if cfg.robot.name == "panda" else []),
        "Per subtask: " + ", ".join(
            f"{s}: {v['n_converged']}/{v['n']} converged, DTW/pt {v['dtw_per_point']:.3g} {u}"
            for s, v in metrics.get("per_subtask", {}).items()),
        "",
        "| metric | value |",
        "|---|---|",
        f"| rollouts converged (< {metrics['converge_tolerance']:g} {u}) | {agg['n_converged']}/{agg['n_rollouts']} |",
        f"| mean DTW ({metrics['n_resample']} pts, accumulated) | {agg['mean_dtw']:.4g} {u} |",
        f"| mean DTW per point | {agg['mean_dtw_per_point']:.3g} {u} |",
        f"| mean discrete Fréchet | {agg['mean_frechet']:.4g} {u} |",
        f"| mean swept area | {agg['mean_swept_area']:.4g} {u}² |",
        f"| max final distance to goal | {agg['max_final_distance']:.3g} {u} |",
        "",
        "| stage | output | time (s) |",
        "|---|---|---|",
    ]
    lines += [f"| {s} | `{'/'.join(STAGE_FILES[s])}` | {times[s]:.2f} |" for s in ORDER if s in times]
    return "\n".join(lines) + "\n"
