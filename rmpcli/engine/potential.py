"""The warped-demonstration potential Φ (docs/method.md §3) and its gradient, one point at a time.

Arrays, units and formulas: :class:`PotentialField`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rmpcli.engine._jit import njit

_SKIP = -46.0  # log of the smallest relative weight kept (1e-20: below float64 rounding of the sums)


class PotentialField(NamedTuple):
    """One potential's arrays as the kernels take them: one subtask space of dimension m, T nominal points.

    - ``C`` (T, m) centres ζ_t (subtask units, m or mm), the goal last; ``bias`` (T,) φ0_t (same
      unit: Φ is a length, ∇Φ is dimensionless); ``tilt`` (m,) the goal correction; ``sigma`` σ and
      ``1/eta`` are lengths in the subtask unit.
    - Φ(y) = Σ_t w_t(y) (φ⊥_t(y) + φ0_t) − tiltᵀ(y − ζ_T),  w = softmax_t(−‖y − ζ_t‖²/2σ²),
      φ⊥_t = (1/η) log(e^{ηr_t} + e^{−ηr_t}) = r_t + softplus(−2ηr_t)/η,  r_t = ‖y − ζ_t‖.
    - ∇Φ = Σ_t w_t (tanh(ηr_t)/r_t) d_t + (Φ̄ d̄ − Σ_t w_t φ_t d_t)/σ² − tilt, with d_t = y − ζ_t,
      φ_t = φ⊥_t + φ0_t, Φ̄ = Σ w φ, d̄ = Σ w d (∇w_t = w_t (d̄ − d_t)/σ²).
    """

    C: np.ndarray  # (T, m) centres ζ_t, subtask units, the goal last
    bias: np.ndarray  # (T,) φ0_t, subtask units
    tilt: np.ndarray  # (m,) goal correction, dimensionless
    sigma: float  # subtask units
    eta: float  # 1/subtask units


@njit
def _perp(r: float, eta: float) -> tuple[float, float]:
    """(φ⊥(r), tanh(ηr)/r) with the limit η(1 − (ηr)²/3) at small ηr; one exponential u = e^{−2ηr}
    serves both: φ⊥ = r + log1p(u)/η, tanh(ηr) = (1 − u)/(1 + u). For u < 1e-4 log1p(u) is its
    series u − u²/2 + u³/3 − u⁴/4 (truncation < u⁵/5 < 2e-21, below rounding), which spares the
    logarithm for most centres."""
    er = eta * r
    u = np.exp(-2.0 * er)
    if u < 1e-4:
        lg = u * (1.0 - u * (0.5 - u * (1.0 / 3.0 - 0.25 * u)))
    else:
        lg = np.log1p(u)
    phi = r + lg / eta
    if er < 1e-4:
        coef = eta * (1.0 - er * er / 3.0)
    else:
        coef = (1.0 - u) / ((1.0 + u) * r)
    return phi, coef


@njit
def _sq_dists(y: np.ndarray, C: np.ndarray, k: float, r2: np.ndarray) -> float:
    """r2[t] = ‖y − ζ_t‖² for every centre; returns the largest softmax logit max_t(−k r2[t])."""
    T, m = C.shape
    lmax = -np.inf
    for t in range(T):
        s = 0.0
        for i in range(m):
            d = y[i] - C[t, i]
            s += d * d
        r2[t] = s
        lmax = max(lmax, -s * k)
    return lmax


@njit
def value_grad_row(y: np.ndarray, pot: PotentialField, grad: np.ndarray) -> float:
    """Φ(y) (returned) and ∇Φ(y) into ``grad`` (m,) at y (m,) (formulas: :class:`PotentialField`).

    Centres whose unnormalised weight e^{l_t − max l} is below e^{−46} ≈ 1e-20 are skipped (with T ≤ 10⁴
    centres their share of every sum is < 1e-16 relative, below float64 rounding; only the centres within
    ~10σ cost a transcendental).
    """
    C, bias, tilt, sigma, eta = pot
    T, m = C.shape
    k = 0.5 / (sigma * sigma)
    r2 = np.empty(T)
    lmax = _sq_dists(y, C, k, r2)
    z = 0.0
    sphi = 0.0
    sd = np.zeros(m)
    scd = np.zeros(m)
    spd = np.zeros(m)
    for t in range(T):
        e = -r2[t] * k - lmax
        if e < _SKIP:
            continue
        wt = np.exp(e)
        r = np.sqrt(r2[t] + 1e-300)
        phi, coef = _perp(r, eta)
        phi += bias[t]
        z += wt
        sphi += wt * phi
        for i in range(m):
            d = y[i] - C[t, i]
            sd[i] += wt * d
            scd[i] += wt * coef * d
            spd[i] += wt * phi * d
    pbar = sphi / z
    val = pbar
    for i in range(m):
        val -= tilt[i] * (y[i] - C[T - 1, i])
        grad[i] = scd[i] / z + (pbar * sd[i] / z - spd[i] / z) * (2.0 * k) - tilt[i]
    return val


@njit
def grad_affine_row(y: np.ndarray, C: np.ndarray, tilt: np.ndarray, sigma: float, eta: float, c: np.ndarray,
                    A: np.ndarray) -> None:
    """∇Φ(y) = c + A φ0: ``c`` (m,), ``A`` (m, T) (every centre kept).

    ∇Φ(y) = c(y) + A(y) φ0 is affine in the biases, which makes the bias fit a QP.
    """
    T, m = C.shape
    k = 0.5 / (sigma * sigma)
    r2 = np.empty(T)
    lmax = _sq_dists(y, C, k, r2)
    w = np.empty(T)
    z = 0.0
    for t in range(T):
        w[t] = np.exp(-r2[t] * k - lmax)
        z += w[t]
    dbar = np.zeros(m)
    for t in range(T):
        w[t] /= z
        for i in range(m):
            dbar[i] += w[t] * (y[i] - C[t, i])
    c[:] = -tilt
    for t in range(T):
        r = np.sqrt(r2[t] + 1e-300)
        phi, coef = _perp(r, eta)
        for i in range(m):
            d = y[i] - C[t, i]
            e = w[t] * (dbar[i] - d) * (2.0 * k)
            A[i, t] = e
            c[i] += w[t] * coef * d + phi * e


@njit
def value_grad_batch(Y: np.ndarray, C: np.ndarray, bias: np.ndarray, tilt: np.ndarray, sigma: float,
                     eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Φ (B,) and ∇Φ (B, m) at the rows of Y (B, m)."""
    b, m = Y.shape
    V = np.empty(b)
    G = np.empty((b, m))
    pot = PotentialField(C, bias, tilt, sigma, eta)
    for r in range(b):
        V[r] = value_grad_row(Y[r], pot, G[r])
    return V, G


