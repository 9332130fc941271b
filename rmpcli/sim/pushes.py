"""Scripted pushes on the hand in the dynamics mode (``simulate.pushes``): parsed, then scheduled per rollout."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rmpcli.errors import ConfigError
from rmpcli.inputs import mapping_with, number

PUSH_FIELDS = ("at", "at_fraction", "force", "duration", "direction")


@dataclass
class Push:
    """An external force on the hand: ``force`` N for ``duration`` s from ``at`` (s) or
    ``at_fraction`` (of the rollout's demo duration; ``"random"``: seeded, uniform in [0.1, 0.7]);
    ``direction`` (3,) base frame or ``"random"`` (seeded, uniform on the sphere)."""

    force: float
    duration: float
    at: float | None = None
    at_fraction: float | str | None = None
    direction: np.ndarray | str = "random"


def parse_pushes(spec: Sequence | None) -> list[Push]:
    """Validate ``simulate.pushes``; ConfigError (one line) naming the push and field otherwise."""
    out = []
    for i, p in enumerate(spec or []):
        key = f"simulate.pushes[{i}]"
        p = mapping_with(p, key, PUSH_FIELDS)
        if (p.get("at") is None) == (p.get("at_fraction") is None):
            raise ConfigError(f"{key}: give exactly one of at (s) or at_fraction (of the demo's duration, or random)")
        vals = {k: number(p, k, key, unit, strict=True) for k, unit in (("force", "N"), ("duration", "s"))}
        frac = p.get("at_fraction")
        if frac is not None and frac != "random":
            try:
                frac = float(frac)
            except (TypeError, ValueError):
                raise ConfigError(f"{key}.at_fraction = {frac!r} must be a number or random") from None
        d = p.get("direction", "random")
        if d != "random":
            try:
                d = np.asarray([float(v) for v in d], dtype=np.float64)
            except (TypeError, ValueError):
                d = np.zeros(0)
            if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-12:
                raise ConfigError(f"{key}.direction = {p.get('direction')!r} must be random or 3 numbers, not all 0")
            d = d / np.linalg.norm(d)
        out.append(Push(vals["force"], vals["duration"], None if p.get("at") is None else float(p["at"]), frac, d))
    return out


def push_schedule(pushes: Sequence[Push], durations: np.ndarray, seed: int) -> list[list[tuple[float, float,
                                                                                                np.ndarray]]]:
    """Per rollout, the pushes as (start s, duration s, force vector (3,) N, base frame); the random
    times and directions are drawn from ``seed`` (the same seed gives the same pushes)."""
    rng = np.random.default_rng(seed + 7919)
    out = []
    for dur in np.asarray(durations, dtype=np.float64):
        mine = []
        for p in pushes:
            if p.at is not None:
                t0 = p.at
            elif p.at_fraction == "random":
                t0 = float(rng.uniform(0.1, 0.7)) * dur
            else:
                t0 = float(p.at_fraction) * dur  # type: ignore[arg-type]
            if isinstance(p.direction, str):
                v = rng.normal(size=3)
                v /= np.linalg.norm(v)
            else:
                v = np.asarray(p.direction)
            mine.append((float(t0), p.duration, p.force * v))
        out.append(mine)
    return out
