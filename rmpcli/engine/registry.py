"""The one registry of leaf types (:data:`LEAF_TYPES`, each a :class:`LeafType`) and obstacle shapes: their
parameters, defaults, units, checks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Param:
    """A numeric leaf parameter: ``default``, ``unit``, ``doc`` and ``span`` (lo, hi), a range of
    valid values the tests sample every parameter from."""

    default: float
    unit: str
    doc: str
    span: tuple[float, float] = (0.0, 1.0)


@dataclass(frozen=True)
class TreeContext:
    """What a leaf's fields are checked against: the robot's control points and collision spheres,
    the tree's obstacles, and the run's learned subtasks (None: not known yet, structure only)."""

    control_points: Collection[str]
    n_spheres: int
    obstacles: Collection[str]
    subtasks: Collection[str] | None = None
    where: str = "tree"  # how messages name the tree (``tree``, or a policy file's stored spec)


@dataclass(frozen=True)
class LeafType:
    """One leaf type of :data:`LEAF_TYPES`.

    A tree spec (``conf/tree/*.yaml``) names a leaf by ``type`` (a key of :data:`LEAF_TYPES`) and
    sets any of its ``params`` (numbers, with the unit given) and ``extras`` (how the builder
    attaches it: a control point, a frame, an obstacle). ``builder`` lists what the robot supplies
    (joint limits, velocity limits). Adding a leaf type = one kernel in :mod:`rmpcli.engine.leaves`,
    one packing branch in :mod:`rmpcli.engine.program`, one loop in :mod:`rmpcli.engine.tree` and one
    entry in :data:`LEAF_TYPES`; the agreement tests iterate over this registry (every type, every parameter).
    """

    params: dict[str, Param]
    extras: dict[str, Any] = field(default_factory=dict)  # spec fields that are not numbers, with defaults
    builder: tuple[str, ...] = ()  # fields the robot or the fitted artifacts supply
    check: Callable[[dict], None] | None = None  # raises ValueError naming the bad value
    #: the extras' rules, ``rules(leaf, ctx)`` with every field filled in: raises ValueError whose
    #: message starts with the field (``point='x' is not a control point; valid: ...``)
    rules: Callable[[dict, TreeContext], None] | None = None
    #: the parameters that only scale dissipation (B ∝ them): with these at 0 the leaf conserves
    #: its energy, which the tests check by finite differences for every leaf type
    dissipation: tuple[str, ...] = ()


def _barrier_check(p: dict) -> None:
    if not 0 < p["min_distance"] < p["active_distance"]:
        raise ValueError(f"need 0 < min_distance ({p['min_distance']}) < active_distance ({p['active_distance']})")
    if p["switch_velocity"] <= 0 or min(p["weight"], p["gain"], p["damping"], p["epsilon"]) < 0:
        raise ValueError("need switch_velocity > 0 and weight, gain, damping, epsilon ≥ 0")


def _goal_check(p: dict) -> None:
    if p["metric_length"] <= 0 or p["alpha"] <= 0 or p["metric_scalar"] < 0 or p["min_metric"] < 0 \
            or p["metric_scalar"] + p["min_metric"] <= 0:
        raise ValueError("goal_attractor needs alpha > 0, metric_length > 0, metric_scalar, min_metric ≥ 0 "
                         "and metric_scalar + min_metric > 0")


def _damping_check(p: dict) -> None:
    if p["weight"] <= 0 or p["gain"] < 0:
        raise ValueError("damping needs weight > 0 and gain ≥ 0")


def _cap_check(p: dict) -> None:
    if not 0 < p["max_ratio"] < 1 or p["weight"] <= 0 or p["gain"] < 0:
        raise ValueError("velocity_cap needs 0 < max_ratio < 1, weight > 0, gain ≥ 0")


def _posture_check(p: dict) -> None:
    if p["weight"] <= 0 or p["gain"] < 0 or p["damping"] < 0:
        raise ValueError("posture needs weight > 0 and gain, damping ≥ 0")


def _learned_check(p: dict) -> None:
    if p["damping"] < 0:
        raise ValueError(f"learned leaf damping={p['damping']} must be ≥ 0 (1/s)")


def one_of(value: Any, options: Collection[str]) -> bool:
    """``value in options`` for a collection of names; False (not a TypeError) for a list or mapping."""
    try:
        return value in options
    except TypeError:  # unhashable: a YAML list or mapping where a name belongs
        return False


def finite_numbers(value: Any, n: int) -> bool:
    """``value`` is a list or tuple of ``n`` finite numbers (bools are not numbers here)."""
    return isinstance(value, (list, tuple)) and len(value) == n and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)


def _learned_rules(leaf: dict, ctx: TreeContext) -> None:
    sub = leaf["subtask"]
    if ctx.subtasks is not None and not one_of(sub, ctx.subtasks):
        raise ValueError(f"subtask={sub!r} has no learned artifact; the run's subtasks are {', '.join(ctx.subtasks)}")
    if not one_of(sub, ctx.control_points):
        raise ValueError(f"subtask={sub!r} is not a control point of the robot ({', '.join(ctx.control_points)}): "
                         "dimension mismatch between the leaf and the tree")


def _goal_rules(leaf: dict, ctx: TreeContext) -> None:
    if not one_of(leaf["point"], ctx.control_points):
        raise ValueError(f"point={leaf['point']!r} is not a control point; valid: {', '.join(ctx.control_points)}")
    if not finite_numbers(leaf["goal"], 3):
        raise ValueError(f"goal={leaf['goal']!r} must be 3 finite numbers (m) to match the 3-D control point")
    if leaf["frame"] not in ("base", "object"):
        raise ValueError(f"frame={leaf['frame']!r}; use base or object")


def _posture_rules(leaf: dict, ctx: TreeContext) -> None:
    if not (leaf["target"] == "demo_end" or finite_numbers(leaf["target"], 7)):
        raise ValueError(f"target={leaf['target']!r} must be demo_end (the demonstrations' mean final configuration) "
                         "or 7 finite joint angles (rad)")


def _collision_rules(leaf: dict, ctx: TreeContext) -> None:
    if not one_of(leaf["obstacle"], ctx.obstacles):
        raise ValueError(f"obstacle={leaf['obstacle']!r} is not declared under {ctx.where}.obstacles "
                         f"({', '.join(ctx.obstacles) or 'none declared'})")
    if leaf["points"] != "spheres":
        raise ValueError(f"points={leaf['points']!r}; only 'spheres' (the robot's collision spheres)")
    if ctx.n_spheres == 0:
        raise ValueError("points=spheres: the robot declares no collision_spheres")


def _barrier(active: float, what: str, unit: str) -> dict[str, Param]:
    return {
        "active_distance": Param(active, unit, f"buffer inside which the leaf acts ({what})", (0.1, 0.4)),
        "min_distance": Param(1e-3, unit, "where the barrier stops steepening (it keeps pushing below)",
                              (1e-3, 0.05)),
        "weight": Param(1.0, "1", "priority weight of the metric", (0.2, 3.0)),
        "gain": Param(1.0, f"{unit}/s²", "barrier strength", (0.2, 3.0)),
        "damping": Param(10.0, "1/s", "damping on approach", (1.0, 20.0)),
        "epsilon": Param(0.1, "1", "metric left when moving away", (0.01, 0.5)),
        "switch_velocity": Param(0.1, f"{unit}/s", "approach speed at which the metric is half on", (0.05, 0.5)),
    }


LEAF_TYPES: dict[str, LeafType] = {
    "learned": LeafType(
        {"damping": Param(10.0, "1/s", "γ_d: B = γ_d M; terminal speed ≈ gain/γ_d", (1.0, 20.0))},
        extras={"subtask": None, "speed": "auto"}, builder=("potential", "metric", "gain"), check=_learned_check,
        rules=_learned_rules, dissipation=("damping",)),
    "goal_attractor": LeafType(
        {"gain": Param(2.0, "m/s²", "far-field acceleration", (0.5, 5.0)),
         "alpha": Param(10.0, "1/m", "soft-normalisation sharpness (s ≈ 1 beyond ~2/alpha)", (2.0, 30.0)),
         "damping": Param(4.0, "1/s", "terminal speed ≈ gain/damping", (1.0, 10.0)),
         "metric_scalar": Param(1.0, "1", "priority c", (0.2, 3.0)),
         "metric_length": Param(0.1, "m", "radius ℓ of the isotropic region", (0.03, 0.5)),
         "min_metric": Param(0.05, "1", "metric floor ε", (0.01, 0.5))},
        extras={"point": None, "goal": None, "frame": "object"}, check=_goal_check, rules=_goal_rules,
        dissipation=("damping",)),
    "joint_limit": LeafType(_barrier(0.2, "from each joint limit", "rad"), builder=("lower", "upper"),
                            check=_barrier_check, dissipation=("damping",)),
    "collision": LeafType(_barrier(0.1, "from the obstacle's surface to a collision sphere's", "m"),
                          extras={"obstacle": None, "points": "spheres"}, check=_barrier_check,
                          rules=_collision_rules, dissipation=("damping",)),
    "damping": LeafType({"gain": Param(1.0, "1/s", "B = gain·weight·I", (0.2, 5.0)),
                         "weight": Param(0.01, "1", "metric weight·I (keeps the root metric definite)", (0.005, 0.5))},
                        check=_damping_check, dissipation=("gain",)),
    "velocity_cap": LeafType({"gain": Param(10.0, "1/s", "damping gain near the cap", (1.0, 20.0)),
                              "weight": Param(0.01, "1", "metric weight·I", (0.005, 0.5)),
                              "max_ratio": Param(0.99, "1", "|q̇|/limit where the damping stops growing",
                                                 (0.5, 0.99))},
                             builder=("limit",), check=_cap_check, dissipation=("gain",)),
    # target: 7 joint angles (rad) or demo_end, the mean of the demonstrations' final configurations (build-tree
    # writes the numbers into the policy's spec)
    "posture": LeafType({"gain": Param(1.0, "1/s²", "stiffness toward the target posture", (0.2, 5.0)),
                         "damping": Param(2.0, "1/s", "damping of the posture motion", (0.5, 10.0)),
                         "weight": Param(0.01, "1", "metric weight·I: a null-space preference, small against the "
                                                    "task leaves", (0.005, 0.5))},
                        extras={"target": "demo_end"}, check=_posture_check, rules=_posture_rules,
                        dissipation=("damping",)),
}

#: obstacle shape -> (required fields, optional fields); every field in m except R (3, 3) and axis (3,)
OBSTACLE_SHAPES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "sphere": (("center", "radius"), ()),
    "capsule": (("p0", "p1", "radius"), ()),
    "cylinder": (("center", "axis", "radius", "half_length"), ()),
    "box": (("center", "half_extents"), ("R",)),
    "plane": (("point", "normal"), ()),  # a half-space, e.g. a table top: point on it, normal toward the robot
}

#: fields every obstacle may have: ``frame`` base (default: the fields are in ``panda_link0``) or object
#: (in the task's object frame: the obstacle moves with the object pose the policy is called with, like the
#: learned leaves' goals); ``scene`` the ``task.scene`` object it was taken from (``{scene: NAME}`` in a tree
#: is resolved into that object's geometry by :func:`rmpcli.sim.obstacles.resolve_scene_obstacles`)
OBSTACLE_COMMON: tuple[str, ...] = ("frame", "scene")

#: one valid obstacle of each shape (the registry-driven tests check every shape's distance, gradient
#: and curvature by finite differences at points around it)
OBSTACLE_EXAMPLES: dict[str, dict[str, Any]] = {
    "sphere": {"shape": "sphere", "center": [0.4, 0.1, 0.3], "radius": 0.05},
    "capsule": {"shape": "capsule", "p0": [0.3, -0.1, 0.3], "p1": [0.5, 0.1, 0.35], "radius": 0.03},
    "cylinder": {"shape": "cylinder", "center": [0.4, 0.0, 0.3], "axis": [0.2, 0.3, 1.0], "radius": 0.04,
                 "half_length": 0.1},
    "box": {"shape": "box", "center": [0.4, 0.0, 0.3], "half_extents": [0.05, 0.08, 0.03]},
    "plane": {"shape": "plane", "point": [0.4, 0.0, 0.1], "normal": [0.1, -0.2, 1.0]},
}


def leaf_fields(kind: str) -> dict[str, Any]:
    """Spec fields of a leaf type with their defaults (numeric params + extras)."""
    lt = LEAF_TYPES[kind]
    return {**{k: p.default for k, p in lt.params.items()}, **lt.extras}


def leaf_params(kind: str, spec: dict) -> dict[str, float]:
    """The numeric parameters of a leaf spec (defaults filled in), checked; ValueError if invalid."""
    lt = LEAF_TYPES[kind]
    p = {k: float(spec.get(k, v.default)) for k, v in lt.params.items()}
    if lt.check is not None:
        lt.check(p)
    return p


def pack_obstacle(o: dict) -> tuple[int, list[float]]:
    """(shape code, parameters) of an obstacle spec ``{"shape": ..., fields}`` for
    :func:`rmpcli.engine.leaves.obstacle_distance` (codes and layouts documented there)."""
    import numpy as np

    def arr(k: str, shape: tuple[int, ...], what: str) -> np.ndarray:
        try:
            v = np.asarray(o.get(k), dtype=np.float64)
        except (TypeError, ValueError):
            v = np.full(1, np.nan)
        if v.shape != shape or not np.isfinite(v).all():
            raise ValueError(f"{k}={o.get(k)!r} must be {what}")
        return v

    def vec(k: str) -> list[float]:
        return arr(k, (3,), "3 finite numbers (m)").tolist()

    def pos(k: str) -> float:
        v = float(arr(k, (), "a finite number > 0 (m)"))
        if not v > 0:
            raise ValueError(f"{k}={o.get(k)!r} must be a finite number > 0 (m)")
        return v

    shape = o["shape"]
    if shape == "sphere":
        return 0, vec("center") + [pos("radius")]
    if shape == "capsule":
        return 1, vec("p0") + vec("p1") + [pos("radius")]
    if shape == "cylinder":
        ax = np.asarray(vec("axis"))
        nrm = float(np.linalg.norm(ax))
        if nrm == 0:
            raise ValueError("axis must not be zero")
        return 2, vec("center") + (ax / nrm).tolist() + [pos("radius"), pos("half_length")]
    if shape == "box":
        R = np.eye(3) if o.get("R") is None else arr("R", (3, 3), "a 3x3 rotation matrix")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
            raise ValueError(f"R={o.get('R')!r} must be a 3x3 rotation matrix (columns = the box axes)")
        he = vec("half_extents")
        if min(he) <= 0:
            raise ValueError(f"half_extents={he} must be > 0 (m)")
        return 3, vec("center") + he + R.reshape(-1).tolist()
    if shape == "plane":
        n = np.asarray(vec("normal"))
        nrm = float(np.linalg.norm(n))
        if nrm == 0:
            raise ValueError("normal must not be zero")
        return 4, vec("point") + (n / nrm).tolist()
    raise ValueError(f"shape={shape!r}; valid: {', '.join(OBSTACLE_SHAPES)}")
