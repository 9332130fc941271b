"""The warped-demonstration potential of Rana et al. (2019), docs/method.md §3, and its bias QP (eq. 7): the
fit; :mod:`rmpcli.engine.potential` holds the evaluation (the one implementation)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rmpcli.errors import FitError


def resolve_sigma(sigma: float | str, per_length: float, path_lengths: np.ndarray) -> tuple[float, dict]:
    """The potential's σ (subtask unit) from ``potential.sigma``: a number as given, or ``"auto"`` =
    ``per_length`` (dimensionless) × the mean of ``path_lengths`` (K,), the subtask's demos' path lengths
    in its unit. Returns σ and what it was derived from (stored in the fit attrs)."""
    if sigma != "auto":
        return float(sigma), {"rule": "fixed"}
    lengths = np.asarray(path_lengths, dtype=np.float64).reshape(-1)
    mean = float(lengths.mean()) if lengths.size else 0.0
    if not mean > 0:
        raise FitError("potential.sigma=auto: the demonstrations have no path length; give potential.sigma a number")
    return per_length * mean, {"rule": "auto", "per_length": float(per_length), "mean_path_length": mean}


class Potential:
    """Φ and ∇Φ of one subtask (numpy float64 in and out), evaluated by
    :mod:`rmpcli.engine.potential`: ``centers`` (T, m), ``biases`` (T,), ``tilt`` (m,) (subtask units;
    the tilt is dimensionless), ``sigma``, ``1/eta`` lengths in the subtask unit.

    Notation (one subtask space of dimension m; batch B; T nominal points):

    - ``centers`` ζ*: (T, m) nominal demonstration points, subtask units (m or mm), goal last.
    - ``biases`` φ0: (T,) potential offsets, subtask units (the potential is a length: its
      gradient is dimensionless with magnitude ~1 away from the demonstration).
    - ``x``: (B, m) query points; ``value``: (B,); ``grad``: (B, m).

    Φ(x) = Σ_t w_t(x) (φ⊥_t(x) + φ0_t),  w = softmax_t(-‖x - ζ_t‖² / 2σ²),
    φ⊥_t(x) = (1/η) log(e^{η r_t} + e^{-η r_t}),  r_t = ‖x - ζ_t‖.

    The gradient is analytic and *affine in the biases*: ∇Φ(x) = c(x) + A(x) φ0 (:meth:`grad_affine`),
    which makes the fit a small convex QP (eq. 7, :func:`fit_biases`)."""

    def __init__(self, centers: np.ndarray, biases: np.ndarray, sigma: float, eta: float,
                 tilt: np.ndarray | None = None) -> None:
        if not (sigma > 0 and eta > 0):
            raise FitError(f"potential.sigma={sigma} and potential.eta={eta} must both be > 0")
        self.centers = np.ascontiguousarray(np.asarray(centers, dtype=np.float64))
        if self.centers.ndim != 2:
            raise ValueError(f"centers must be (T, m), got {self.centers.shape}")
        self.biases = np.ascontiguousarray(np.asarray(biases, dtype=np.float64).reshape(-1))
        self.sigma = float(sigma)
        self.eta = float(eta)
        # goal correction: Φ(x) - tiltᵀ(x - goal) cancels a residual ∇Φ(goal) exactly (see fit_biases)
        self.tilt = np.zeros(self.dim) if tilt is None else np.ascontiguousarray(
            np.asarray(tilt, dtype=np.float64).reshape(self.dim))

    @property
    def dim(self) -> int:
        return int(self.centers.shape[1])

    @property
    def goal(self) -> np.ndarray:
        return self.centers[-1]

    def _rows(self, x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, self.dim))

    def value_and_grad(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Φ (B,) and ∇Φ (B, m) at x (B, m)."""
        from rmpcli.engine.potential import value_grad_batch

        return value_grad_batch(self._rows(x), self.centers, self.biases, self.tilt, self.sigma, self.eta)

    def value(self, x: np.ndarray) -> np.ndarray:
        """Φ(x), (B,)."""
        return self.value_and_grad(x)[0]

    def grad(self, x: np.ndarray) -> np.ndarray:
        """∇Φ(x), (B, m)."""
        return self.value_and_grad(x)[1]

    def grad_affine(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c, A) with ∇Φ(x) = c + A @ φ0: c (B, m), A (B, m, T)."""
        from rmpcli.engine.potential import grad_affine_batch

        return grad_affine_batch(self._rows(x), self.centers, self.tilt, self.sigma, self.eta)


@dataclass
class BiasFit:
    """Result of the bias QP. Residuals are ≥ 0 violations (0 = satisfied exactly)."""

    biases: np.ndarray  # (T,) subtask units
    tilt: np.ndarray  # (m,) goal correction (dimensionless); zero when the QP met ∇Φ(goal)=0 itself
    goal_constraint: str  # "exact" or "relaxed" (see fit_biases)
    objective: float
    qp_grad_goal_norm: float  # ‖∇Φ(goal)‖ reached by the QP's biases alone, before the tilt
    grad_goal_norm: float  # ‖∇Φ(goal)‖ of the final potential (with the tilt), dimensionless
    max_monotone_violation: float  # max_t (φ0_{t+1} - φ0_t)_+
    min_bias: float  # min φ0 (must be ≥ 0)
    direction_error: float  # mean ‖û_t + ∇Φ(ζ_t)‖ over the nominal (dimensionless)
    solver: str
    status: str
    solve_time_s: float


@dataclass(frozen=True)
class QP:
    """The potential's form and the settings of the QP of eq. (7) (:func:`fit_biases`)."""

    sigma: float  # subtask unit: the RBF width σ of the potential
    eta: float  # 1/subtask unit: the potential's softness η
    ridge: float  # dimensionless ridge λ on φ0 / L (L: the nominal's path length)
    solver: str = "CLARABEL"  # cvxpy solver name
    goal_constraint: str = "penalty"  # penalty: goal_weight·‖∇Φ(goal)‖² + a tilt; exact: the literal ∇Φ(goal) = 0
    goal_weight: float = 1e3  # dimensionless weight of that penalty
    min_slope: float = 0.0  # dimensionless: φ0_t - φ0_{t+1} ≥ min_slope·‖ζ_t - ζ_{t+1}‖
    max_slope: float = float("inf")  # dimensionless: and ≤ max_slope·‖ζ_t - ζ_{t+1}‖ (no bias cliff)


