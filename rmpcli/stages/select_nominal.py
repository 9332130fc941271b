"""``rmp select-nominal``: pairwise DTW between demonstrations; the nominal has the least mean DTW.

``select_nominal.nominal``: ``auto`` one demo shared by every subtask (:func:`rmpcli.demos.nominal.shared_nominal`:
the subtasks are points on one rigid hand), ``per_subtask`` each subtask's own, an int that demo. Kind
``nominal`` (docs/artifacts.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.demos.nominal import shared_over
from rmpcli.demos.views import learning_view, used_by_all
from rmpcli.errors import ConfigError
from rmpcli.eval.curves import dtw_stats
from rmpcli.stages.common import log, split, subtasks
from rmpcli.stages.runner import Output


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    demos = inputs["preprocess"]
    data: dict = {"subtasks": {}}
    nominal: dict[str, int] = {}
    outliers: dict[str, list[int]] = {}
    choice = cfg.select_nominal.nominal
    stats = {}
    views = {s: learning_view(demos, s) for s in subtasks(demos)}
    for s, view in views.items():  # each subtask over the demos it learns from (its grasp group's)
        sub = view.demos.data["subtasks"][s]
        paths = split(sub["x"], sub["offsets"])
        stats[s] = (paths, *dtw_stats(paths))
    k = len(demos.data["duration"])
    common = np.flatnonzero(used_by_all(demos.data, subtasks(demos)))  # demos every subtask learns from
    if choice not in ("auto", "per_subtask") and not 0 <= int(choice) < k:
        raise ConfigError(f"select_nominal.nominal={choice} is out of range; the task has {k} demos (0..{k-1})")
    if choice not in ("auto", "per_subtask") and int(choice) not in common:
        raise ConfigError(f"select_nominal.nominal={choice}: demo {choice} ends in another grasp than the one the "
                          f"goals come from; use one of {common.tolist()} (or task.grasp=K for its grasp)")
    # one index for every subtask (auto, an int), or None: each subtask's own least mean DTW
    fixed = (shared_over(demos, views, stats, common) if choice == "auto"
             else None if choice == "per_subtask" else int(choice))
    for s, (paths, dmat, mean, outlier) in stats.items():
        own = int(views[s].index[int(np.argmin(mean))])
        idx = own if fixed is None else fixed
        nominal[s] = idx
        outliers[s] = [int(views[s].index[i]) for i in np.flatnonzero(outlier)]
        idx_local = views[s].local(idx)
        data["subtasks"][s] = {"dtw": dmat, "mean_dtw": mean}
        n_pts = int(np.median([len(p) for p in paths]))
        unit = demos.attrs.get("units", "units")
        log.info("select-nominal[%s]: demo %d (mean DTW to the others %.3g %s, accumulated over ~%d points per "
                 "path: %.3g %s per point)%s", s, idx, mean[idx_local], unit, n_pts, mean[idx_local] / max(n_pts, 1),
                 unit,
                 f"; shared by every subtask (this subtask's own least: demo {own})" if idx != own else "")
    attrs = {"task": demos.attrs["task"], "subtasks": subtasks(demos), "nominal": nominal, "outliers": outliers}
    return Output(attrs, data)
