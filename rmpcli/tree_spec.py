"""Tree specs (``conf/tree/*.yaml``, the ``tree`` config group) and their validation: leaves keyed
by name, each with a ``type`` from the closed registry of :mod:`rmpcli.engine.registry` and its
parameters, plus ``obstacles`` keyed by name (shapes in m, frame ``base`` or ``object``)."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from typing import Any

from rmpcli.engine.registry import (
    LEAF_TYPES,
    OBSTACLE_COMMON,
    OBSTACLE_SHAPES,
    TreeContext,
    leaf_fields,
    leaf_params,
    one_of,
    pack_obstacle,
)
from rmpcli.errors import ConfigError


def _close(word: str, options: Iterable[str]) -> str:
    m = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {m[0]!r}?)" if m else ""


def validate_tree_spec(spec: Any, *, control_points: list[str], n_spheres: int, subtasks: list[str] | None,
                       where: str = "tree") -> dict:
    """Check a tree spec before anything runs; returns it normalised (defaults filled in).

    ``subtasks``: the run's learned subtasks; ``None`` skips that check (structure only).

    Raises ConfigError naming the leaf/field/value and what is valid.
    """
    if not isinstance(spec, dict) or not isinstance(spec.get("leaves"), dict) or not spec["leaves"]:
        raise ConfigError(f"{where}: needs a non-empty 'leaves' mapping of name -> {{type: ..., ...}}")
    unknown_top = set(spec) - {"name", "leaves", "obstacles"}
    if unknown_top:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown_top)}; valid: name, leaves, obstacles")
    obstacles = {}
    for oname, o in (spec.get("obstacles") or {}).items():
        if not isinstance(o, dict) or not one_of(o.get("shape"), OBSTACLE_SHAPES):
            raise ConfigError(f"{where}.obstacles.{oname}.shape={None if not isinstance(o, dict) else o.get('shape')!r}"
                              f" is not valid; use one of {sorted(OBSTACLE_SHAPES)}")
        allowed = set(OBSTACLE_SHAPES[o["shape"]][0]) | set(OBSTACLE_SHAPES[o["shape"]][1]) | set(OBSTACLE_COMMON)
        bad = set(o) - allowed - {"shape"}
        if bad:
            raise ConfigError(f"{where}.obstacles.{oname}: unknown field(s) {sorted(bad)} for a {o['shape']}; "
                              f"valid: {sorted(allowed)}")
        missing = set(OBSTACLE_SHAPES[o["shape"]][0]) - set(o)
        if missing:
            raise ConfigError(f"{where}.obstacles.{oname}: missing {sorted(missing)} for a {o['shape']}")
        if o.get("frame", "base") not in ("base", "object"):
            raise ConfigError(f"{where}.obstacles.{oname}.frame={o['frame']!r}; use base (panda_link0) or object "
                              "(the task's object frame: the obstacle moves with the object)")
        if "scene" in o and not isinstance(o["scene"], str):
            raise ConfigError(f"{where}.obstacles.{oname}.scene={o['scene']!r} must be the name of a task.scene object")
        try:
            pack_obstacle(o)  # the values: finite, positive sizes, a non-zero axis or normal
        except ValueError as exc:
            raise ConfigError(f"{where}.obstacles.{oname}: {exc}") from None
        obstacles[oname] = dict(o)
    ctx = TreeContext(control_points=control_points, n_spheres=n_spheres, obstacles=list(obstacles),
                      subtasks=subtasks, where=where)
    leaves = {}
    for name, leaf in spec["leaves"].items():
        key = f"{where}.leaves.{name}"
        if not isinstance(leaf, dict) or "type" not in leaf:
            raise ConfigError(f"{key}: needs a 'type'; one of {sorted(LEAF_TYPES)}")
        kind = leaf["type"]
        if not one_of(kind, LEAF_TYPES):
            raise ConfigError(f"{key}.type={kind!r} is not a leaf type{_close(str(kind), LEAF_TYPES)}; "
                              f"valid: {', '.join(sorted(LEAF_TYPES))}")
        fields = leaf_fields(kind)
        unknown = [k for k in leaf if k != "type" and k not in fields]
        if unknown:
            raise ConfigError(f"{key}: unknown field {unknown[0]!r}{_close(unknown[0], fields)} for type {kind}; "
                              f"valid: {', '.join(sorted(fields))}")
        full = {"type": kind, **fields, **{k: v for k, v in leaf.items() if k != "type"}}
        for k, default in fields.items():  # numeric fields (those with a numeric default) must be finite numbers
            v = full[k]
            if isinstance(default, (int, float)) and not isinstance(default, bool) and not (
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
                raise ConfigError(f"{key}.{k}={v!r} must be a finite number (default {default})")
        try:  # the registry's rules for this type: its numbers together ...
            leaf_params(kind, full)
        except ValueError as exc:
            raise ConfigError(f"{key}: {exc}") from None
        rules = LEAF_TYPES[kind].rules
        try:  # ... and its other fields (each message starts with the field: "point=...")
            if rules is not None:
                rules(full, ctx)
        except ValueError as exc:
            raise ConfigError(f"{key}.{exc}") from None
        leaves[name] = full
    return {"name": spec.get("name", "tree"), "leaves": leaves, "obstacles": obstacles}


#: a derived config key (rmpcli.stages.staleness): the subtasks of the tree's learned leaves, on which
#: fit-metric's output depends (not on the hand-designed leaves' parameters)
LEARNED_SUBTASKS_KEY = "tree.learned_subtasks"


def tree_learned_subtasks(tree: Any) -> list[str]:
    """Sorted subtasks of a tree spec's learned leaves (a config node or a plain dict; [] for none)."""
    leaves = (tree or {}).get("leaves") or {}
    return sorted({str(v.get("subtask", k)) for k, v in leaves.items() if (v or {}).get("type") == "learned"})