def fit_biases(centers: np.ndarray, directions: np.ndarray, qp: QP) -> BiasFit:
    """Solve the QP of eq. (7) for the biases φ0 (cvxpy).

    ``centers`` (T, m) is the nominal ending at the goal, ``directions`` (T, m) its unit
    directions of motion. Objective (1/T) Σ ‖û_t + c_t + A_t φ0‖² + λ‖φ0‖², written as
    φ0ᵀ G φ0 + 2 gᵀ φ0 with the Gram matrix G precomputed (fast and well conditioned);
    constraints 0 ≤ φ0_T ≤ φ0_{t+1} ≤ φ0_t and c_T + A_T φ0 = 0 (∇Φ(goal) = 0). The QP is
    solved for φ0 / L (L: the nominal's path length), so ``ridge`` λ is dimensionless.

    The literal equality is often infeasible, or feasible only with huge biases that wreck the
    fit: the biases can move ∇Φ(goal) only inside the cone spanned by the nominal's last
    points, and a path that curves within ~σ of the goal leaves the φ⊥ part of ∇Φ(goal)
    outside it (seen on LASA Sshape, Angle, GShape). So by default (``goal_constraint=
    "penalty"``) the equality becomes a penalty ``goal_weight·‖∇Φ(goal)‖²`` and the small
    residual g = ∇Φ(goal) is cancelled exactly by a linear tilt, Φ(x) - gᵀ(x - goal);
    ``"exact"`` keeps the paper's literal constraint. With ‖g‖ < 1 the
    tilted potential still grows without bound (its far-field slope is ≥ 1 - ‖g‖) and is
    bounded below, so the Lyapunov argument is unchanged; ‖g‖ is stored and checked.
    """
    import cvxpy as cp

    c_np, a_np = _affine_at(centers, qp.sigma, qp.eta)
    n_pts = centers.shape[0]
    # solve for dimensionless biases b̃ = φ0 / L (L = nominal path length): well conditioned
    # whatever the data's unit, and the ridge λ‖b̃‖² is scale-free
    length = float(np.linalg.norm(np.diff(centers, axis=0), axis=1).sum()) or 1.0
    a_np = a_np * length
    rhs = directions + c_np  # (T, m)
    a_flat = a_np.reshape(-1, n_pts)  # (T*m, T)
    gram = a_flat.T @ a_flat / n_pts + qp.ridge * np.eye(n_pts)
    lin = a_flat.T @ rhs.reshape(-1) / n_pts
    t0 = time.perf_counter()
    b = cp.Variable(n_pts)
    seg = np.linalg.norm(np.diff(centers, axis=0), axis=1) / length
    cons, gram_q, lin_q = _constraints(b, qp, seg, a_np, c_np, gram, lin)
    prob = cp.Problem(cp.Minimize(cp.quad_form(b, cp.psd_wrap(0.5 * (gram_q + gram_q.T))) + 2 * lin_q @ b), cons)
    _solve(prob, qp.solver)
    if prob.status not in ("optimal", "optimal_inaccurate") or b.value is None:
        hint = " (the literal ∇Φ(goal)=0 is often infeasible: use fit_potential.goal_constraint=penalty)"
        raise FitError(
            f"potential QP is {prob.status} with solver {qp.solver} for sigma={qp.sigma:g}, eta={qp.eta:g}"
            + (hint if qp.goal_constraint == "exact" else "; try another potential.sigma")
        )
    dt = time.perf_counter() - t0
    bias_scaled = _project(np.asarray(b.value, dtype=np.float64), qp.min_slope, seg)
    g_all = c_np + np.einsum("tmk,k->tm", a_np, bias_scaled)
    bias = bias_scaled * length
    tilt = g_all[-1].copy()  # ~1e-12 in "exact" mode
    g_final = g_all - tilt
    return BiasFit(
        biases=bias,
        tilt=tilt,
        goal_constraint=qp.goal_constraint,
        objective=float(np.mean(((directions + g_all) ** 2).sum(1)) + qp.ridge * float(bias_scaled @ bias_scaled)),
        qp_grad_goal_norm=float(np.linalg.norm(g_all[-1])),
        grad_goal_norm=float(np.linalg.norm(g_final[-1])),
        max_monotone_violation=float(max(np.max(bias[1:] - bias[:-1] + qp.min_slope * seg * length), 0.0)),
        min_bias=float(bias.min()),
        direction_error=float(np.linalg.norm(directions + g_final, axis=1).mean()),
        solver=qp.solver,
        status=str(prob.status),
        solve_time_s=dt,
    )


