"""The nominal demonstration shared by every subtask of one hand (select-nominal's ``auto``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.eval.curves import dtw_stats
from rmpcli.io.ragged import split


def shared_nominal(means: dict[str, np.ndarray]) -> int:
    """The demo index minimising Σ_s mean_s / median(mean_s) over the subtasks (each ``mean_s`` (K,)
    the mean DTW of each demo to the others in subtask s; dividing by the median makes every
    subtask count alike whatever its path lengths). One subtask: its own least mean DTW."""
    score = sum(np.asarray(m, dtype=np.float64) / max(float(np.median(m)), 1e-300) for m in means.values())
    return int(np.argmin(score))


def shared_over(demos: Any, views: dict, stats: dict, common: np.ndarray) -> int:
    """:func:`shared_nominal` over the demos every subtask learns from (a demo number of the full artifact)."""
    if all(len(v.index) == len(common) for v in views.values()):
        return int(common[shared_nominal({s: v[2] for s, v in stats.items()})])
    means = {}
    for s in stats:
        sub = demos.data["subtasks"][s]
        paths = split(sub["x"], sub["offsets"])
        means[s] = dtw_stats([paths[i] for i in common])[1]
    return int(common[shared_nominal(means)])
