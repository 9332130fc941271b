"""One subtask's potential as ``rmp fit-potential`` makes it: the QP on the nominal, certified, σ widened while
sampled starts stall."""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from rmpcli.errors import FitError
from rmpcli.io.ragged import split
from rmpcli.learn.certificate import certify_potential
from rmpcli.learn.potential import QP, Potential, fit_biases, resolve_sigma, spurious_minima

log = logging.getLogger("rmpcli")


@dataclass(frozen=True)
class PotentialFit:
    """The ``potential`` and ``fit_potential`` config values the fit reads."""

    sigma: float | str  # subtask unit, or "auto": sigma_per_length × the demos' mean path length
    sigma_per_length: float  # dimensionless
    eta: float | str  # 1/subtask unit, or "auto": 1/σ before any widening
    qp: QP  # the QP's other settings (its sigma and eta are set per attempt)
    escalation: tuple[float, ...]  # the factors on σ tried in turn while starts stall (fit_potential.sigma_escalation)
    goal_tolerance_sigmas: float  # a start that ends within this × σ of the goal has arrived


def fit_subtask(s: str, sub: dict, idx: int, pf: PotentialFit, unit: str) -> tuple[dict, dict, dict]:
    """(fit record, certificate, arrays) of subtask ``s``: ``sub`` its demos (``subtasks/<s>`` of a demos artifact,
    the demos it learns from), ``idx`` the nominal among them. FitError when a certificate other than the
    stationary-point search fails."""
    x = split(sub["x"], sub["offsets"])[idx]
    u = split(sub["u"], sub["offsets"])[idx]
    length = float(np.linalg.norm(np.diff(x, axis=0), axis=1).sum()) or 1.0
    starts = np.concatenate(split(sub["x"], sub["offsets"]))[:: max(1, len(sub["x"]) // 200)]
    sigma0, sigma_rule = resolve_sigma(pf.sigma, pf.sigma_per_length, sub["path_length"])
    if sigma_rule["rule"] == "auto":
        log.info("fit-potential[%s]: sigma=auto: %g x the demos' mean path length %.4g %s = %.4g %s", s,
                 pf.sigma_per_length, sigma_rule["mean_path_length"], unit, sigma0, unit)
    if pf.eta == "auto":  # 1/σ before any escalation
        eta = 1.0 / sigma0
        log.info("fit-potential[%s]: eta=auto: 1/sigma = %.4g per %s", s, eta, unit)
    else:
        eta = float(pf.eta)
    tried = []
    t_sub = time.perf_counter()
    t_search = 0.0
    factors = [float(f) for f in pf.escalation]
    for n_try, factor in enumerate(factors):  # the configured σ first, larger ones only if it fails
        sigma = sigma0 * factor
        fit = fit_biases(x, u, replace(pf.qp, sigma=sigma, eta=eta))
        pot = Potential(x, fit.biases, sigma, eta, fit.tilt)
        step = sigma / 2
        t0 = time.perf_counter()
        stuck = spurious_minima(pot, starts, step=step, n_iter=int(3 * length / step) + 50,
                                goal_tol=pf.goal_tolerance_sigmas * sigma)
        t_search += time.perf_counter() - t0
        tried.append({"sigma": sigma, "n_spurious": int(len(stuck)), "direction_error": fit.direction_error})
        if len(stuck) == 0:
            break
        then = (f"widening sigma to {sigma0 * factors[n_try + 1]:.4g} {unit}" if n_try + 1 < len(factors) else
                "no wider sigma left (fit_potential.sigma_escalation): kept, its spurious_minima check failed")
        log.warning("fit-potential[%s]: %d of %d sampled starts stop away from the goal with sigma=%.4g %s (e.g. "
                    "at %s): %s", s, len(stuck), len(starts), sigma, unit, np.round(stuck[0], 4), then)
    cert = certify_potential(fit, length)
    cert["spurious_minima"] = {"value": float(tried[-1]["n_spurious"]), "limit": 0.0,
                               "passed": tried[-1]["n_spurious"] == 0, "n_starts": int(len(starts))}
    failed = [k for k, v in cert.items() if not v["passed"] and k != "spurious_minima"]
    if failed:
        k = failed[0]
        raise FitError(f"fit-potential[{s}]: certificate check {k}={cert[k]['value']:.3g} exceeds "
                       f"{cert[k]['limit']:g}; try another potential.sigma / potential.eta")
    info = {k: v for k, v in asdict(fit).items() if k not in ("biases", "tilt")}
    record = {"sigma": sigma, "sigma_rule": sigma_rule, "sigma_tried": tried, "eta": eta, "ridge": pf.qp.ridge,
              "min_slope": pf.qp.min_slope, "max_slope": pf.qp.max_slope, "nominal": idx, **info}
    record["stage_time_s"] = time.perf_counter() - t_sub
    log.info("fit-potential[%s]: %.2f s (QP %s in %.0f ms, stationary-point search from %d starts in %.0f ms); "
             "|grad Φ(goal)| %.1e from the QP, cancelled by a tilt of norm %.1e; direction error (mean |û + ∇Φ| on "
             "the nominal) %.3f; all three dimensionless", s,
             record["stage_time_s"], fit.status, fit.solve_time_s * 1e3, len(starts), t_search * 1e3,
             fit.qp_grad_goal_norm, float(np.linalg.norm(fit.tilt)), fit.direction_error)
    return record, cert, {"centers": x, "biases": fit.biases, "tilt": fit.tilt}
