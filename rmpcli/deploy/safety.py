"""The safety envelope of ``rmp deploy``, checked every control tick (``docs/deploy.md``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rmpcli.engine._jit import njit
from rmpcli.errors import ConfigError

#: the codes of :func:`_check_state`
_CODES = ("", "state", "joint position margin", "joint velocity", "workspace box", "external force on the hand")


@njit
def _check_state(q: np.ndarray, dq: np.ndarray, x: np.ndarray, f_ext: np.ndarray, joint: np.ndarray, box: np.ndarray,
                 max_force: float) -> tuple[int, int, int, float, float]:  # pragma: no cover
    """One tick's checks in one compiled pass (a few µs, no temporaries): (code, index, axis,
    value, limit) of the first that trips, code 0 when none does (see ``_CODES``).

    ``q``, ``dq`` (7,) rad, rad/s; ``x`` (C, 3) m base frame; ``f_ext`` (6,) N, N·m; ``joint`` (3, 7): the
    lowest and highest q allowed (rad: the limits less the margin) and the largest |dq| (rad/s); ``box`` (2, 3) m:
    the workspace's lower and upper corner; ``max_force`` N."""
    n = q.shape[0]
    for j in range(n):
        if not (np.isfinite(q[j]) and np.isfinite(dq[j])):
            return 1, j, 0, np.nan, 0.0
    for j in range(n):
        if q[j] < joint[0, j]:
            return 2, j, 0, q[j], joint[0, j]
        if q[j] > joint[1, j]:
            return 2, j, 0, q[j], joint[1, j]
    for j in range(n):
        if abs(dq[j]) > joint[2, j]:
            return 3, j, 0, dq[j], joint[2, j]
    for c in range(x.shape[0]):
        for a in range(3):
            if x[c, a] < box[0, a]:
                return 4, c, a, x[c, a], box[0, a]
            if x[c, a] > box[1, a]:
                return 4, c, a, x[c, a], box[1, a]
    force = np.sqrt(f_ext[0] * f_ext[0] + f_ext[1] * f_ext[1] + f_ext[2] * f_ext[2])
    if force > max_force:
        return 5, 0, 0, force, max_force
    return 0, 0, 0, 0.0, 0.0


@njit
def _rate_limit(tau: np.ndarray, tau_prev: np.ndarray, step: float, tau_max: np.ndarray,
                out: np.ndarray) -> bool:  # pragma: no cover
    """out = clip(clip(tau, tau_prev ± step), ±tau_max) (7,) N·m, ``step`` N·m per tick; whether tau was finite."""
    ok = True
    for j in range(tau.shape[0]):
        v = tau[j]
        if not np.isfinite(v):
            ok = False
            v = 0.0
        v = min(max(v, tau_prev[j] - step), tau_prev[j] + step)
        out[j] = min(max(v, -tau_max[j]), tau_max[j])
    return ok


@dataclass(frozen=True)
class Trip:
    """A tripped check: ``check`` its name, ``what`` the joint or point, ``value`` against ``limit``."""

    check: str
    what: str
    value: float
    limit: float
    unit: str
    tick: int

    def message(self) -> str:
        return (f"safety stop at {self.tick / 1000.0:.3f} s: {self.check}: {self.what} = {self.value:.4g} {self.unit} "
                f"(limit {self.limit:.4g} {self.unit})")


