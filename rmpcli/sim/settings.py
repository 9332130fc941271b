"""The simulate settings that need checking beyond their own field: rates as whole numbers of integration steps,
scripted events (``simulate.events``) as :class:`~rmpcli.engine.robot_rollout.Event` lists; for ``rmp simulate``
and the preflight checks before any stage runs (:mod:`rmpcli.stages.preflight`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.errors import ConfigError


def steps_per(rate_hz: float, dt: float, key: str) -> int:
    """Steps of ``dt`` between evaluations at ``rate_hz``; a whole number or a ConfigError."""
    if rate_hz <= 0:
        raise ConfigError(f"{key}={rate_hz!r} must be > 0 (Hz)")
    n = 1.0 / (rate_hz * dt)
    if n < 1 - 1e-9 or abs(n - round(n)) > 1e-6:
        raise ConfigError(f"{key}={rate_hz:g} Hz is not 1/(k·simulate.dt) for a whole k >= 1 (simulate.dt={dt:g} s, "
                          f"i.e. at most {1 / dt:g} Hz); e.g. {1 / dt:g}, {1 / (2 * dt):g}, {1 / (20 * dt):g}")
    return int(round(n))


def parse_events(sc: Any, poses: np.ndarray, durations: np.ndarray, obstacles: dict) -> list:
    """``simulate.events`` -> engine.robot_rollout.Event list (times per rollout, s)."""
    from rmpcli.engine.robot_rollout import Event
    from rmpcli.sim.scene import rpy_matrix

    out = []
    for i, ev in enumerate(sc.events or []):
        key = f"simulate.events[{i}]"
        kind = ev.get("type")
        if kind not in ("move_object", "add_obstacle"):
            raise ConfigError(f"{key}.type={kind!r}; use move_object or add_obstacle")
        if (ev.get("at") is None) == (ev.get("at_fraction") is None):
            raise ConfigError(f"{key}: give exactly one of at (s) or at_fraction (of the rollout's demo duration)")
        at = (np.full(len(poses), float(ev["at"])) if ev.get("at") is not None
              else float(ev["at_fraction"]) * durations)
        if kind == "move_object":
            shift = np.asarray(ev.get("translate", [0, 0, 0]), dtype=np.float64)
            rot = rpy_matrix(np.radians([0.0, 0.0, float(ev.get("rotate_deg", 0.0))]))
            T = np.repeat(np.eye(4)[None], len(poses), axis=0)
            for r, P in enumerate(poses):  # rotate about the vertical through the object's origin, then translate
                o = P[:3, 3]
                T[r, :3, :3] = rot
                T[r, :3, 3] = o - rot @ o + shift
            out.append(Event("move_object", at, T=T))
        else:
            name = ev.get("obstacle")
            if name not in obstacles:
                raise ConfigError(f"{key}.obstacle={name!r} is not declared under tree.obstacles "
                                  f"({', '.join(obstacles) or 'none declared'})")
            if obstacles[name].get("scene") is not None:
                raise ConfigError(f"{key}.obstacle={name!r} is the scene's {obstacles[name]['scene']!r}, there from "
                                  "the start; add_obstacle adds one of the tree's own obstacles")
            out.append(Event("add_obstacle", at, obstacle=str(name)))
    return out
