"""Demonstration preprocessing: static-segment removal, smoothing, resampling (pure numpy/scipy)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import savgol_filter

from rmpcli.errors import DemoError


@dataclass
class Processed:
    """One preprocessed demonstration, resampled to ``n`` points evenly spaced in time.

    - ``t``: (n,) s, starting at 0.
    - ``x``: (n, d) positions (same unit as the input), shifted so that ``x[-1] == goal_shift``
      is subtracted (see :func:`shift_to_origin`).
    - ``v``: (n, d) finite-difference velocities, unit/s.
    - ``u``: (n, d) unit-norm directions of motion (dimensionless).
    - ``n_static_start`` / ``n_static_end``: raw samples removed as static.
    - ``duration``: s, duration of the moving part (what ``t[-1]`` spans).
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    n_static_start: int
    n_static_end: int
    duration: float


#: ``static_threshold=auto``: per demonstration, these fractions of its excursion (the largest distance
#: of a sample from its first / last sample) are the start / end thresholds. Chosen on the two real
#: Franka tasks (docs/benchmarks/own_demos_derived.md): the door's slow creeping starts (~0.01 rad over
#: ~1 s) must go, or the nominal's many slow samples there leave a spurious minimum beside its start; a tenth of
#: that at the end keeps the final approach, which sets the goal.
AUTO_START, AUTO_END = 4e-3, 4e-4
#: ... and never below this many times the distance two samples of a still arm lie apart by noise alone
#: (√2 × :func:`noise_level`): with 0.5 mrad of encoder noise per joint, 0.04 % of a 2.5 rad excursion
#: (1 mrad) found no static end at all, and the 1.5-4 s the arm rested at the goal were kept as motion.
AUTO_NOISE = 3.0


def noise_level(x: np.ndarray) -> float:
    """Sample noise of one demo ``x`` (n, d), same unit: the norm over the d columns of each column's
    white-noise std, estimated robustly from second differences (white noise of std s gives second
    differences of std √6·s; the median absolute deviation ignores the samples where the motion
    itself bends). 0 for fewer than 3 samples or noise-free data."""
    if len(x) < 3:
        return 0.0
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return float(np.linalg.norm(1.4826 * mad / np.sqrt(6.0)))


def static_thresholds(x: np.ndarray, threshold: float | str) -> tuple[float, float]:
    """(start, end) thresholds of :func:`static_mask_bounds` for one demo ``x`` (n, d): the
    number given for both, or ``"auto"``: :data:`AUTO_START` / :data:`AUTO_END` of the excursion from
    the first / last sample, at least :data:`AUTO_NOISE` × √2 × :func:`noise_level`."""
    if isinstance(threshold, str):
        if threshold != "auto":
            raise DemoError(f"preprocess.static_threshold={threshold!r}; give a number >= 0 or auto")
        floor = AUTO_NOISE * np.sqrt(2.0) * noise_level(x)
        return (max(AUTO_START * float(np.linalg.norm(x - x[0], axis=1).max()), floor),
                max(AUTO_END * float(np.linalg.norm(x - x[-1], axis=1).max()), floor))
    return float(threshold), float(threshold)


def static_mask_bounds(x: np.ndarray, threshold: float, end_threshold: float | None = None) -> tuple[int, int]:
    """Indices ``(i0, i1)`` of the moving part: ``x[i0:i1]``.

    A leading sample is static while it lies within ``threshold`` (same unit as ``x``) of the
    first sample; a trailing one while within ``end_threshold`` (default ``threshold``) of the
    last sample. The last static sample on each side is kept, so the moving part starts where
    motion starts.
    """
    end_threshold = threshold if end_threshold is None else end_threshold
    d0 = np.linalg.norm(x - x[0], axis=1)
    d1 = np.linalg.norm(x - x[-1], axis=1)
    moving0 = np.flatnonzero(d0 > threshold)
    moving1 = np.flatnonzero(d1 > end_threshold)
    if moving0.size == 0 or moving1.size == 0:
        return 0, 0
    i0 = max(int(moving0[0]) - 1, 0)
    i1 = min(int(moving1[-1]) + 2, len(x))
    return i0, i1


def remove_static(t: np.ndarray, x: np.ndarray, threshold: float | str, name: str = "demo",
                  unit: str = "task units") -> tuple[np.ndarray, np.ndarray, int, int]:
    """Cut the static segments at the start and end; returns ``t`` re-zeroed, ``x``, counts.
    ``threshold``: a number (both ends) or ``"auto"`` (:func:`static_thresholds`), in ``unit`` (the
    unit of ``x``, named in the error)."""
    th0, th1 = static_thresholds(x, threshold)
    i0, i1 = static_mask_bounds(x, th0, th1)
    if i1 - i0 < 2:
        reach = float(np.linalg.norm(x - x[0], axis=1).max()) if len(x) else 0.0
        used = (f"preprocess.static_threshold={threshold} {unit}" if not isinstance(threshold, str) else
                f"preprocess.static_threshold=auto ({th0:.3g} / {th1:.3g} {unit} at the start / end)")
        # metres read as mm: a real demo that moves, but under 5 mm, from a user's file
        metres = unit == "mm" and 0 < reach < 5.0 and name.endswith(".csv")
        raise DemoError(
            f"{name}: no sample lies more than {used} from both its first and its last sample (its farthest is "
            f"{reach:.3g} {unit} from the first); lower the threshold or check the file"
            + ("; if the file is in metres, set task.units=m" if metres else "")
        )
    return t[i0:i1] - t[i0], x[i0:i1], i0, len(x) - i1