class Envelope:
    """The limits of one deployment: the policy's joint limits and velocity limits (its robot's),
    the drives' torque limits, and the ``deploy.safety`` section.

    Each check that trips stops the robot and is reported in one line (:class:`Trip`) naming the check, the
    joint or control point and the value against its limit. Units: rad, rad/s, N·m, N·m/s, m (base frame), N.
    """

    def __init__(self, cfg: Any, lower: np.ndarray, upper: np.ndarray, vmax: np.ndarray, tau_max: np.ndarray,
                 points: list[str]) -> None:
        self.margin = float(cfg.joint_margin)
        self.vfrac = float(cfg.velocity_fraction)
        self.rate = float(cfg.torque_rate)
        self.max_clipped = int(cfg.max_clipped_ticks)
        self.box_lo = np.asarray(cfg.workspace_lower, dtype=np.float64)
        self.box_hi = np.asarray(cfg.workspace_upper, dtype=np.float64)
        self.max_late = int(cfg.max_late_ticks)
        self.max_force = float(cfg.max_external_force)
        for key, v, ok in (("joint_margin", self.margin, self.margin >= 0),
                           ("velocity_fraction", self.vfrac, 0 < self.vfrac <= 1),
                           ("torque_rate", self.rate, self.rate > 0), ("max_clipped_ticks", self.max_clipped,
                                                                       self.max_clipped >= 1),
                           ("max_late_ticks", self.max_late, self.max_late >= 1),
                           ("max_external_force", self.max_force, self.max_force > 0)):
            if not (ok and np.isfinite(v)):
                raise ConfigError(f"deploy.safety.{key} = {v!r} is out of range (docs/deploy.md lists each check)")
        if self.box_lo.shape != (3,) or self.box_hi.shape != (3,) or not (self.box_lo < self.box_hi).all():
            raise ConfigError(f"deploy.safety.workspace_lower/upper = {self.box_lo.tolist()} / {self.box_hi.tolist()} "
                              "must be 3 numbers each (m, base frame), lower < upper")
        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        self.lower, self.upper, self.vmax, self.tau_max = f64(lower), f64(upper), f64(vmax), f64(tau_max)
        self.points = points
        # _check_state's bounds, computed once: rows lowest q, highest q (rad), largest |dq| (rad/s); box corners m
        self._joint = np.ascontiguousarray([self.lower + self.margin, self.upper - self.margin, self.vfrac * self.vmax])
        self._box = np.ascontiguousarray([self.box_lo, self.box_hi])
        self.clipped_run = 0
        self.late_run = 0

    def inside_limits(self, q: np.ndarray) -> tuple[int, float] | None:
        """(joint, value) of the first joint of ``q`` closer than the margin to a limit, or None."""
        bad = np.flatnonzero((q < self.lower + self.margin) | (q > self.upper - self.margin))
        return (int(bad[0]), float(q[bad[0]])) if bad.size else None

    def state(self, k: int, q: np.ndarray, dq: np.ndarray, x: np.ndarray, f_ext: np.ndarray,
              period: float) -> Trip | None:
        """The checks on what the robot reports at tick ``k``: joints, speeds, the control points'
        positions ``x`` (C, 3) m base frame, the external force, the tick's period (s)."""
        code, i, a, value, limit = _check_state(q, dq, x, f_ext, self._joint, self._box, self.max_force)
        if code:
            what = ("q, dq" if code == 1 else f"q{i + 1}" if code == 2 else f"dq{i + 1}" if code == 3 else
                    f"{self.points[i]} {'xyz'[a]}" if code == 4 else "|O_F_ext_hat_K[:3]|")
            return Trip(_CODES[code], what, float(value), float(limit), ("", "", "rad", "rad/s", "m", "N")[code], k)
        self.late_run = self.late_run + 1 if period > 0.0015 else 0
        if self.late_run >= self.max_late:
            return Trip("deadline watchdog", "late ticks in a row", float(self.late_run), float(self.max_late), "", k)
        return None

    def torque(self, k: int, tau: np.ndarray, tau_prev: np.ndarray, clipped: bool) -> tuple[np.ndarray, Trip | None]:
        """The torque to send: ``tau`` with its change from ``tau_prev`` limited to ``torque_rate``
        (N·m/s over the 1 ms tick), within the drives' limits; a trip after ``max_clipped_ticks``
        clipped ticks in a row, or on a non-finite torque."""
        out = np.empty(7)
        if not _rate_limit(np.asarray(tau, dtype=np.float64), tau_prev, self.rate * 0.001, self.tau_max, out):
            return out, Trip("torque", "tau", float("nan"), 0.0, "N·m", k)
        self.clipped_run = self.clipped_run + 1 if clipped else 0
        if self.clipped_run >= self.max_clipped:
            j = int(np.argmax(np.abs(tau) / self.tau_max))
            return out, Trip("torque limit", f"tau{j + 1} clipped {self.clipped_run} ticks in a row", float(tau[j]),
                             float(self.tau_max[j]), "N·m", k)
        return out, None
