"""One subtask's metric fit as ``rmp fit-metric`` makes it: trained, certified, refitted while a certificate fails.

The certificates and the refit rule: ``docs/artifacts.md`` (kind ``metric``) and :func:`fit_certified`.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from rmpcli.demos.tasks import mean_speed
from rmpcli.engine.metric import MetricPack
from rmpcli.engine.point import LearnedLeaf
from rmpcli.errors import FitError
from rmpcli.io.ragged import split
from rmpcli.learn.certificate import (
    convergence_check,
    energy_rate_check,
    failures,
    flow_gain_check,
    tracking_check,
)
from rmpcli.learn.leaf_rollouts import horizons, leaf_rollouts
from rmpcli.learn.metric import certification_points, metric_to_arrays, min_eigenvalue
from rmpcli.learn.settings import CertifiedFit
from rmpcli.learn.training import train_subtask

log = logging.getLogger("rmpcli")


def fit_certified(mf: CertifiedFit, demos: Any, s: str, pot: Any, warp_cert: dict
                  ) -> tuple[dict, dict, dict, dict, dict]:
    """(architecture, fit record, certificates, metric arrays, histories) of subtask ``s``; ``pot`` its
    fitted potential, ``warp_cert`` the warp's certificate (empty without a warp).

    Certificates (rmpcli/learn/certificate.py): ``min_eigenvalue`` of M (> 0); ``energy_rate`` along rollouts
    from sampled starts; ``flow_gain`` (a collapsed metric); ``convergence``: the leaf alone from the start of
    every demo it learns from ends within ``mf.arrival.tolerance`` of its goal; robot tasks: ``tracking`` (the
    leaf alone follows its demos not much worse than its potential alone). ``advisory`` checks drive refits and
    are reported; build-tree refuses only the others. A failing fit is refitted with seed + 1000 k, k = 1 ..
    ``mf.refits``; the first that passes is kept, else the best (passed, then the most rollouts that arrive,
    then the nearest). Attempts: ``fit`` {s: {convergence: {..., attempt, seed, attempts}}}."""
    sub = demos.data["subtasks"][s]
    x, u = sub["x"], sub["u"]
    refits = mf.refits
    best: tuple | None = None
    tried: list[dict] = []
    for attempt in range(refits + 1):
        seed = mf.seed + 1000 * attempt
        model_t, fit, histories = train_subtask(s, x, u, np.asarray(sub["offsets"]), pot, mf.metric, seed,
                                                str(demos.attrs["units"]))
        arrays = metric_to_arrays(model_t)
        arch = model_t.architecture()
        # the certificates on the model as stored (float32 weights evaluated in float64)
        model = MetricPack.from_arrays(arch, arrays)
        lam = min_eigenvalue(model, certification_points(x, mf.cert.seed))
        if not lam > 0:
            raise FitError(f"fit-metric[{s}]: metric not positive definite (min eigenvalue {lam:.3g})")
        cert = {**warp_cert, "min_eigenvalue": {"value": lam, "limit": 0.0, "passed": True},
                "energy_rate": _energy_certificate(mf, demos, s, pot, model, x),
                "flow_gain": {**flow_gain_check(pot, model, x, mf.cert.min_flow_gain), "advisory": True}}
        conv, tracking = _alone(mf, demos, s, pot, model)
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


def _alone(mf: CertifiedFit, demos: Any, s: str, pot: Any, metric: Any) -> tuple[dict, dict | None]:
    """The leaf alone from its demos' starts: the convergence check, and (robot tasks) the tracking check."""
    idx = np.arange(len(demos.data["demo_names"]))
    ro, _ = leaf_rollouts(mf.run, demos, s, pot, metric, idx)
    tracking = None
    if mf.robot:
        sub = demos.data["subtasks"][s]
        tracking = tracking_check(ro, leaf_rollouts(mf.run, demos, s, pot, None, idx)[0],
                                  split(sub["raw_x"], sub["raw_offsets"]), mf.arrival.n_resample)
    conv = convergence_check(ro, horizons(mf.run, demos, idx)[0], mf.arrival.tolerance)
    return {**conv, "key": mf.arrival.key}, tracking


def _energy_certificate(mf: CertifiedFit, demos: Any, s: str, pot: Any, model: Any, x: np.ndarray) -> dict:
    """dE/dt ≤ 0 along rollouts of the leaf (rmpcli.learn.certificate) from
    ``mf.cert.starts`` starts sampled in the demos' box grown by 50 %, with the damping the rollouts use
    and the gain damping × the mean demonstrated speed."""
    speed = mean_speed(demos.data, s)
    damping = mf.run.damping
    leaf = LearnedLeaf(pot, model, gain=damping * speed, damping=damping)
    starts = certification_points(x, mf.cert.seed + 1, n=mf.cert.starts)[: mf.cert.starts]
    return energy_rate_check(leaf, starts, dt=mf.cert.dt, n_steps=mf.cert.steps)
