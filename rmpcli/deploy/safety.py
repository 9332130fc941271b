"""The safety envelope of ``rmp deploy``, checked every control tick (``docs/deploy.md``).

Each check that trips stops the robot and is reported in one line naming the check, the joint or
control point and the value against its limit. Units: rad, rad/s, N·m, N·m/s, m (base frame), N.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError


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
    the drives' torque limits, and the ``deploy.safety`` section."""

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
        self.lower, self.upper, self.vmax, self.tau_max = lower, upper, vmax, tau_max
        self.points = points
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
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            return Trip("state", "q, dq", float("nan"), 0.0, "", k)
        near = self.inside_limits(q)
        if near is not None:
            j, v = near
            lim = self.lower[j] + self.margin if v < self.lower[j] + self.margin else self.upper[j] - self.margin
            return Trip("joint position margin", f"q{j + 1}", v, float(lim), "rad", k)
        ratio = np.abs(dq) / self.vmax
        j = int(np.argmax(ratio))
        if ratio[j] > self.vfrac:
            return Trip("joint velocity", f"dq{j + 1}", float(dq[j]), float(self.vfrac * self.vmax[j]), "rad/s", k)
        out = (x < self.box_lo) | (x > self.box_hi)
        if out.any():
            c, a = (int(v) for v in np.argwhere(out)[0])
            lim = self.box_lo[a] if x[c, a] < self.box_lo[a] else self.box_hi[a]
            return Trip("workspace box", f"{self.points[c]} {'xyz'[a]}", float(x[c, a]), float(lim), "m", k)
        force = float(np.linalg.norm(f_ext[:3]))
        if force > self.max_force:
            return Trip("external force on the hand", "|O_F_ext_hat_K[:3]|", force, self.max_force, "N", k)
        self.late_run = self.late_run + 1 if period > 0.0015 else 0
        if self.late_run >= self.max_late:
            return Trip("deadline watchdog", "late ticks in a row", float(self.late_run), float(self.max_late), "", k)
        return None

    def torque(self, k: int, tau: np.ndarray, tau_prev: np.ndarray, clipped: bool) -> tuple[np.ndarray, Trip | None]:
        """The torque to send: ``tau`` with its change from ``tau_prev`` limited to ``torque_rate``
        (N·m/s over the 1 ms tick), within the drives' limits; a trip after ``max_clipped_ticks``
        clipped ticks in a row, or on a non-finite torque."""
        if not np.isfinite(tau).all():
            return np.zeros(7), Trip("torque", "tau", float("nan"), 0.0, "N·m", k)
        step = self.rate * 0.001
        out = np.clip(np.clip(tau, tau_prev - step, tau_prev + step), -self.tau_max, self.tau_max)
        self.clipped_run = self.clipped_run + 1 if clipped else 0
        if self.clipped_run >= self.max_clipped:
            j = int(np.argmax(np.abs(tau) / self.tau_max))
            return out, Trip("torque limit", f"tau{j + 1} clipped {self.clipped_run} ticks in a row", float(tau[j]),
                             float(self.tau_max[j]), "N·m", k)
        return out, None
