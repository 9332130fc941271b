"""``rmp select-nominal``: pairwise DTW between demos; nominal = least mean DTW.

``select_nominal.nominal``: ``auto`` (default) picks one demonstration for every subtask, the one
whose mean DTW to the others, relative to that subtask's median, summed over the subtasks, is
least (:func:`shared_nominal`): the subtasks of a robot are points on one rigid hand, and
potentials fitted on different demonstrations disagree about the hand's orientation (on the
synthetic 1 m reaches of ``benchmarks/reach_standin.py`` the hand rolled over 80° and stalled).
``per_subtask`` picks each subtask's own least-mean-DTW demo; an int picks that demo everywhere.

Layout (kind ``nominal``): ``subtasks/s/dtw`` (K, K) accumulated-cost DTW (subtask unit),
``subtasks/s/mean_dtw`` (K,) mean DTW to the other demos (over the demos the subtask learns
from, ``subtasks/s/used`` of demos.h5: K of them there); attrs ``nominal`` {s: index},
``outliers`` {s: [indices]} (mean DTW above median + 3·1.4826·MAD, see :func:`dtw_stats`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.demos.views import learning_view, used_by_all
from rmpcli.errors import ConfigError
from rmpcli.eval.curves import dtw_stats
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.stages.common import log, new_artifact, read_input, split, stage_path, subtasks


def shared_nominal(means: dict[str, np.ndarray]) -> int:
    """The demo index minimising Σ_s mean_s / median(mean_s) over the subtasks (each ``mean_s`` (K,)
    the mean DTW of each demo to the others in subtask s; dividing by the median makes every
    subtask count alike whatever its path lengths). One subtask: its own least mean DTW."""
    score = sum(np.asarray(m, dtype=np.float64) / max(float(np.median(m)), 1e-300) for m in means.values())
    return int(np.argmin(score))


def _shared(demos: Any, views: dict, stats: dict, common: np.ndarray) -> int:
    """:func:`shared_nominal` over the demos every subtask learns from (a demo number of the full artifact)."""
    if all(len(v.index) == len(common) for v in views.values()):
        return int(common[shared_nominal({s: v[2] for s, v in stats.items()})])
    means = {}
    for s in stats:
        sub = demos.data["subtasks"][s]
        paths = split(sub["x"], sub["offsets"])
        means[s] = dtw_stats([paths[i] for i in common])[1]
    return int(common[shared_nominal(means)])


def run(cfg: Any, force: bool = False) -> Path:
    src = stage_path(cfg, "preprocess")
    out = stage_path(cfg, "select_nominal")
    ensure_outputs_free([out], force)
    demos = read_input(cfg, "preprocess")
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
    fixed = (_shared(demos, views, stats, common) if choice == "auto"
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
    write_artifact(out, new_artifact("nominal", cfg, [src], attrs, data), force=force)
    return out
