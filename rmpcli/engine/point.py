"""A learned leaf in its own subtask space (the point robot: system (1) of docs/method.md integrated directly):
batched accelerations, energies and rollouts (:class:`LearnedLeaf`; stepping: :class:`StepRule`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from rmpcli.engine._jit import njit
from rmpcli.engine.leaves import Learned, learned_accel_energy_row, learned_accel_row, learned_energy_row
from rmpcli.engine.metric import MetricNet, MetricPack, metric_batch
from rmpcli.engine.potential import PotentialField

_CHUNK = 2000  # steps per compiled call of a rollout (and between two progress reports)


class Phase(NamedTuple):
    """One row's state and the leaf's acceleration there."""

    x: np.ndarray  # (m,) subtask units
    xd: np.ndarray  # (m,) units/s
    a: np.ndarray  # (m,) units/s²


class Rows(NamedTuple):
    """Every row of a rollout, advanced in place."""

    X: np.ndarray  # (B, m) units
    XD: np.ndarray  # (B, m) units/s
    A: np.ndarray  # (B, m) units/s², the acceleration at (X, XD)
    E: np.ndarray  # (B,) the energy there
    alive: np.ndarray  # (B,) bool
    diverged: np.ndarray  # (B,) bool


class StepRule(NamedTuple):
    """How a rollout steps (:meth:`LearnedLeaf.rollout`, :func:`rollout_steps`).

    Semi-implicit (symplectic) Euler at a fixed ``dt`` (s) for every start at once, each row on its own in one
    compiled loop. A step that would *increase* the energy (impossible for the continuous system (1): pure
    discretisation error, e.g. across a ReLU kink of the metric) is redone as two half steps, recursively up to
    ``max_halvings`` times. A row whose state becomes non-finite or leaves the ball of ``diverge_radius`` is frozen
    at its last finite state (velocity zero) and marked diverged.
    """

    dt: float  # s
    guard: bool  # redo a step whose energy would rise as two half steps
    max_halvings: int
    diverge_radius: float  # units
    record_every: int  # steps


class Record(NamedTuple):
    """The recorded states: S samples of B rows."""

    x: np.ndarray  # (S, B, m) units
    xd: np.ndarray  # (S, B, m) units/s
    energy: np.ndarray  # (S, B)


@njit
def accel_batch(X: np.ndarray, XD: np.ndarray, leaf: Learned, net: MetricNet) -> np.ndarray:
    """a (B, m) at the rows of X, XD (B, m)."""
    b, m = X.shape
    out = np.empty((b, m))
    for r in range(b):
        learned_accel_row(X[r], XD[r], leaf, net, out[r])
    return out


@njit
def energy_batch(X: np.ndarray, XD: np.ndarray, leaf: Learned, net: MetricNet) -> np.ndarray:
    """½ẋᵀMẋ + kΦ (B,) at the rows of X, XD (B, m)."""
    b = X.shape[0]
    out = np.empty(b)
    for r in range(b):
        out[r] = learned_energy_row(X[r], XD[r], leaf, net)
    return out


@njit
def _step(s: Phase, e: float, dt: float, depth: int, guard: bool, leaf: Learned, net: MetricNet, o: Phase) -> float:
    """One semi-implicit Euler step of size dt from ``s`` (x, ẋ, a) with energy ``e`` there, into
    ``o`` (x, ẋ and the acceleration there); returns the energy at ``o``. With ``guard``, a step
    whose energy would rise is redone as two half steps, down to ``depth`` halvings."""
    m = s.x.shape[0]
    for i in range(m):
        o.xd[i] = s.xd[i] + dt * s.a[i]
        o.x[i] = s.x[i] + dt * o.xd[i]
    eo = learned_accel_energy_row(o.x, o.xd, leaf, net, o.a)
    if not guard or depth <= 0 or eo <= e + 1e-12 * max(abs(e), 1.0):
        return eo
    mid = Phase(np.empty(m), np.empty(m), np.empty(m))
    em = _step(s, e, 0.5 * dt, depth - 1, guard, leaf, net, mid)
    return _step(mid, em, 0.5 * dt, depth - 1, guard, leaf, net, o)


@njit
def rollout_steps(rows: Rows, k0: int, k1: int, rule: StepRule, leaf: Learned, net: MetricNet, rec: Record) -> None:
    """Advance every row from step k0 to k1 in place (see :class:`StepRule`); rows.A and rows.E carry
    each row's acceleration and energy at its current state (one fused evaluation of the leaf per
    accepted step). Records steps that are multiples of ``record_every`` into ``rec``."""
    b, m = rows.X.shape
    nxt = Phase(np.empty(m), np.empty(m), np.empty(m))
    for r in range(b):
        cur = Phase(rows.X[r], rows.XD[r], rows.A[r])
        for k in range(k0 + 1, k1 + 1):
            if rows.alive[r]:
                en = _step(cur, rows.E[r], rule.dt, rule.max_halvings, rule.guard, leaf, net, nxt)
                ok = np.isfinite(en)
                nrm = 0.0
                for i in range(m):
                    if not (np.isfinite(nxt.x[i]) and np.isfinite(nxt.xd[i])):
                        ok = False
                    nrm += nxt.x[i] * nxt.x[i]
                if not ok or np.sqrt(nrm) > rule.diverge_radius:
                    rows.alive[r] = False
                    rows.diverged[r] = True
                    cur.xd[:] = 0.0
                    rows.E[r] = learned_accel_energy_row(cur.x, cur.xd, leaf, net, cur.a)
                else:
                    cur.x[:] = nxt.x
                    cur.xd[:] = nxt.xd
                    cur.a[:] = nxt.a
                    rows.E[r] = en
            if k % rule.record_every == 0:
                s = k // rule.record_every
                rec.x[s, r] = cur.x
                rec.xd[s, r] = cur.xd
                rec.energy[s, r] = rows.E[r]


@njit
def accel_energy_batch(X: np.ndarray, XD: np.ndarray, leaf: Learned,
                       net: MetricNet) -> tuple[np.ndarray, np.ndarray]:
    """a (B, m) and the energy (B,) at the rows of X, XD (B, m)."""
    b, m = X.shape
    A = np.empty((b, m))
    E = np.empty(b)
    for r in range(b):
        E[r] = learned_accel_energy_row(X[r], XD[r], leaf, net, A[r])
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
    ``damping`` γ (1/s). The terminal speed along the demonstration is ≈ k/γ.

    The point robot's root is the subtask space itself (identity task map), so system (1) is
    integrated directly: ẍ = a(x, ẋ) = −M⁻¹(k∇Φ + ξ_M) − γẋ (:func:`~rmpcli.engine.leaves.learned_accel_row`,
    the leaf packed as a :class:`~rmpcli.engine.leaves.Learned` and its metric's
    :class:`~rmpcli.engine.metric.MetricNet`).
    Shapes: ``X``, ``XD`` (B, m) subtask units and units/s; energies (B,) ½ẋᵀMẋ + kΦ.
    """

    def __init__(self, potential: Any, metric: MetricPack | None, gain: float, damping: float) -> None:
        self.potential, self.metric = potential, metric
        self.gain, self.damping = float(gain), float(damping)
        m = potential.dim
        if metric is not None and metric.dim != m:
            raise ValueError(f"metric is {metric.dim}-D, potential {m}-D")
        self._leaf = Learned(PotentialField(potential.centers, potential.biases, potential.tilt,
                                            float(potential.sigma), float(potential.eta)), metric is not None,
                             self.gain, self.damping)
        self._net = MetricNet(np.zeros(1), np.zeros((0, 4), dtype=np.int64), np.zeros(m), 1.0, 1.0, 0.0) \
            if metric is None else metric.net  # without a metric: a placeholder the kernels ignore
        self.dim = m

    def _rows(self, x: ArrayLike) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, self.dim))

    def accel(self, x: ArrayLike, xd: ArrayLike) -> np.ndarray:
        """a (B, m) units/s² at x, ẋ (B, m)."""
        return accel_batch(self._rows(x), self._rows(xd), self._leaf, self._net)

    def metric_matrix(self, x: ArrayLike) -> np.ndarray:
        """M (B, m, m) (identity without a metric)."""
        X = self._rows(x)
        if self.metric is None:
            return np.broadcast_to(np.eye(self.dim), (X.shape[0], self.dim, self.dim)).copy()
        return self.metric.M(X)

    def energy(self, x: ArrayLike, xd: ArrayLike) -> np.ndarray:
        """½ ẋᵀMẋ + kΦ (B,); non-increasing along solutions of (1)."""
        return energy_batch(self._rows(x), self._rows(xd), self._leaf, self._net)

    def rollout(self, x0: ArrayLike, *, dt: float, n_steps: int, record_every: int = 1, guard: bool = True,
                max_halvings: int = 8, diverge_radius: float = float("inf"),
                progress: Callable[[int], None] | None = None) -> PointRollout:
        """Roll out from rest at ``x0`` (B, m) for ``n_steps`` of ``dt`` s (see :class:`StepRule`).
        ``progress(step)`` is called with the cumulative step count every ``_CHUNK`` steps."""
        X = self._rows(x0).copy()
        XD = np.zeros_like(X)
        b = X.shape[0]
        n_rec = n_steps // record_every + 1
        rec = Record(np.full((n_rec, b, self.dim), np.nan), np.full((n_rec, b, self.dim), np.nan),
                     np.full((n_rec, b), np.nan))
        rec.x[0], rec.xd[0] = X, XD
        A, E = accel_energy_batch(X, XD, self._leaf, self._net)
        rec.energy[0] = E
        rows = Rows(X, XD, A, E, np.ones(b, dtype=np.bool_), np.zeros(b, dtype=np.bool_))
        rule = StepRule(float(dt), bool(guard), int(max_halvings), float(diverge_radius), int(record_every))
        k = 0
        while k < n_steps:
            k1 = min(n_steps, k + _CHUNK)
            rollout_steps(rows, k, k1, rule, self._leaf, self._net, rec)
            k = k1
            if progress is not None:
                progress(k)
        t = np.arange(n_rec) * dt * record_every
        return PointRollout(t, rec.x, rec.xd, rec.energy, ["diverged" if d else "timeout" for d in rows.diverged])


def metric_L(metric: MetricPack, X: np.ndarray) -> np.ndarray:
    """L (B, m, m) of ``metric`` at the rows of X (convenience for plots)."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    return metric_batch(X, np.zeros_like(X), metric.net, False)[0]