def smooth(x: np.ndarray, window: int, order: int, name: str = "demo") -> np.ndarray:
    """Savitzky-Golay smoothing along time (``scipy.signal.savgol_filter``), (T, d) -> (T, d).

    ``window`` is in samples (odd, > ``order``); ``window <= 1`` disables smoothing.
    """
    if window <= 1:
        return x.copy()
    if len(x) < window:
        raise DemoError(
            f"{name}: {len(x)} moving samples, fewer than preprocess.smooth_window={window}; "
            "use a smaller window or a longer demonstration"
        )
    return savgol_filter(x, window_length=window, polyorder=order, axis=0, mode="interp")


def resample(t: np.ndarray, x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Cubic-spline resampling to ``n`` points evenly spaced in time: (n,), (n, d)."""
    t_new = np.linspace(t[0], t[-1], n)
    return t_new, CubicSpline(t, x, axis=0)(t_new)


def velocities(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Finite-difference velocities (second order inside, first order at the ends), (n, d)."""
    return np.gradient(x, t, axis=0)


def unit_directions(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Unit-norm directions of motion, (n, d). A zero velocity takes its neighbour's direction."""
    speed = np.linalg.norm(v, axis=1)
    u = np.zeros_like(v)
    ok = speed > eps * max(float(speed.max()), 1.0)
    if not ok.any():
        raise DemoError("a demonstration has zero velocity everywhere after resampling")
    u[ok] = v[ok] / speed[ok, None]
    idx = np.flatnonzero(ok)
    for i in np.flatnonzero(~ok):  # rare: nearest moving sample's direction
        u[i] = u[idx[np.argmin(np.abs(idx - i))]]
    return u


@dataclass(frozen=True)
class Cleaning:
    """The settings of :func:`preprocess_one`'s steps (the ``preprocess`` config section's)."""

    static_threshold: float | str  # the demo's unit (of x), or "auto": per demo (:func:`static_thresholds`)
    smooth_window: int  # samples, odd; 1: no smoothing
    smooth_order: int  # the Savitzky-Golay polynomial order, < smooth_window
    n_points: int  # samples after resampling, evenly spaced in time

    @classmethod
    def from_config(cls, p: Any) -> Cleaning:
        """The four settings of a ``preprocess`` config section, as they are."""
        return cls(static_threshold=p.static_threshold, smooth_window=p.smooth_window, smooth_order=p.smooth_order,
                   n_points=p.n_points)


def preprocess_one(name: str, t: np.ndarray, x: np.ndarray, cleaning: Cleaning, *, unit: str = "task units",
                   where: str | None = None) -> Processed:
    """Static removal -> Savitzky-Golay -> cubic resampling -> velocities -> directions.

    ``t``: (T,) float64, s, strictly increasing; ``x``: (T, d) float64 positions in the demonstration's
    space and unit (joint space in rad for robot demos before forward kinematics; task space in m or mm)
    — the conventions of every function here. The result is *not* shifted; see :func:`shift_to_origin`.
    ``unit``: the unit of ``x``; ``where``: the demo's file, named in errors (default ``name``).
    """
    c = cleaning
    t1, x1, n0, n1 = remove_static(t, x, c.static_threshold, where or name, unit)
    xs = smooth(x1, c.smooth_window, c.smooth_order, name)
    tr, xr = resample(t1, xs, c.n_points)
    v = velocities(tr, xr)
    return Processed(name, tr, xr, v, unit_directions(v), n0, n1, float(t1[-1]))


def shift_to_origin(demos: list[Processed], mode: str) -> np.ndarray:
    """Translate so that the demonstrations converge to the origin (in place).

    ``mode="per_demo"`` subtracts each demo's own end point (the paper's choice: every demo
    ends exactly at the origin); ``mode="mean"`` subtracts the mean end point (keeps the
    spread of end points). Returns the per-demo shifts, (K, d).
    """
    ends = np.stack([d.x[-1] for d in demos])
    if mode == "per_demo":
        shifts = ends
    elif mode == "mean":
        shifts = np.repeat(ends.mean(axis=0, keepdims=True), len(demos), axis=0)
    else:
        raise DemoError(f"preprocess.goal_shift={mode!r} is not valid; use 'per_demo' or 'mean'")
    for d, s in zip(demos, shifts, strict=True):
        d.x = d.x - s
    return shifts
