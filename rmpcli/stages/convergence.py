"""fit-metric's convergence certificate on point tasks (the leaf must arrive, not only dissipate energy:
rmpcli/learn/certificate.py). Here, not in rmpcli.learn, because it runs simulate's own rollouts
(rmpcli.sim.rollouts.leaf_rollouts)."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from rmpcli.learn.certificate import convergence_check
from rmpcli.sim.rollouts import leaf_rollouts

log = logging.getLogger("rmpcli")


def convergence(cfg: Any, demos: Any, s: str, pot: Any, metric: Any, seed: int, attempt: int) -> dict | None:
    """Point tasks: :func:`rmpcli.learn.certificate.convergence_check` of subtask ``s``'s leaf on
    simulate's own rollouts from every demo's start (:func:`rmpcli.sim.rollouts.leaf_rollouts`),
    within ``evaluate.converge_tolerance``; logged. ``None`` for robot tasks, where arrival is the whole
    tree's and ``rmp evaluate`` measures it."""
    if cfg.robot.name != "point":
        return None
    idx = np.arange(len(demos.data["demo_names"]))
    ro, _ = leaf_rollouts(cfg, demos, s, pot, metric, idx)
    horizon = float(cfg.simulate.horizon_factor) * np.asarray(demos.data["duration"])[idx]
    conv = convergence_check(ro, horizon, float(cfg.evaluate.converge_tolerance))
    refits = int(cfg.fit_metric.convergence_refits)
    if not conv["passed"]:
        then = (f"refitting with seed {seed + 1000}" if attempt < refits else
                "no refit left (fit_metric.convergence_refits): kept, its convergence certificate failed")
        log.warning("fit-metric[%s]: %d of %d rollouts from the demo starts end farther than "
                    "evaluate.converge_tolerance=%g %s from the goal (up to %.3g) after simulate.horizon_factor x "
                    "their duration: the metric stalls them (seed %d); %s", s,
                    conv["n_rollouts"] - conv["n_converged"], conv["n_rollouts"], conv["limit"],
                    demos.attrs["units"], conv["value"], seed, then)
    elif attempt:
        log.info("fit-metric[%s]: refit with seed %d: every rollout from the demo starts converges", s, seed)
    return conv
