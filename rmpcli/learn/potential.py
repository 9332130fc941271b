"""The warped-demonstration potential of Rana et al. (2019), METHOD.md §3, and its bias QP.

Notation (one subtask space of dimension m; batch B; T nominal points):

- ``centers`` ζ*: (T, m) nominal demonstration points, subtask units (m or mm), goal last.
- ``biases`` φ0: (T,) potential offsets, subtask units (the potential is a length: its
  gradient is dimensionless with magnitude ~1 away from the demonstration).
- ``x``: (B, m) query points; ``value``: (B,); ``grad``: (B, m).

Φ(x) = Σ_t w_t(x) (φ⊥_t(x) + φ0_t),  w = softmax_t(-‖x - ζ_t‖² / 2σ²),
φ⊥_t(x) = (1/η) log(e^{η r_t} + e^{-η r_t}),  r_t = ‖x - ζ_t‖.

The gradient is analytic and *affine in the biases*: ∇Φ(x) = c(x) + A(x) φ0, which makes the
fit a small convex QP (eq. 7).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from rmpcli.errors import FitError


@dataclass
class _Terms:
    d: torch.Tensor  # (B, T, m) x - ζ_t
    r: torch.Tensor  # (B, T) distances
    w: torch.Tensor  # (B, T) normalised Gaussian weights
    phi_perp: torch.Tensor  # (B, T) log-cosh elements
    e: torch.Tensor  # (B, T, m) ∇w_t = w_t (d̄ - d_t) / σ²


class Potential:
    """Batched evaluation of Φ and ∇Φ in torch (any float dtype; float64 for fitting/tests)."""

    def __init__(
        self,
        centers: torch.Tensor,
        biases: torch.Tensor,
        sigma: float,
        eta: float,
        tilt: torch.Tensor | None = None,
    ) -> None:
        if sigma <= 0 or eta <= 0:
            raise FitError(f"potential.sigma={sigma} and potential.eta={eta} must both be > 0")
        self.centers = centers
        self.biases = biases
        self.sigma = float(sigma)
        self.eta = float(eta)
        # goal correction: Φ(x) - tiltᵀ(x - goal) cancels a residual ∇Φ(goal) exactly (see fit_biases)
        self.tilt = torch.zeros(centers.shape[1], dtype=centers.dtype) if tilt is None else tilt

    @property
    def dim(self) -> int:
        return int(self.centers.shape[1])

    def to(self, dtype: torch.dtype) -> Potential:
        return Potential(
            self.centers.to(dtype), self.biases.to(dtype), self.sigma, self.eta, self.tilt.to(dtype)
        )

    def _tilt_value(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.centers[-1]) @ self.tilt

    def _terms(self, x: torch.Tensor) -> _Terms:
        d = x[:, None, :] - self.centers[None, :, :]
        r2 = (d * d).sum(-1)
        r = torch.sqrt(r2 + 1e-300 if x.dtype == torch.float64 else r2 + 1e-30)
        w = torch.softmax(-r2 / (2.0 * self.sigma**2), dim=1)
        eta = self.eta
        # (1/η) log(e^{ηr} + e^{-ηr}) = r + softplus(-2ηr)/η, overflow-free
        phi_perp = r + torch.nn.functional.softplus(-2.0 * eta * r) / eta
        dbar = (w[..., None] * d).sum(1, keepdim=True)
        e = w[..., None] * (dbar - d) / self.sigma**2
        return _Terms(d, r, w, phi_perp, e)

    def _perp_grad_coef(self, r: torch.Tensor) -> torch.Tensor:
        """tanh(ηr)/r, with its limit η at r -> 0: ∇φ⊥_t = coef · (x - ζ_t)."""
        eta = self.eta
        small = eta * r < 1e-4
        safe = torch.where(small, torch.ones_like(r), r)
        return torch.where(small, eta * (1.0 - (eta * r) ** 2 / 3.0), torch.tanh(eta * safe) / safe)

    def value(self, x: torch.Tensor) -> torch.Tensor:
        """Φ(x), (B,)."""
        tm = self._terms(x)
        return (tm.w * (tm.phi_perp + self.biases[None, :])).sum(1) - self._tilt_value(x)

    def grad_affine(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(c, A) with ∇Φ(x) = c + A @ φ0: c (B, m), A (B, m, T)."""
        tm = self._terms(x)
        g_perp = (tm.w[..., None] * self._perp_grad_coef(tm.r)[..., None] * tm.d).sum(1)
        c = g_perp + (tm.phi_perp[..., None] * tm.e).sum(1) - self.tilt
        return c, tm.e.transpose(1, 2)

    def grad(self, x: torch.Tensor) -> torch.Tensor:
        """∇Φ(x), (B, m)."""
        tm = self._terms(x)
        coef = self._perp_grad_coef(tm.r)
        phi = tm.phi_perp + self.biases[None, :]
        g = (tm.w[..., None] * coef[..., None] * tm.d).sum(1) + (phi[..., None] * tm.e).sum(1)
        return g - self.tilt

    def value_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        tm = self._terms(x)
        phi = tm.phi_perp + self.biases[None, :]
        coef = self._perp_grad_coef(tm.r)
        g = (tm.w[..., None] * coef[..., None] * tm.d).sum(1) + (phi[..., None] * tm.e).sum(1)
        return (tm.w * phi).sum(1) - self._tilt_value(x), g - self.tilt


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


