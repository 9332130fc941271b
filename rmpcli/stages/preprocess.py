"""``rmp preprocess``: load demonstrations, clean them, write ``demos.h5``.

Layout (kind ``demos``; per subtask ``s``, K demos, n resampled points each, N = K·n):
``subtasks/s/x`` (N, m) positions, subtask unit, shifted to end at the origin;
``subtasks/s/v`` (N, m) velocities, unit/s; ``subtasks/s/u`` (N, m) unit directions;
``subtasks/s/t`` (N,) s; ``subtasks/s/offsets`` (K+1,); ``subtasks/s/shift`` (K, m) what was
subtracted; ``subtasks/s/raw_x`` / ``raw_t`` / ``raw_offsets``: the loaded demos (all samples,
same shift) for evaluation; ``subtasks/s/path_length`` (K,) unit; ``duration`` (K,) s of the
moving part; ``speed`` (K,) mean speed unit/s and ``path_length`` (K,) unit of the first subtask;
``n_static_start`` / ``n_static_end`` (K,) samples removed. Robot tasks add ``joints/{q,
offsets, raw_q, raw_offsets}`` (rad) and ``T_base_object`` (K, 4, 4); attrs ``object_frame``,
``end_spread_m`` {subtask: largest distance of a demo's end point from their mean, m}.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rmpcli.demos.loaders import check_endpoints_agree
from rmpcli.demos.tasks import load_raw, point_task, quality_markdown, quality_report, robot_task
from rmpcli.errors import DemoError
from rmpcli.io import ensure_outputs_free, write_artifact, write_text_atomic
from rmpcli.stages.common import log, new_artifact, stage_path


def run(cfg: Any, force: bool = False) -> Path:
    out = stage_path(cfg, "preprocess")
    ensure_outputs_free([out, out.with_name("quality.csv"), out.with_name("quality.md")], force)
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
    write_artifact(out, new_artifact("demos", cfg, files, attrs, data), force=force)
    write_text_atomic(out.with_name("quality.csv"), report.to_csv(index=False), force=force)
    write_text_atomic(out.with_name("quality.md"), quality_markdown(report, attrs.get("units", "")), force=force)
    flagged = report[report["flags"] != ""]
    if len(flagged):
        log.info("preprocess: flagged in %s: %s", out.with_name("quality.md"),
                 ", ".join(f"{r['demo']} ({r['flags']})" for _, r in flagged.iterrows()))
    log.info("preprocess: %d demos -> %s", len(raw), out)
    return out
