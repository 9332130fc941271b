"""``rmp select-nominal``: pairwise DTW between demos; nominal = least mean DTW.

Layout (kind ``nominal``): ``subtasks/s/dtw`` (K, K) accumulated-cost DTW (subtask unit),
``subtasks/s/mean_dtw`` (K,) mean DTW to the other demos; attrs ``nominal`` {s: index},
``outliers`` {s: [indices]} (mean DTW above median + 3·1.4826·MAD, see :func:`dtw_stats`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError
from rmpcli.eval.curves import dtw_stats
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.stages.common import log, new_artifact, read_input, split, stage_path, subtasks


def run(cfg: Any, force: bool = False) -> Path:
    src = stage_path(cfg, "preprocess")
    out = stage_path(cfg, "select_nominal")
    ensure_outputs_free([out], force)
    demos = read_input(cfg, "preprocess")
    data: dict = {"subtasks": {}}
    nominal: dict[str, int] = {}
    outliers: dict[str, list[int]] = {}
    for s in subtasks(demos):
        sub = demos.data["subtasks"][s]
        paths = split(sub["x"], sub["offsets"])
        k = len(paths)
        dmat, mean, outlier = dtw_stats(paths)
        choice = cfg.select_nominal.nominal
        if choice == "auto":
            idx = int(np.argmin(mean))
        else:
            if not 0 <= int(choice) < k:
                raise ConfigError(f"select_nominal.nominal={choice} is out of range; the task has {k} demos (0..{k-1})")
            idx = int(choice)
        nominal[s] = idx
        outliers[s] = [int(i) for i in np.flatnonzero(outlier)]
        data["subtasks"][s] = {"dtw": dmat, "mean_dtw": mean}
        n_pts = int(np.median([len(p) for p in paths]))
        unit = demos.attrs.get("units", "units")
        log.info("select-nominal[%s]: demo %d (mean DTW to the others %.3g %s, accumulated over ~%d points per "
                 "path: %.3g %s per point)", s, idx, mean[idx], unit, n_pts, mean[idx] / max(n_pts, 1), unit)
    attrs = {"task": demos.attrs["task"], "subtasks": subtasks(demos), "nominal": nominal, "outliers": outliers}
    write_artifact(out, new_artifact("nominal", cfg, [src], attrs, data), force=force)
    return out