def fit_biases(
    centers: np.ndarray,
    directions: np.ndarray,
    *,
    sigma: float,
    eta: float,
    ridge: float,
    solver: str = "CLARABEL",
    goal_constraint: str = "penalty",
    goal_weight: float = 1e3,
    min_slope: float = 0.0,
    max_slope: float = float("inf"),
) -> BiasFit:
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

    c_np, a_np = _affine_at(centers, sigma, eta)
    n_pts = centers.shape[0]
    # solve for dimensionless biases b̃ = φ0 / L (L = nominal path length): well conditioned
    # whatever the data's unit, and the ridge λ‖b̃‖² is scale-free
    length = float(np.linalg.norm(np.diff(centers, axis=0), axis=1).sum()) or 1.0
    a_np = a_np * length
    rhs = directions + c_np  # (T, m)
    a_flat = a_np.reshape(-1, n_pts)  # (T*m, T)
    gram = a_flat.T @ a_flat / n_pts + ridge * np.eye(n_pts)
    lin = a_flat.T @ rhs.reshape(-1) / n_pts
    t0 = time.perf_counter()
    b = cp.Variable(n_pts)
    # φ0_t - φ0_{t+1} ≥ min_slope·‖ζ_t - ζ_{t+1}‖ (the paper's constraint is min_slope = 0); a
    # positive slope keeps a descent along the whole nominal, so no flat stretch can hold a
    # spurious equilibrium (in units of b̃ = φ0 / L the step is min_slope·ℓ_t / L)
    seg = np.linalg.norm(np.diff(centers, axis=0), axis=1) / length
    mono = [b[-1] >= 0, b[1:] <= b[:-1] - min_slope * seg]
    if np.isfinite(max_slope):
        # and ≤ max_slope·‖ζ_t - ζ_{t+1}‖: no bias cliff (a cliff at a slow, noisy demo start made
        # a spurious minimum beside the nominal's first point on the door task)
        mono.append(b[:-1] - b[1:] <= max_slope * seg)
    if goal_constraint == "exact":
        cons, gram_q, lin_q = [*mono, a_np[-1] @ b == -c_np[-1]], gram, lin
    elif goal_constraint == "penalty":
        a_goal = a_np[-1]
        cons = mono
        gram_q = gram + goal_weight * a_goal.T @ a_goal
        lin_q = lin + goal_weight * a_goal.T @ c_np[-1]
    else:
        raise FitError(f"fit_potential.goal_constraint={goal_constraint!r}; use 'penalty' or 'exact'")
    prob = cp.Problem(cp.Minimize(cp.quad_form(b, cp.psd_wrap(0.5 * (gram_q + gram_q.T))) + 2 * lin_q @ b), cons)
    _solve(prob, solver)
    if prob.status not in ("optimal", "optimal_inaccurate") or b.value is None:
        hint = " (the literal ∇Φ(goal)=0 is often infeasible: use fit_potential.goal_constraint=penalty)"
        raise FitError(
            f"potential QP is {prob.status} with solver {solver} for sigma={sigma:g}, eta={eta:g}"
            + (hint if goal_constraint == "exact" else "; try another potential.sigma")
        )
    dt = time.perf_counter() - t0
    # interior-point solutions violate the constraints by ~solver tolerance: project onto the
    # feasible set (a running max from the goal backwards), a change of that same tiny size
    raw = np.maximum(np.asarray(b.value, dtype=np.float64), 0.0)
    if min_slope == 0.0:
        bias_scaled = np.maximum.accumulate(raw[::-1])[::-1].copy()
    else:  # same projection on the slack: b_t - Σ_{s≥t} slope·seg_s must be non-increasing
        ramp = np.r_[np.cumsum((min_slope * seg)[::-1])[::-1], 0.0]
        bias_scaled = (np.maximum.accumulate((raw - ramp)[::-1])[::-1] + ramp).copy()
    g_all = c_np + np.einsum("tmk,k->tm", a_np, bias_scaled)
    bias = bias_scaled * length
    tilt = g_all[-1].copy()  # ~1e-12 in "exact" mode
    g_final = g_all - tilt
    return BiasFit(
        biases=bias,
        tilt=tilt,
        goal_constraint=goal_constraint,
        objective=float(np.mean(((directions + g_all) ** 2).sum(1)) + ridge * float(bias_scaled @ bias_scaled)),
        qp_grad_goal_norm=float(np.linalg.norm(g_all[-1])),
        grad_goal_norm=float(np.linalg.norm(g_final[-1])),
        max_monotone_violation=float(max(np.max(bias[1:] - bias[:-1] + min_slope * seg * length), 0.0)),
        min_bias=float(bias.min()),
        direction_error=float(np.linalg.norm(directions + g_final, axis=1).mean()),
        solver=solver,
        status=str(prob.status),
        solve_time_s=dt,
    )