@njit
def grad_affine_batch(Y: np.ndarray, C: np.ndarray, tilt: np.ndarray, sigma: float,
                      eta: float) -> tuple[np.ndarray, np.ndarray]:
    """c (B, m), A (B, m, T) of ∇Φ = c + A φ0 at the rows of Y."""
    b, m = Y.shape
    T = C.shape[0]
    c = np.empty((b, m))
    A = np.empty((b, m, T))
    for r in range(b):
        grad_affine_row(Y[r], C, tilt, sigma, eta, c[r], A[r])
    return c, A


@njit
def gradient_flow(X0: np.ndarray, pot: PotentialField, step: float, n_iter: int, goal_tol: float,
                  settle_grad: float) -> tuple[np.ndarray, np.ndarray]:
    """x ← x − step·∇Φ/max(‖∇Φ‖, 1) from each row of X0 (S, m) until it is within ``goal_tol``
    of the goal or ‖∇Φ‖ < ``settle_grad`` (checked every 25 iterations), at most ``n_iter``
    iterations. Returns the ends (S, m) and ‖∇Φ‖ there (S,)."""
    s, m = X0.shape
    C = pot.C
    T = C.shape[0]
    X = X0.copy()
    gn = np.empty(s)
    g = np.empty(m)
    for r in range(s):
        x = X[r]
        for it in range(n_iter):
            value_grad_row(x, pot, g)
            nrm = np.sqrt(np.sum(g * g))
            if it % 25 == 0:
                dg = np.sqrt(np.sum((x - C[T - 1]) ** 2))
                if dg <= goal_tol or nrm < settle_grad:
                    break
            x -= step * g / max(nrm, 1.0)
        value_grad_row(x, pot, g)
        gn[r] = np.sqrt(np.sum(g * g))
    return X, gn
