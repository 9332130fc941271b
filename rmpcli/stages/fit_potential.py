"""``rmp fit-potential``: the bias QP of eq. (7) on each subtask's nominal demonstration.

Layout (kind ``potential``): ``subtasks/s/centers`` (T, m) nominal points (subtask unit, goal
last, at the origin); ``subtasks/s/biases`` (T,) φ0 (unit); ``subtasks/s/tilt`` (m,) goal
correction (dimensionless). attrs ``fit`` {s: {sigma, sigma_rule (fixed, or auto with per_length and
mean_path_length), eta (1/unit; auto = 1/σ before escalation), ridge, grad_goal_norm, ...}},
``certificate`` {s: {check: {value, limit, passed}}}.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.demos.views import learning_view
from rmpcli.errors import FitError
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.learn.potential import Potential, fit_biases, resolve_sigma, spurious_minima
from rmpcli.stages.common import log, new_artifact, read_input, split, stage_path, subtasks


def certify_potential(fit: Any, length: float) -> dict:
    """Checks every fitted potential must pass (values, limits, verdicts); the sampled
    stationary-point search is added by :func:`run`."""
    checks = {
        "grad_goal_norm": (fit.grad_goal_norm, 1e-8),
        "monotone_violation_rel": (fit.max_monotone_violation / length, 1e-7),
        "negative_bias_rel": (max(-fit.min_bias, 0.0) / length, 1e-7),
        "tilt_norm": (float(np.linalg.norm(fit.tilt)), 0.5),
    }
    return {k: {"value": float(v), "limit": lim, "passed": bool(v <= lim)} for k, (v, lim) in checks.items()}


def run(cfg: Any, force: bool = False) -> Path:
    src = stage_path(cfg, "preprocess")
    nsrc = stage_path(cfg, "select_nominal")
    out = stage_path(cfg, "fit_potential")
    ensure_outputs_free([out], force)
    demos = read_input(cfg, "preprocess")
    nominal = read_input(cfg, "select_nominal")
    pc, fc = cfg.potential, cfg.fit_potential
    data: dict = {"subtasks": {}}
    fits: dict = {}
    certs: dict = {}
    for s in subtasks(demos):
        view = learning_view(demos, s)  # the demos this subtask learns from (its grasp group's)
        sub = view.demos.data["subtasks"][s]
        idx = view.local(int(nominal.attrs["nominal"][s]))
        x = split(sub["x"], sub["offsets"])[idx]
        u = split(sub["u"], sub["offsets"])[idx]
        length = float(np.linalg.norm(np.diff(x, axis=0), axis=1).sum()) or 1.0
        starts = np.concatenate(split(sub["x"], sub["offsets"]))[:: max(1, len(sub["x"]) // 200)]
        unit = demos.attrs["units"]
        sigma0, sigma_rule = resolve_sigma(pc.sigma, pc.sigma_per_length, sub["path_length"])
        if sigma_rule["rule"] == "auto":
            log.info("fit-potential[%s]: sigma=auto: %g x the demos' mean path length %.4g %s = %.4g %s", s,
                     pc.sigma_per_length, sigma_rule["mean_path_length"], unit, sigma0, unit)
        if pc.eta == "auto":  # 1/σ before any escalation
            eta = 1.0 / sigma0
            log.info("fit-potential[%s]: eta=auto: 1/sigma = %.4g per %s", s, eta, unit)
        else:
            eta = float(pc.eta)
        tried = []
        t_sub = time.perf_counter()
        t_search = 0.0
        factors = [float(f) for f in fc.sigma_escalation]
        for n_try, factor in enumerate(factors):  # the configured σ first, larger ones only if it fails
            sigma = sigma0 * factor
            fit = fit_biases(x, u, sigma=sigma, eta=eta, ridge=pc.ridge, solver=fc.solver.upper(),
                             goal_constraint=fc.goal_constraint, goal_weight=fc.goal_weight,
                             min_slope=pc.min_slope, max_slope=pc.max_slope)
            pot = Potential(x, fit.biases, sigma, eta, fit.tilt)
            step = sigma / 2
            t0 = time.perf_counter()
            stuck = spurious_minima(pot, starts, step=step, n_iter=int(3 * length / step) + 50,
                                    goal_tol=fc.goal_tolerance_sigmas * sigma)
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
            raise FitError(
                f"fit-potential[{s}]: certificate check {k}={cert[k]['value']:.3g} exceeds {cert[k]['limit']:g}; "
                "try another potential.sigma / potential.eta"
            )
        info = {k: v for k, v in asdict(fit).items() if k not in ("biases", "tilt")}
        fits[s] = {"sigma": sigma, "sigma_rule": sigma_rule, "sigma_tried": tried, "eta": eta, "ridge": pc.ridge,
                   "min_slope": pc.min_slope, "max_slope": pc.max_slope, "nominal": idx, **info}
        certs[s] = cert
        data["subtasks"][s] = {"centers": x, "biases": fit.biases, "tilt": fit.tilt}
        fits[s]["stage_time_s"] = time.perf_counter() - t_sub
        log.info("fit-potential[%s]: %.2f s (QP %s in %.0f ms, stationary-point search from %d starts in %.0f ms); "
                 "|grad Φ(goal)| %.1e from the QP, cancelled by a tilt of norm %.1e; direction error (mean |û + ∇Φ| on "
                 "the nominal) %.3f; all three dimensionless", s,
                 fits[s]["stage_time_s"], fit.status, fit.solve_time_s * 1e3, len(starts), t_search * 1e3,
                 fit.qp_grad_goal_norm, float(np.linalg.norm(fit.tilt)), fit.direction_error)
    attrs = {"task": demos.attrs["task"], "subtasks": subtasks(demos), "units": demos.attrs["units"],
             "fit": fits, "certificate": certs}
    write_artifact(out, new_artifact("potential", cfg, [src, nsrc], attrs, data), force=force)
    return out