def _constraints(b: Any, qp: QP, seg: np.ndarray, a_np: np.ndarray, c_np: np.ndarray, gram: np.ndarray,
                 lin: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
    """The QP's constraints on b̃ (``seg`` (T-1,) the nominal's segment lengths / L) and its quadratic and
    linear terms, with the goal's penalty added (``goal_constraint=penalty``) or as an equality (``exact``)."""
    # φ0_t - φ0_{t+1} ≥ min_slope·‖ζ_t - ζ_{t+1}‖ (the paper's constraint is min_slope = 0); a
    # positive slope keeps a descent along the whole nominal, so no flat stretch can hold a
    # spurious equilibrium (in units of b̃ = φ0 / L the step is min_slope·ℓ_t / L)
    mono = [b[-1] >= 0, b[1:] <= b[:-1] - qp.min_slope * seg]
    if np.isfinite(qp.max_slope):
        # and ≤ max_slope·‖ζ_t - ζ_{t+1}‖: no bias cliff (a cliff at a slow, noisy demo start made
        # a spurious minimum beside the nominal's first point on the door task)
        mono.append(b[:-1] - b[1:] <= qp.max_slope * seg)
    if qp.goal_constraint == "exact":
        return [*mono, a_np[-1] @ b == -c_np[-1]], gram, lin
    if qp.goal_constraint == "penalty":
        a_goal = a_np[-1]
        return mono, gram + qp.goal_weight * a_goal.T @ a_goal, lin + qp.goal_weight * a_goal.T @ c_np[-1]
    raise FitError(f"fit_potential.goal_constraint={qp.goal_constraint!r}; use 'penalty' or 'exact'")


def _project(raw: np.ndarray, min_slope: float, seg: np.ndarray) -> np.ndarray:
    """Interior-point solutions violate the constraints by ~solver tolerance: projected onto the feasible set
    (a running max from the goal backwards), a change of that same tiny size."""
    raw = np.maximum(raw, 0.0)
    if min_slope == 0.0:
        return np.maximum.accumulate(raw[::-1])[::-1].copy()
    # the same projection on the slack: b_t - Σ_{s≥t} slope·seg_s must be non-increasing
    ramp = np.r_[np.cumsum((min_slope * seg)[::-1])[::-1], 0.0]
    return (np.maximum.accumulate((raw - ramp)[::-1])[::-1] + ramp).copy()


def _solve(prob: Any, solver: str) -> None:
    import logging
    import warnings

    import cvxpy as cp

    try:
        with warnings.catch_warnings(record=True) as caught:  # cvxpy warns "may be inaccurate" on stderr
            warnings.simplefilter("always")
            prob.solve(solver=solver)
        if caught:
            # the status (e.g. optimal_inaccurate) is stored in the fit; residuals and the goal
            # gradient are checked independently by the certificate
            logging.getLogger("rmpcli").info("potential QP (%s): %s; status %s", solver,
                                             str(caught[0].message).split(".")[0], prob.status)
    except cp.error.SolverError as exc:
        raise FitError(f"potential QP: solver {solver} failed ({exc}); try fit_potential.solver=CLARABEL") from exc


def _affine_at(centers: np.ndarray, sigma: float, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """(c, A) of ∇Φ at the centers themselves: (T, m), (T, m, T), float64."""
    pot = Potential(centers, np.zeros(len(centers)), sigma, eta)
    return pot.grad_affine(pot.centers)


def log2_over_eta(eta: float) -> float:
    """Φ⊥ at its centre (the potential's floor contributed by the log-cosh term)."""
    return math.log(2.0) / eta


def spurious_minima(
    pot: Potential,
    starts: np.ndarray,
    *,
    step: float,
    n_iter: int,
    goal_tol: float,
    grad_tol: float = 0.05,
) -> np.ndarray:
    """Ends of a sampled gradient-flow search that stop away from the goal, (F, m).

    The equilibria of system (1) are the stationary points of Φ whatever the (positive
    definite) metric, so the search needs the potential only: x ← x - step·∇Φ(x)/max(‖∇Φ‖, 1)
    from every start (``starts`` (S, m), subtask units; ``step`` in the same unit, since ∇Φ is
    dimensionless; the cap keeps the flow from jumping over a basin), each start until it is within
    ``goal_tol`` of the goal or ‖∇Φ‖ < grad_tol/10 (:func:`rmpcli.engine.potential.gradient_flow`).
    An end farther than ``goal_tol`` from the goal with ‖∇Φ‖ < ``grad_tol`` is a stationary point
    other than the goal: a spurious minimum (or a slow saddle) of the field.
    """
    from rmpcli.engine.potential import PotentialField, gradient_flow

    x0 = np.ascontiguousarray(np.asarray(starts, dtype=np.float64).reshape(-1, pot.dim))
    field = PotentialField(pot.centers, pot.biases, pot.tilt, float(pot.sigma), float(pot.eta))
    x, gn = gradient_flow(x0, field, float(step), int(n_iter), float(goal_tol), 0.1 * float(grad_tol))
    far = np.linalg.norm(x - pot.goal, axis=1) > goal_tol
    return x[far & (gn < grad_tol)]