def _solve(prob, solver: str) -> None:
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
    ct = torch.as_tensor(centers, dtype=torch.float64)
    pot = Potential(ct, torch.zeros(ct.shape[0], dtype=torch.float64), sigma, eta)
    c, a = pot.grad_affine(ct)
    return c.numpy(), a.numpy()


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
    definite) metric, so the search needs the potential only: x ← x - step·∇Φ(x) from every
    start (``starts`` (S, m), subtask units; ``step`` in the same unit, since ∇Φ is
    dimensionless). An end farther than ``goal_tol`` from the goal with ‖∇Φ‖ < ``grad_tol`` is a
    stationary point other than the goal: a spurious minimum (or a slow saddle) of the field.
    """
    goal = pot.centers[-1]
    x = torch.as_tensor(starts, dtype=pot.centers.dtype).clone()
    with torch.no_grad():
        for it in range(n_iter):
            g = pot.grad(x)
            if it % 25 == 0:  # done when every point has reached the goal or stopped
                settled = ((x - goal).norm(dim=1) <= goal_tol) | (g.norm(dim=1) < 0.1 * grad_tol)
                if bool(settled.all()):
                    break
            # cap the step where the pull is strong so the flow never jumps over a basin
            x = x - step * g / torch.clamp(g.norm(dim=1, keepdim=True), min=1.0)
        g = pot.grad(x)
    far = (x - goal).norm(dim=1) > goal_tol
    stuck = far & (g.norm(dim=1) < grad_tol)
    return x[stuck].numpy()
