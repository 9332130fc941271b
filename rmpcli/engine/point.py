"""A learned leaf in its own subtask space: batched accelerations, energies and rollouts.

The point robot's root is the subtask space itself (identity task map), so system (1) is
integrated directly: ẍ = a(x, ẋ) = −M⁻¹(k∇Φ + ξ_M) − γẋ (:func:`~rmpcli.engine.leaves.learned_accel_row`).
Shapes: ``X``, ``XD`` (B, m) subtask units and units/s; energies (B,) ½ẋᵀMẋ + kΦ.

Rollouts (:meth:`LearnedLeaf.rollout`): semi-implicit (symplectic) Euler at a fixed ``dt`` (s)
for every start at once, each row on its own in one compiled loop. A step that would *increase*
the energy (impossible for the continuous system (1): pure discretisation error, e.g. across a
ReLU kink of the metric) is redone as two half steps, recursively up to ``max_halvings`` times. A
row whose state becomes non-finite or leaves the ball of ``diverge_radius`` is frozen at its last
finite state (velocity zero) and marked diverged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.engine.leaves import learned_accel_energy_row, learned_accel_row, learned_energy_row
from rmpcli.engine.metric import MetricPack, metric_batch

# fparams: sigma, eta, metric scale, clamp, eps, gain, damping, has_metric
_F_SIGMA, _F_ETA, _F_SCALE, _F_CLAMP, _F_EPS, _F_GAIN, _F_DAMP, _F_HAS = range(8)


@njit
def _accel(x, xd, P, a) -> None:
    C, bias, tilt, w, layers, mshift, fp = P
    learned_accel_row(x, xd, C, bias, tilt, fp[_F_SIGMA], fp[_F_ETA], fp[_F_HAS] > 0.5, w, layers, mshift,
                      fp[_F_SCALE], fp[_F_CLAMP], fp[_F_EPS], fp[_F_GAIN], fp[_F_DAMP], a)


@njit
def _energy(x, xd, P) -> float:
    C, bias, tilt, w, layers, mshift, fp = P
    return learned_energy_row(x, xd, C, bias, tilt, fp[_F_SIGMA], fp[_F_ETA], fp[_F_HAS] > 0.5, w, layers, mshift,
                              fp[_F_SCALE], fp[_F_CLAMP], fp[_F_EPS], fp[_F_GAIN])


@njit
def _accel_energy(x, xd, P, a) -> float:
    C, bias, tilt, w, layers, mshift, fp = P
    return learned_accel_energy_row(x, xd, C, bias, tilt, fp[_F_SIGMA], fp[_F_ETA], fp[_F_HAS] > 0.5, w, layers,
                                    mshift, fp[_F_SCALE], fp[_F_CLAMP], fp[_F_EPS], fp[_F_GAIN], fp[_F_DAMP], a)


@njit
def accel_batch(X, XD, P):
    b, m = X.shape
    out = np.empty((b, m))
    for r in range(b):
        _accel(X[r], XD[r], P, out[r])
    return out


@njit
def energy_batch(X, XD, P):
    b = X.shape[0]
    out = np.empty(b)
    for r in range(b):
        out[r] = _energy(X[r], XD[r], P)
    return out


@njit
def _step(x, xd, a, e, dt, depth, guard, P, xo, xdo, ao) -> float:
    """One semi-implicit Euler step of size dt from (x, ẋ) with acceleration ``a`` and energy ``e``
    there, into (xo, ẋo) with their acceleration ``ao``; returns their energy. With ``guard``, a step
    whose energy would rise is redone as two half steps, down to ``depth`` halvings."""
    m = x.shape[0]
    for i in range(m):
        xdo[i] = xd[i] + dt * a[i]
        xo[i] = x[i] + dt * xdo[i]
    eo = _accel_energy(xo, xdo, P, ao)
    if not guard or depth <= 0 or eo <= e + 1e-12 * max(abs(e), 1.0):
        return eo
    xm = np.empty(m)
    xdm = np.empty(m)
    am = np.empty(m)
    em = _step(x, xd, a, e, 0.5 * dt, depth - 1, guard, P, xm, xdm, am)
    return _step(xm, xdm, am, em, 0.5 * dt, depth - 1, guard, P, xo, xdo, ao)


@njit
def rollout_steps(X, XD, A, E, alive, diverged, k0, k1, dt, guard, max_halvings, diverge_radius, record_every, P,
                  xs, xds, es) -> None:
    """Advance every row from step k0 to k1 in place (see the module doc); ``A`` (B, m) and ``E``
    (B,) carry each row's acceleration and energy at its current state (one fused evaluation of the
    leaf per accepted step). Records steps that are multiples of ``record_every`` into xs, xds
    (S, B, m) and es (S, B)."""
    b, m = X.shape
    xn = np.empty(m)
    xdn = np.empty(m)
    an = np.empty(m)
    for r in range(b):
        x = X[r]
        xd = XD[r]
        a = A[r]
        for k in range(k0 + 1, k1 + 1):
            if alive[r]:
                en = _step(x, xd, a, E[r], dt, max_halvings, guard, P, xn, xdn, an)
                ok = np.isfinite(en)
                nrm = 0.0
                for i in range(m):
                    if not (np.isfinite(xn[i]) and np.isfinite(xdn[i])):
                        ok = False
                    nrm += xn[i] * xn[i]
                if not ok or np.sqrt(nrm) > diverge_radius:
                    alive[r] = False
                    diverged[r] = True
                    xd[:] = 0.0
                    E[r] = _accel_energy(x, xd, P, a)
                else:
                    x[:] = xn
                    xd[:] = xdn
                    a[:] = an
                    E[r] = en
            if k % record_every == 0:
                s = k // record_every
                xs[s, r] = x
                xds[s, r] = xd
                es[s, r] = E[r]


@njit
def accel_energy_batch(X, XD, P):
    b, m = X.shape
    A = np.empty((b, m))
    E = np.empty(b)
    for r in range(b):
        E[r] = _accel_energy(X[r], XD[r], P, A[r])
    return A, E


@dataclass
class PointRollout:
    """``t`` (S,) s; ``x``, ``xd`` (S, B, m); ``energy`` (S, B) (NaN without the energy guard);
    ``stop_reason`` (B,) timeout | diverged."""

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    energy: np.ndarray
    stop_reason: list[str]


class LearnedLeaf:
    """The learned leaf of one subtask: potential (:class:`rmpcli.learn.potential.Potential`),
    metric (:class:`~rmpcli.engine.metric.MetricPack`, None = identity), ``gain`` k (units/s²),
    ``damping`` γ (1/s). The terminal speed along the demonstration is ≈ k/γ."""

    def __init__(self, potential, metric: MetricPack | None, gain: float, damping: float) -> None:
        self.potential, self.metric = potential, metric
        self.gain, self.damping = float(gain), float(damping)
        m = potential.dim
        if metric is not None and metric.dim != m:
            raise ValueError(f"metric is {metric.dim}-D, potential {m}-D")
        fp = np.array([potential.sigma, potential.eta, 1.0 if metric is None else metric.scale,
                       1.0 if metric is None else metric.clamp, 0.0 if metric is None else metric.eps, self.gain,
                       self.damping, 0.0 if metric is None else 1.0])
        self._P = (potential.centers, potential.biases, potential.tilt,
                   np.zeros(1) if metric is None else metric.w,
                   np.zeros((0, 4), dtype=np.int64) if metric is None else metric.layers,
                   np.zeros(m) if metric is None else metric.shift, fp)
        self.dim = m

    def _rows(self, x) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, self.dim))

    def accel(self, x, xd) -> np.ndarray:
        """a (B, m) units/s² at x, ẋ (B, m)."""
        return accel_batch(self._rows(x), self._rows(xd), self._P)

    def metric_matrix(self, x) -> np.ndarray:
        """M (B, m, m) (identity without a metric)."""
        X = self._rows(x)
        if self.metric is None:
            return np.broadcast_to(np.eye(self.dim), (X.shape[0], self.dim, self.dim)).copy()
        return self.metric.M(X)

    def energy(self, x, xd) -> np.ndarray:
        """½ ẋᵀMẋ + kΦ (B,); non-increasing along solutions of (1)."""
        return energy_batch(self._rows(x), self._rows(xd), self._P)

    def rollout(self, x0, *, dt: float, n_steps: int, record_every: int = 1, guard: bool = True,
                max_halvings: int = 8, diverge_radius: float = float("inf"),
                progress: Callable[[int], None] | None = None, chunk: int = 2000) -> PointRollout:
        """Roll out from rest at ``x0`` (B, m) for ``n_steps`` of ``dt`` s (see the module doc).
        ``progress(step)`` is called with the cumulative step count every ``chunk`` steps."""
        X = self._rows(x0).copy()
        XD = np.zeros_like(X)
        b = X.shape[0]
        n_rec = n_steps // record_every + 1
        xs = np.full((n_rec, b, self.dim), np.nan)
        xds = np.full_like(xs, np.nan)
        es = np.full((n_rec, b), np.nan)
        xs[0], xds[0] = X, XD
        A, E = accel_energy_batch(X, XD, self._P)
        es[0] = E
        alive = np.ones(b, dtype=np.bool_)
        diverged = np.zeros(b, dtype=np.bool_)
        k = 0
        while k < n_steps:
            k1 = min(n_steps, k + chunk)
            rollout_steps(X, XD, A, E, alive, diverged, k, k1, float(dt), bool(guard), int(max_halvings),
                          float(diverge_radius), int(record_every), self._P, xs, xds, es)
            k = k1
            if progress is not None:
                progress(k)
        t = np.arange(n_rec) * dt * record_every
        return PointRollout(t, xs, xds, es, ["diverged" if d else "timeout" for d in diverged])


def metric_L(metric: MetricPack, X: np.ndarray) -> np.ndarray:
    """L (B, m, m) of ``metric`` at the rows of X (convenience for plots)."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    return metric_batch(X, np.zeros_like(X), metric.w, metric.layers, metric.shift, metric.scale, metric.clamp,
                        metric.eps, False)[0]
