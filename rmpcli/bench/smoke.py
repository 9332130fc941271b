"""``rmp bench smoke``: the CI batch — smoke-profile runs of a few LASA shapes and both Franka
tasks through the real pipeline, a report for each, and thresholds that must hold.
"""

from __future__ import annotations

import time
from pathlib import Path

from rmpcli.config.compose import compose, quoted
from rmpcli.errors import RmpError
from rmpcli.io import write_text_atomic
from rmpcli.report import build_report
from rmpcli.stages.pipeline import run_all

#: name -> (overrides, {aggregate metric: (comparison, threshold)})
THRESHOLDS: dict[str, tuple[list[str], dict[str, tuple[str, float]]]] = {
    "lasa_Sshape": (["task=lasa", "task.shape=Sshape"], {"n_arrived": (">=", 2), "mean_dtw_per_point": ("<", 5.0)}),
    "lasa_Angle": (["task=lasa", "task.shape=Angle"], {"n_arrived": (">=", 2), "mean_dtw_per_point": ("<", 5.0)}),
    "lasa_CShape": (["task=lasa", "task.shape=CShape"], {"n_arrived": (">=", 2), "mean_dtw_per_point": ("<", 5.0)}),
    "drawer_closing": (["task=drawer_closing"], {"n_success": (">=", 2), "max_final_distance": ("<", 0.01),
                                                 "n_limit_violations": ("<=", 0), "mean_dtw_per_point": ("<", 0.05)}),
    "door_reaching": (["task=door_reaching"], {"n_success": (">=", 2), "max_final_distance": ("<", 0.01),
                                               "n_limit_violations": ("<=", 0), "mean_dtw_per_point": ("<", 0.06)}),
}

_OPS = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b}


def run_smoke_bench(out: Path) -> dict:
    """Run every smoke job into ``out/<name>``, report each, write ``out/ci_report.md``; raise
    RmpError naming the failed thresholds (after writing the table).

    The thresholds (:data:`THRESHOLDS`) are deliberately loose (the smoke profile fits on 100 points with
    60 metric updates and rolls out 2 starts for 2x the demo's duration): they catch a broken pipeline, not
    a small regression — `rmp bench lasa` / `rmp bench franka` measure those."""
    out = Path(out)
    rows, failed = [], []
    for name, (overrides, checks) in THRESHOLDS.items():
        cfg = compose([*overrides, "profile=smoke", "simulate.max_starts=2", f"run_dir={quoted(out / name)}"])
        t0 = time.perf_counter()
        metrics = run_all(cfg, force=True, quiet=True)
        build_report(out / name)
        wall = time.perf_counter() - t0
        agg = metrics["aggregate"]
        for key, (op, limit) in checks.items():
            value = agg[key]
            ok = bool(_OPS[op](value, limit))
            rows.append(f"| {name} | {key} | {value:.4g} | {op} {limit:g} | {'ok' if ok else '**FAILED**'} |")
            if not ok:
                failed.append(f"{name}: {key}={value:.4g} (needs {op} {limit:g})")
        rows.append(f"| {name} | wall time (s) | {wall:.1f} | | |")
    md = ["# CI smoke batch", "", "Produced by `rmp bench smoke` (profile=smoke, 2 starts per task); every run has its",
          "report in `<name>/report/index.html`.", "", "| run | metric | value | threshold | verdict |",
          "|---|---|---|---|---|", *rows, ""]
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "ci_report.md", "\n".join(md), force=True)
    print("\n".join(md))
    if failed:
        raise RmpError("smoke thresholds failed: " + "; ".join(failed))
    return {"rows": rows}
