"""Where the robot rollouts start: the start set chosen by ``simulate.starts``."""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.errors import ConfigError


def robot_starts(sc: Any, q_demo: np.ndarray, durations: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start set of ``simulate.starts``: (q0 (R, 7) rad, demo_index (R,) (-1: none), horizon (R,) s).

    ``demos``: each demonstration's start. ``perturbed``: ``n_perturbed`` starts, demo
    ``i mod K``'s start plus a seeded uniform perturbation of ±``perturbation`` rad per joint,
    clipped 0.01 rad inside the limits. ``explicit``: the rows of ``start_q``.
    """
    k = len(q_demo)
    if sc.starts == "demos":
        q0, di = q_demo, np.arange(k)
    elif sc.starts == "perturbed":
        rng = np.random.default_rng(seed)
        di = np.arange(int(sc.n_perturbed)) % k
        q0 = q_demo[di] + rng.uniform(-sc.perturbation, sc.perturbation, size=(len(di), q_demo.shape[1]))
        q0 = np.clip(q0, lower + 0.01, upper - 0.01)
    else:
        q0 = np.asarray(sc.start_q, dtype=np.float64)
        if q0.ndim != 2 or q0.shape[1] != q_demo.shape[1] or not np.isfinite(q0).all():
            raise ConfigError(f"simulate.start_q must be a list of rows of {q_demo.shape[1]} finite joint angles "
                              f"(rad); got shape {q0.shape}")
        bad = np.argwhere((q0 < lower) | (q0 > upper))
        if bad.size:
            r, j = (int(v) for v in bad[0])
            raise ConfigError(f"simulate.start_q[{r}]: q{j + 1} = {q0[r, j]:.4g} rad is outside its joint limits "
                              f"[{lower[j]:.4g}, {upper[j]:.4g}] rad (robot.lower / robot.upper)")
        di = np.full(len(q0), -1)
    if sc.max_starts is not None:
        q0, di = q0[: int(sc.max_starts)], di[: int(sc.max_starts)]
    dur = np.where(di >= 0, durations[np.maximum(di, 0)], durations.mean())
    return q0, di, sc.horizon_factor * dur
