"""The words results are given in, defined once and used by the terminal, ``summary.md``, the report and the
sweep tables: each ``metrics.json`` aggregate's plain name and the unit a person reads it in (lengths of robot
tasks in mm, angles in deg, times in s, fractions in %).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

ARRIVED = "every control point within the tolerance of its goal at the stop"
SETTLED = "at rest near the goal; timeout: at the horizon"


@dataclass(frozen=True)
class Word:
    """One metric: its plain name and its quantity (length, area, count, fraction, deg, s, rad, N,
    ratio, text); ``robot_only``/``point_only``: shown for those runs only.

    Two words kept apart (:data:`ARRIVED`, :data:`SETTLED`):

    - **arrived**: every control point is within the success tolerance of its goal at the stop
      (``n_arrived``; with no collision, limit or divergence on top: ``n_success``);
    - **settled**: the stop reason of a rollout that came to rest near its goal (within
      ``simulate.stop_tolerance`` and slow); the others are ``timeout`` (the horizon), ``collision``,
      ``limit``, ``velocity`` and ``diverged``.
    """

    label: str
    quantity: str
    robot_only: bool = False
    point_only: bool = False


WORDS: dict[str, Word] = {
    "n_rollouts": Word("rollouts", "count"),
    "n_success": Word("succeeded (arrived, no collision, no limit, not diverged)", "count", robot_only=True),
    "n_arrived": Word("arrived (" + ARRIVED + ")", "count"),
    "success_rate": Word("success rate", "fraction", robot_only=True),
    "stop_reasons": Word("why the rollouts stopped (settled: " + SETTLED + ")", "text"),
    "mean_dtw_per_point": Word("DTW per point to the demo, mean", "length"),
    "mean_dtw": Word("DTW accumulated over the resampled points (the LASA protocol's number), mean", "length",
                     point_only=True),
    "mean_frechet": Word("Fréchet distance to the demo, mean", "length"),
    "mean_swept_area": Word("area between the path and the demo, mean", "area", point_only=True),
    "max_final_distance": Word("distance to the goal at the stop, worst", "length"),
    "mean_final_distance": Word("distance to the goal at the stop, mean", "length"),
    "mean_time_to_arrive": Word("time to arrive, mean", "s"),
    "min_joint_margin": Word("closest approach to a joint limit", "rad", robot_only=True),
    "n_limit_violations": Word("joint-limit violations", "count", robot_only=True),
    "n_collisions": Word("collisions", "count", robot_only=True),
    "min_clearance": Word("closest approach to an obstacle", "length", robot_only=True),
    "mean_orientation_error_deg": Word("fingertip-axis error at the stop, mean", "deg", robot_only=True),
    "max_orientation_error_deg": Word("fingertip-axis error at the stop, worst", "deg", robot_only=True),
    "tracking_p50": Word("joint tracking error, median", "rad", robot_only=True),
    "max_tracking_p99": Word("joint tracking error, 99th percentile of the worst rollout", "rad", robot_only=True),
    "max_clipped_fraction": Word("control ticks with a clipped torque, worst rollout", "fraction", robot_only=True),
    "max_push_deviation": Word("hand pushed off its commanded path, worst", "length", robot_only=True),
}

#: metric keys named after a scene body or articulation: (pattern, label template, quantity)
_PATTERNS = (
    (r"n_(\w+)_closed", "{0} closed at the end", "count"),
    (r"max_(\w+)_opening_final", "{0}'s opening at the end, worst", "length"),
    (r"max_peak_force_(\w+)", "peak contact force on {0}", "N"),
)

#: display unit and scale of each quantity (length: m -> mm for robot tasks; a task in mm stays mm)
_UNITS = {"count": ("", 1.0), "fraction": ("%", 100.0), "deg": ("deg", 1.0), "s": ("s", 1.0),
          "rad": ("mrad", 1e3), "N": ("N", 1.0), "text": ("", 1.0)}


def word(key: str) -> Word | None:
    """The word of an aggregate key, or None for a key with no plain name (not shown)."""
    if key in WORDS:
        return WORDS[key]
    for pattern, label, quantity in _PATTERNS:
        m = re.fullmatch(pattern, key)
        if m:
            return Word(label.format(m.group(1).replace("_", " ")), quantity, robot_only=True)
    return None


def unit_and_scale(quantity: str, length_unit: str) -> tuple[str, float]:
    """The unit a person reads ``quantity`` in and the factor from metrics.json's value to it."""
    if quantity in ("length", "area"):
        unit, scale = ("mm", 1e3) if length_unit == "m" else (length_unit, 1.0)
        return (unit + "²", scale**2) if quantity == "area" else (unit, scale)
    return _UNITS[quantity]


def display(key: str, value: Any, length_unit: str) -> tuple[str, str] | None:
    """(plain name, value with its unit) of one aggregate, or None where it has no word."""
    w = word(key)
    if w is None:
        return None
    if isinstance(value, dict):
        return w.label, ", ".join(f"{k} {v}" for k, v in value.items())
    return w.label, value_text(value, w.quantity, length_unit)


def value_text(value: Any, quantity: str, length_unit: str) -> str:
    """One value of ``quantity`` as a person reads it: in its display unit, 3 significant digits
    ("—" for None; counts as integers; text as it is)."""
    if value is None:
        return "—"
    if quantity == "text" or isinstance(value, (str, bool)):
        return str(value)
    unit, scale = unit_and_scale(quantity, length_unit)
    if quantity == "count":
        return str(int(value))
    v = float(value) * scale
    return f"{v:.3g} {unit}".strip() if abs(v) < 1e4 else f"{v:.0f} {unit}".strip()


def shown(key: str, robot: bool) -> bool:
    """Whether the aggregate ``key`` belongs in the report of a robot (or a point) run."""
    w = word(key)
    return w is not None and not (w.robot_only and not robot) and not (w.point_only and robot)


#: keys of metrics.json files written before the words above (read as their new names)
OLD_NAMES = {"n_converged": "n_arrived", "mean_time_to_converge": "mean_time_to_arrive"}


def current(agg: dict) -> dict:
    """An aggregate dict with its keys under their current names (older metrics.json files)."""
    return {OLD_NAMES.get(k, k): v for k, v in agg.items()}
