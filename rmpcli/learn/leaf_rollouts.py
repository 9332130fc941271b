"""A learned leaf rolled out alone from its demos' starts: a point task's simulate and fit-metric's checks."""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.demos.tasks import mean_speed
from rmpcli.engine.point import LearnedLeaf, PointRollout
from rmpcli.io.ragged import split
from rmpcli.learn.settings import LeafRun


def horizons(run: LeafRun, demos: Any, idx: np.ndarray) -> tuple[np.ndarray, int]:
    """Each of demos ``idx``'s horizon (s), ``run.horizon_factor`` × its duration, and the steps of
    ``run.dt`` that cover the longest."""
    horizon = run.horizon_factor * np.asarray(demos.data["duration"])[idx]
    return horizon, int(np.ceil(horizon.max() / run.dt))


def leaf_rollouts(run: LeafRun, demos: Any, s: str, potential: Any, metric: Any, idx: np.ndarray,
                  progress: Any = None) -> tuple[PointRollout, float]:
    """Subtask ``s``'s learned leaf rolled out alone from the starts of demos ``idx`` (in the frame the
    leaf learned in: each demo ends at the origin) for :func:`horizons`' steps: the rollout and the gain
    (subtask unit/s²). ``metric`` None: the potential alone (identity metric)."""
    sub = demos.data["subtasks"][s]
    _, n_steps = horizons(run, demos, idx)
    starts = np.stack([p[0] for p in split(sub["raw_x"], sub["raw_offsets"])])[idx]
    speed = mean_speed(demos.data, s) if run.speed is None else run.speed
    gain = run.damping * speed
    leaf = LearnedLeaf(potential, metric, gain=gain, damping=run.damping)
    scale = float(np.abs(sub["raw_x"]).max())
    ro = leaf.rollout(starts, dt=run.dt, n_steps=n_steps, record_every=run.record_every, diverge_radius=1e3 * scale,
                      progress=progress)
    return ro, gain
