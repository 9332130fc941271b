"""Stability and arrival certificates of a learned leaf: the energy of system (1) must not increase
(docs/method.md §1), the leaf must reach its goal, its metric must not collapse or spoil tracking."""

from __future__ import annotations

from typing import Any

import numpy as np

#: the largest relative dE/dt accepted (a correct leaf gives ≤ ~1e-9 with these differences)
ENERGY_RATE_LIMIT = 1e-6


def energy_rate(leaf: Any, x: np.ndarray, xd: np.ndarray, rel_step: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """dE/dt along the flow at the states (x, ẋ) (S, m) by central differences with h and h/2:
    returns both estimates (S,), (S,). ``h`` per state moves x by ``rel_step`` × the states' spread."""
    a = leaf.accel(x, xd)
    scale = float(np.abs(x).max()) or 1.0
    speed = np.linalg.norm(xd, axis=1)
    h = rel_step * scale / np.maximum(speed, 1e-300)
    h = np.minimum(h, rel_step * np.maximum(speed, 1e-300) / np.maximum(np.linalg.norm(a, axis=1), 1e-300))

    def rate(hh: np.ndarray) -> np.ndarray:
        d = hh[:, None]
        return (leaf.energy(x + d * xd, xd + d * a) - leaf.energy(x - d * xd, xd - d * a)) / (2 * hh)

    return rate(h), rate(h / 2)


def energy_rate_check(leaf: Any, starts: np.ndarray, dt: float = 0.01, n_steps: int = 300,
                      record_every: int = 3, max_halvings: int = 3) -> dict:
    """{value, limit, passed, n_states, n_kinks}: the relative max dE/dt along rollouts from
    ``starts`` (N, m) in the subtask unit, step ``dt`` s (``leaf``: :class:`rmpcli.engine.point.LearnedLeaf`).

    For the learned leaf a = -M⁻¹(k∇Φ + ξ_M) - γ ẋ the energy E(x, ẋ) = ½ ẋᵀM(x)ẋ + kΦ(x) obeys, exactly,
    dE/dt = -γ ẋᵀMẋ ≤ 0. At every recorded state dE/dt along the flow is measured by central finite
    differences of E, (E(x + hẋ, ẋ + ha) − E(x − hẋ, ẋ − ha))/2h (:func:`energy_rate`) — an answer
    independent of the analytic ξ_M and ∇Φ the dynamics use (E needs only Φ and L). Any inconsistency between
    Φ, M, ξ_M and the dynamics — a wrong curvature term, a gradient that is not Φ's, an indefinite metric —
    shows up as dE/dt > 0 somewhere.

    The metric is piecewise linear (ReLU), so a difference that straddles a kink is not a derivative: each
    state is differenced with h and h/2, and states where the two disagree by more than 1e-8 of the largest
    dissipation are left out and counted (``n_kinks``). ``value``: max over states of dE/dt, divided by the
    largest dissipation γ ẋᵀMẋ seen (dimensionless; ≤ 0 up to ~1e-9 for a correct leaf).

    The rollouts use the energy-guarded integrator (at most ``max_halvings`` step halvings) only
    to visit plausible states; dE/dt itself is measured at each of them."""
    ro = leaf.rollout(starts, dt=dt, n_steps=n_steps, record_every=record_every, max_halvings=max_halvings)
    m = ro.x.shape[-1]
    x = ro.x.reshape(-1, m)
    xd = ro.xd.reshape(-1, m)
    keep = np.isfinite(x).all(1) & np.isfinite(xd).all(1) & (np.abs(xd).sum(1) > 0)
    x, xd = np.ascontiguousarray(x[keep]), np.ascontiguousarray(xd[keep])
    if x.shape[0] == 0:
        return {"value": 0.0, "limit": ENERGY_RATE_LIMIT, "passed": True, "n_states": 0, "n_kinks": 0}
    r1, r2 = energy_rate(leaf, x, xd)
    M = leaf.metric_matrix(x)
    diss = leaf.damping * np.einsum("bi,bij,bj->b", xd, M, xd)
    dmax = max(float(diss.max()), np.finfo(np.float64).tiny)
    smooth = np.abs(r1 - r2) <= 1e-8 * dmax
    value = float(r2[smooth].max() / dmax) if smooth.any() else 0.0
    return {"value": value, "limit": ENERGY_RATE_LIMIT, "passed": bool(value <= ENERGY_RATE_LIMIT),
            "n_states": int(smooth.sum()), "n_kinks": int((~smooth).sum())}


def convergence_check(ro: Any, horizon: np.ndarray, tolerance: float) -> dict:
    """{value, limit, passed, n_rollouts, n_converged}: the largest distance to the goal (the origin)
    of rollouts ``ro`` (:class:`~rmpcli.engine.point.PointRollout`, B rollouts) at each one's
    ``horizon`` (B,) s, against ``tolerance`` (subtask unit), as ``rmp evaluate`` measures it.

    A stable leaf can still fail to arrive: where the learned metric grows large, −M⁻¹∇Φ ≈ 0 while ∇Φ is
    not, and the state crawls; energy decreases there, so :func:`energy_rate_check` passes. This check
    measures arrival instead, on the rollouts of a point task's simulate
    (:func:`rmpcli.sim.rollouts.leaf_rollouts`)."""
    t = np.asarray(ro.t)
    finals = []
    for r, hz in enumerate(np.asarray(horizon, dtype=np.float64)):
        k = min(int(np.searchsorted(t, hz - 1e-9)), len(t) - 1)
        x = ro.x[: k + 1, r]
        x = x[np.isfinite(x).all(1)]
        finals.append(float(np.linalg.norm(x[-1])) if len(x) else float("inf"))
    value = max(finals) if finals else 0.0
    return {"value": value, "limit": float(tolerance), "passed": bool(value < tolerance),
            "n_rollouts": len(finals), "n_converged": int(sum(f < tolerance for f in finals))}


#: ``flow_gain``: below this median of ‖M⁻¹∇Φ‖ / ‖∇Φ‖ over the demos' points a metric has collapsed (grown
#: large along the demos): its leaf is stable but needs over 1/0.3 ≈ 3x the demonstrated time along them, when
#: the horizons are 3-5x (``fit_metric.min_flow_gain``). Measured: the shipped drawer's default leaves 0.74-0.85,
#: path-loss fits 0.45-0.5, generated reaches 0.21-1.04, smoke-sized (60 updates) fits 0.34-0.42, the collapsed
#: leaf of a user's task 0.27.
FLOW_GAIN_LIMIT = 0.3


def flow_gain_check(potential: Any, metric: Any, x: np.ndarray, limit: float = FLOW_GAIN_LIMIT) -> dict:
    """{value, limit, passed, n_points}: the median over the points ``x`` (N, m) (the demos) of
    ‖M(x)⁻¹ ∇Φ(x)‖ / ‖∇Φ(x)‖, dimensionless: how much the metric slows the potential's pull where the
    leaf was taught (1 for the identity metric). ``metric``: a MetricPack, or None (identity)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    g = potential.grad(x)
    norm = np.linalg.norm(g, axis=1)
    keep = norm > 1e-9 * max(float(norm.max(initial=0.0)), 1e-300)
    if metric is None or not keep.any():
        return {"value": 1.0, "limit": limit, "passed": bool(1.0 >= limit), "n_points": int(keep.sum())}
    a = np.linalg.solve(metric.M(x[keep]), g[keep][..., None])[..., 0]
    value = float(np.median(np.linalg.norm(a, axis=1) / norm[keep]))
    return {"value": value, "limit": limit, "passed": bool(value >= limit),
            "n_points": int(keep.sum())}


#: ``tracking``: a robot leaf whose metric makes it follow its demos this much worse than its potential alone (the
#: identity metric) is a failed fit. Measured (mean own-demo DTW, learned / identity): the shipped drawer and door
#: leaves 0.3-0.55, generated 1 m and 0.4 m reaches 0.8-1.1 (their demos differ more than any field follows), the
#: drawer leaf one training seed left 1.6x worse than its potential (DTW 43 against 27 mm; the tree's 33 mm against
#: 15-17 mm at the neighbouring sigmas: docs/benchmarks/sigma_sensitivity.md).
TRACKING_LIMIT = 1.25


def tracking_check(learned: Any, identity: Any, demos: list[np.ndarray], n: int = 250) -> dict:
    """{value, limit, passed, advisory, learned, identity}: rollouts of a leaf alone from each demo's start,
    ``learned`` (with its metric) and ``identity`` (its potential alone) (:class:`PointRollout`, K rollouts),
    against ``demos`` (K paths, (T_k, m)): the mean over k of the DTW per point (``n`` arc-length points) of
    rollout k to demo k, learned / identity (dimensionless)."""
    from rmpcli.eval.curves import dtw_distance, resample_arclength

    def mean_dtw(ro: Any) -> float:
        out = []
        for k, demo in enumerate(demos):
            x = ro.x[:, k]
            x = x[np.isfinite(x).all(1)]
            out.append(dtw_distance(resample_arclength(x, n), resample_arclength(demo, n)) / n)
        return float(np.mean(out))

    a, b = mean_dtw(learned), mean_dtw(identity)
    value = a / max(b, 1e-300)
    return {"value": value, "limit": TRACKING_LIMIT, "passed": bool(value <= TRACKING_LIMIT), "advisory": True,
            "learned": a, "identity": b}


def failures(cert: dict, conv: dict, units: str) -> list[str]:
    """One phrase per failed check of a leaf's certificates ``cert`` (``conv``: its convergence check with the
    tolerance's config key, ``key``), for fit-metric's log."""
    why = []
    if not cert["energy_rate"]["passed"]:
        why.append("its energy certificate failed")
    if not cert["flow_gain"]["passed"]:
        fg = cert["flow_gain"]
        why.append(f"its metric collapsed: median |M^-1 grad Phi| / |grad Phi| on the demos {fg['value']:.2f} "
                   f"(limit {fg['limit']:g}), the leaf would crawl")
    if not conv["passed"]:
        why.append(f"{conv['n_rollouts'] - conv['n_converged']} of {conv['n_rollouts']} rollouts from the demo "
                   f"starts end farther than {conv['key']}={conv['limit']:g} {units} from the goal (up to "
                   f"{conv['value']:.3g}) after simulate.horizon_factor x their duration")
    tr = cert.get("tracking")
    if tr and not tr["passed"]:
        why.append(f"with its metric the leaf alone follows its demos {tr['value']:.2f}x worse than its potential "
                   f"alone (DTW per point {tr['learned']:.3g} against {tr['identity']:.3g} {units}; limit "
                   f"{tr['limit']:g}x)")
    return why


def certify_potential(fit: Any, length: float) -> dict:
    """Checks every fitted potential must pass (values, limits, verdicts); the sampled
    stationary-point search is added by ``rmp fit-potential``."""
    checks = {
        "grad_goal_norm": (fit.grad_goal_norm, 1e-8),
        "monotone_violation_rel": (fit.max_monotone_violation / length, 1e-7),
        "negative_bias_rel": (max(-fit.min_bias, 0.0) / length, 1e-7),
        "tilt_norm": (float(np.linalg.norm(fit.tilt)), 0.5),
    }
    return {k: {"value": float(v), "limit": lim, "passed": bool(v <= lim)} for k, (v, lim) in checks.items()}
