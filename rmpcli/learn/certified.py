"""One subtask's metric fit as ``rmp fit-metric`` makes it: trained, certified, refitted while it fails.

Certificates (``certificate`` {s: {check: {value, limit, passed}}}; rmpcli/learn/certificate.py): ``min_eigenvalue``
of M (> 0); ``energy_rate`` along rollouts from sampled starts; ``flow_gain`` (a collapsed metric); ``convergence``:
the leaf alone (:func:`rmpcli.sim.rollouts.leaf_rollouts`) from the start of every demo it learns from ends within
``evaluate.converge_tolerance`` (robot tasks: ``success_tolerance``) of its goal; robot tasks: ``tracking`` (the
leaf alone follows its demos not much worse than its potential alone). ``advisory`` checks drive refits and are
reported; build-tree refuses only the others. A failing fit is refitted with seed + 1000 k, k = 1 ..
``fit_metric.convergence_refits``; the first that passes is kept, else the best (passed, then the most rollouts
that arrive, then the nearest). Attempts: ``fit`` {s: {convergence: {..., attempt, seed, attempts}}}.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from rmpcli.demos.tasks import mean_speed
from rmpcli.engine.metric import MetricPack
from rmpcli.errors import FitError
from rmpcli.io.ragged import split
from rmpcli.learn.certificate import (
    convergence_check,
    energy_rate_check,
    failures,
    flow_gain_check,
    tracking_check,
)
from rmpcli.learn.metric import certification_points, metric_to_arrays, min_eigenvalue
from rmpcli.learn.training import train_subtask
from rmpcli.sim.rollouts import horizons, leaf_rollouts

log = logging.getLogger("rmpcli")


def fit_certified(cfg: Any, demos: Any, s: str, pot: Any, warp_cert: dict) -> tuple[dict, dict, dict, dict, dict]:
    """(architecture, fit record, certificates, metric arrays, histories) of subtask ``s``; ``pot`` its
    fitted potential, ``warp_cert`` the warp's certificate (empty without a warp)."""
    sub = demos.data["subtasks"][s]
    x, u = sub["x"], sub["u"]
    refits = int(cfg.fit_metric.convergence_refits)
    best: tuple | None = None
    tried: list[dict] = []
    for attempt in range(refits + 1):
        seed = int(cfg.seed) + 1000 * attempt
        model_t, fit, histories = train_subtask(s, x, u, np.asarray(sub["offsets"]), pot, cfg.metric, seed,
                                                str(demos.attrs["units"]))
        arrays = metric_to_arrays(model_t)
        arch = model_t.architecture()
        # the certificates on the model as stored (float32 weights evaluated in float64)
        model = MetricPack.from_arrays(arch, arrays)
        lam = min_eigenvalue(model, certification_points(x, int(cfg.seed)))
        if not lam > 0:
            raise FitError(f"fit-metric[{s}]: metric not positive definite (min eigenvalue {lam:.3g})")
        cert = {**warp_cert, "min_eigenvalue": {"value": lam, "limit": 0.0, "passed": True},
                "energy_rate": _energy_certificate(cfg, demos, s, pot, model, x),
                "flow_gain": {**flow_gain_check(pot, model, x, float(cfg.fit_metric.min_flow_gain)), "advisory": True}}
        conv, tracking = _alone(cfg, demos, s, pot, model)
        cert["convergence"] = {**{k: conv[k] for k in ("value", "limit", "passed")},
                               **({"advisory": True} if tracking else {})}
        cert.update({"tracking": tracking} if tracking else {})
        passed = all(c["passed"] for c in cert.values())
        spent = fit["train_time_s"] + fit.get("path", {}).get("train_time_s", 0.0)
        tried.append({"seed": seed, "passed": passed, "value": conv["value"], "n_converged": conv["n_converged"],
                      "train_time_s": spent})
        score = (passed, conv["n_converged"], -conv["value"])
        if best is None or score > best[0]:
            best = (score, arch, fit, cert, arrays, histories, conv, attempt, seed)
        _log(s, conv, passed, seed, attempt, refits, str(demos.attrs["units"]), cert)
        if passed:
            break
    assert best is not None
    _, arch, fit, cert, arrays, histories, conv, attempt, seed = best
    fit["convergence"] = {**conv, "attempt": attempt, "seed": seed, "attempts": tried,
                          "discarded_train_time_s": float(sum(t["train_time_s"] for i, t in enumerate(tried)
                                                              if i != attempt))}
    return arch, fit, cert, arrays, histories


def _log(s: str, conv: dict, passed: bool, seed: int, attempt: int, refits: int, units: str, cert: dict) -> None:
    if passed:
        if attempt:
            log.info("fit-metric[%s]: refit with seed %d: every certificate passes, and every rollout from the "
                     "demo starts arrives", s, seed)
        return
    why = failures(cert, conv, units)
    then = (f"refitting with seed {seed + 1000}" if attempt < refits else
            "no refit left (fit_metric.convergence_refits): the best fit is kept, its certificate failed")
    log.warning("fit-metric[%s]: %s (seed %d); %s", s, "; ".join(why) or "a certificate failed", seed, then)


def _alone(cfg: Any, demos: Any, s: str, pot: Any, metric: Any) -> tuple[dict, dict | None]:
    """The leaf alone from its demos' starts: the convergence check, and (robot tasks) the tracking check."""
    idx = np.arange(len(demos.data["demo_names"]))
    ro, _ = leaf_rollouts(cfg, demos, s, pot, metric, idx)
    tracking = None
    if cfg.robot.name != "point":
        sub = demos.data["subtasks"][s]
        tracking = tracking_check(ro, leaf_rollouts(cfg, demos, s, pot, None, idx)[0],
                                  split(sub["raw_x"], sub["raw_offsets"]), int(cfg.evaluate.n_resample))
    key = "converge_tolerance" if cfg.robot.name == "point" else "success_tolerance"
    conv = convergence_check(ro, horizons(cfg, demos, idx)[0], float(cfg.evaluate[key]))
    return {**conv, "key": f"evaluate.{key}"}, tracking


def _energy_certificate(cfg: Any, demos: Any, s: str, pot: Any, model: Any, x: np.ndarray) -> dict:
    """dE/dt ≤ 0 along rollouts of the leaf (rmpcli.learn.certificate) from
    ``fit_metric.cert_starts`` starts sampled in the demos' box grown by 50 %, with the gain and
    damping the rollouts use (simulate.damping × the mean demonstrated speed)."""
    from rmpcli.engine.point import LearnedLeaf

    fm = cfg.fit_metric
    speed = mean_speed(demos.data, s)
    damping = float(cfg.simulate.damping)
    leaf = LearnedLeaf(pot, model, gain=damping * speed, damping=damping)
    starts = certification_points(x, int(cfg.seed) + 1, n=int(fm.cert_starts))[: int(fm.cert_starts)]
    return energy_rate_check(leaf, starts, dt=float(fm.cert_dt), n_steps=int(fm.cert_steps))
