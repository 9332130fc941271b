"""``rmp preprocess``: demonstrations loaded, cleaned (static segments, Savitzky–Golay smoothing,
resampling) and shifted to end at the origin; ``demos.h5`` (kind ``demos``, docs/artifacts.md) and a quality
table.
"""

from __future__ import annotations

from typing import Any

from rmpcli.demos.loaders import check_endpoints_agree
from rmpcli.demos.tasks import load_raw, point_task, quality_markdown, quality_report, robot_task
from rmpcli.errors import DemoError
from rmpcli.stages.common import stage_path
from rmpcli.stages.runner import Output

ALSO_WRITES = ("quality.csv", "quality.md")


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    out = stage_path(cfg, "preprocess")
    p = cfg.preprocess
    raw, files = load_raw(cfg)
    if len(raw) < p.min_demos:
        raise DemoError(
            f"{len(raw)} demonstration(s) found, preprocess.min_demos={p.min_demos} needed "
            "(the metric is fitted on several demonstrations)"
        )
    dims = {d.dim for d in raw}
    if len(dims) != 1:
        raise DemoError(f"demonstrations have different dimensions {sorted(dims)}")
    if p.endpoint_tolerance is not None and cfg.task.source != "franka":
        check_endpoints_agree(raw, float(p.endpoint_tolerance), "preprocess.endpoint_tolerance")
    if cfg.task.source == "franka":
        data, attrs, files = robot_task(cfg, raw, files)
    else:
        data, attrs = point_task(cfg, raw)
    report = quality_report(data, list(attrs["subtasks"]), attrs.get("units", ""))
    texts = {"quality.csv": report.to_csv(index=False), "quality.md": quality_markdown(report, attrs.get("units", ""))}
    flagged = report[report["flags"] != ""]
    notes = [f"preprocess: flagged in {out.with_name('quality.md')}: "
             + ", ".join(f"{r['demo']} ({r['flags']})" for _, r in flagged.iterrows())] if len(flagged) else []
    notes.append(f"preprocess: {len(raw)} demos -> {out}")
    return Output(attrs, data, sources=list(files), texts=texts, notes=notes)
