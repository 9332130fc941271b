"""Tree specs (YAML), their validation, and the compiled whole-robot policy.

A tree spec (``conf/tree/*.yaml``, the ``tree`` config group) declares leaves keyed by name,
each with a ``type`` from the closed registry :data:`LEAF_SPECS` and its parameters, plus
``obstacles`` keyed by name. ``rmp build-tree`` validates the spec against the robot and the
run's learned artifacts and writes one self-contained ``policy.h5``; :func:`load_policy`
rebuilds the :class:`Policy` from it alone.

Frames and units: joint space q (B, 7) rad, q̇ rad/s, q̈ rad/s²; the robot base frame
``panda_link0`` (m); an object pose is T_base_object (4, 4) or (B, 4, 4) (the object frame
in the base frame). A learned leaf lives in its control point's subtask space: the object
frame shifted by the mean demonstrated end point (``goal_shift``, m), so moving the object
moves every learned leaf's goal.
"""

from __future__ import annotations

import difflib
import inspect
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rmpcli.errors import ArtifactError, ConfigError

# type -> (leaf class name in rmpcli.rmp.leaves, fields set by the builder, extra spec fields)
LEAF_SPECS: dict[str, tuple[str, set[str], dict[str, Any]]] = {
    "learned": ("LearnedAdapter", {"leaf"}, {"subtask": None, "damping": 10.0, "speed": "auto"}),
    "goal_attractor": ("GoalAttractor", {"goal"}, {"point": None, "goal": None, "frame": "object"}),
    "joint_limit": ("JointLimit", {"lower", "upper"}, {}),
    "collision": ("CollisionAvoidance", set(), {"obstacle": None, "points": "spheres"}),
    "damping": ("Damping", set(), {}),
    "velocity_cap": ("VelocityCap", {"limit"}, {}),
}
OBSTACLE_FIELDS = {"sphere": {"center", "radius"}, "box": {"center", "half_extents", "R"},
                   "cylinder": {"center", "axis", "radius", "half_length"}, "capsule": {"p0", "p1", "radius"}}


def _leaf_class(kind: str):
    from rmpcli.rmp import leaves

    return getattr(leaves, LEAF_SPECS[kind][0])


def leaf_fields(kind: str) -> dict[str, Any]:
    """Spec fields of a leaf type with their defaults (constructor parameters + extras)."""
    cls_name, builder, extra = LEAF_SPECS[kind]
    sig = inspect.signature(_leaf_class(kind).__init__)
    fields = {k: (None if v.default is inspect.Parameter.empty else v.default)
              for k, v in sig.parameters.items() if k != "self" and k not in builder}
    return {**fields, **extra}


def _one_of(value: Any, options) -> bool:
    """``value in options`` for a dict or set of names; False (not a TypeError) for a list or mapping value."""
    try:
        return value in options
    except TypeError:  # unhashable: a YAML list or mapping where a name belongs
        return False


def _close(word: str, options) -> str:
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
        if not isinstance(o, dict) or not _one_of(o.get("shape"), OBSTACLE_FIELDS):
            raise ConfigError(f"{where}.obstacles.{oname}.shape={None if not isinstance(o, dict) else o.get('shape')!r}"
                              f" is not valid; use one of {sorted(OBSTACLE_FIELDS)}")
        allowed = OBSTACLE_FIELDS[o["shape"]]
        bad = set(o) - allowed - {"shape"}
        if bad:
            raise ConfigError(f"{where}.obstacles.{oname}: unknown field(s) {sorted(bad)} for a {o['shape']}; "
                              f"valid: {sorted(allowed)}")
        missing = allowed - set(o) - {"R"}
        if missing:
            raise ConfigError(f"{where}.obstacles.{oname}: missing {sorted(missing)} for a {o['shape']}")
        obstacles[oname] = dict(o)
    leaves = {}
    for name, leaf in spec["leaves"].items():
        key = f"{where}.leaves.{name}"
        if not isinstance(leaf, dict) or "type" not in leaf:
            raise ConfigError(f"{key}: needs a 'type'; one of {sorted(LEAF_SPECS)}")
        kind = leaf["type"]
        if not _one_of(kind, LEAF_SPECS):
            raise ConfigError(f"{key}.type={kind!r} is not a leaf type{_close(str(kind), LEAF_SPECS)}; "
                              f"valid: {', '.join(sorted(LEAF_SPECS))}")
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
        if kind == "learned":
            if subtasks is not None and full["subtask"] not in subtasks:
                raise ConfigError(f"{key}.subtask={full['subtask']!r} has no learned artifact; the run's subtasks "
                                  f"are {', '.join(subtasks)}")
            if full["subtask"] not in control_points:
                raise ConfigError(f"{key}.subtask={full['subtask']!r} is not a control point of the robot "
                                  f"({', '.join(control_points)}): dimension mismatch between the leaf and the tree")
        if kind == "goal_attractor":
            if full["point"] not in control_points:
                raise ConfigError(f"{key}.point={full['point']!r} is not a control point; valid: "
                                  f"{', '.join(control_points)}")
            if full["goal"] is None or len(full["goal"]) != 3:
                raise ConfigError(f"{key}.goal={full['goal']!r} must be 3 numbers (m) to match the 3-D control "
                                  "point")
            if full["frame"] not in ("base", "object"):
                raise ConfigError(f"{key}.frame={full['frame']!r}; use base or object")
        if kind == "collision":
            if not _one_of(full["obstacle"], obstacles):
                raise ConfigError(f"{key}.obstacle={full['obstacle']!r} is not declared under {where}.obstacles "
                                  f"({', '.join(obstacles) or 'none declared'})")
            if full["points"] != "spheres":
                raise ConfigError(f"{key}.points={full['points']!r}; only 'spheres' (the robot's collision spheres)")
            if n_spheres == 0:
                raise ConfigError(f"{key}: the robot declares no collision_spheres")
        leaves[name] = full
    return {"name": spec.get("name", "tree"), "leaves": leaves, "obstacles": obstacles}


@dataclass
class LearnedParts:
    """Arrays of one learned leaf (as stored in policy.h5 under learned/<leaf>)."""

    centers: np.ndarray  # (T, 3) m, subtask frame
    biases: np.ndarray  # (T,) m
    tilt: np.ndarray  # (3,)
    sigma: float
    eta: float
    metric_arch: dict
    metric_arrays: dict | None
    gain: float  # m/s²
    damping: float  # 1/s
    goal_shift: np.ndarray  # (3,) m, object frame


class Policy:
    """(q, q̇, object pose) -> q̈ for the Panda, batched. Built by :func:`build_policy`."""

    def __init__(self, model, tree, object_maps: list, default_pose: np.ndarray, spec: dict) -> None:
        self.model = model
        self.tree = tree
        self._object_maps = object_maps
        self.default_pose = np.asarray(default_pose, dtype=np.float64)
        self.spec = spec
        self.set_object_pose(self.default_pose)

    def set_object_pose(self, T_base_object) -> None:
        """Move the object: ``T_base_object`` (4, 4) or (B, 4, 4); every learned leaf follows."""
        T = torch.as_tensor(np.asarray(T_base_object), dtype=self.model.dtype)
        for m in self._object_maps:
            m.set_pose(T[..., :3, :3], T[..., :3, 3])

    def __call__(self, q, qd, object_pose=None) -> torch.Tensor:
        """q̈ (B, 7) rad/s² for q, q̇ (B, 7); ``object_pose`` optional (4, 4) or (B, 4, 4)."""
        if object_pose is not None:
            self.set_object_pose(object_pose)
        q = torch.as_tensor(q, dtype=self.model.dtype)
        qd = torch.as_tensor(qd, dtype=self.model.dtype)
        with torch.no_grad():
            return self.tree.evaluate(q, qd)


def build_policy(spec: dict, model, learned: dict[str, LearnedParts], default_pose: np.ndarray) -> Policy:
    """Compile a validated spec into a :class:`Policy` on ``model`` (a PandaModel).

    A leaf whose field values its constructor rejects raises ConfigError naming the leaf."""
    from rmpcli.rmp.tree import RMPTree

    tree = RMPTree(model.n_joints)
    tree.add_shared_map("fk", lambda q, qd: model.forward(q, qd))
    object_maps: list = []
    for name, leaf in spec["leaves"].items():
        try:
            _add_leaf(tree, name, leaf, spec, model, learned, object_maps)
        except (TypeError, ValueError, KeyError, IndexError, RuntimeError) as exc:
            raise ConfigError(f"tree.leaves.{name}: {exc} (fields: {leaf})") from None
    return Policy(model, tree, object_maps, default_pose, spec)


def _add_leaf(tree, name: str, leaf: dict, spec: dict, model, learned: dict, object_maps: list) -> None:
    """Construct one leaf of a validated spec and attach it to ``tree`` (see build_policy)."""
    from rmpcli.learn.metric import metric_from_arrays
    from rmpcli.learn.potential import Potential
    from rmpcli.rmp import leaves as L
    from rmpcli.rmp.learned import LearnedLeaf
    from rmpcli.rmp.taskmaps import Identity, RigidTransform, SphereDistance, obstacle_from_params

    dt = model.dtype
    names = model.point_names
    n_cp = model.n_control_points
    kind = leaf["type"]
    kw = {k: v for k, v in leaf.items() if k in leaf_fields(kind) and k not in LEAF_SPECS[kind][2]}
    if kind == "learned":
        parts = learned[name]
        pot = Potential(torch.as_tensor(parts.centers, dtype=dt), torch.as_tensor(parts.biases, dtype=dt),
                        parts.sigma, parts.eta, torch.as_tensor(parts.tilt, dtype=dt))
        metric = None if parts.metric_arrays is None else metric_from_arrays(parts.metric_arch,
                                                                             parts.metric_arrays, dt)
        tm = RigidTransform(shift=torch.as_tensor(parts.goal_shift, dtype=dt))
        object_maps.append(tm)
        tree.add_leaf(name, tm, L.LearnedAdapter(LearnedLeaf(pot, metric, parts.gain, parts.damping)),
                      parent=("fk", names.index(leaf["subtask"])))
    elif kind == "goal_attractor":
        goal_map = RigidTransform() if leaf["frame"] == "object" else None
        if goal_map is not None:
            object_maps.append(goal_map)
        tree.add_leaf(name, goal_map, L.GoalAttractor(goal=torch.as_tensor(leaf["goal"], dtype=dt), **kw),
                      parent=("fk", names.index(leaf["point"])))
    elif kind == "joint_limit":
        tree.add_leaf(name, Identity(), L.JointLimit(model.lower, model.upper, **kw))
    elif kind == "damping":
        tree.add_leaf(name, Identity(), L.Damping(**kw))
    elif kind == "velocity_cap":
        tree.add_leaf(name, Identity(), L.VelocityCap(model.velocity_limit, **kw))
    elif kind == "collision":
        o = dict(spec["obstacles"][leaf["obstacle"]])  # {"shape": ..., constructor arguments}
        obst = obstacle_from_params(o)
        radii = model.sphere_radii.tolist()  # one leaf, all spheres in one pass (rows b·K + i)
        tree.add_leaf(name, SphereDistance(obst, radii), L.CollisionAvoidance(**kw),
                      parent=("fk", [n_cp + i for i in range(len(radii))]))


def load_policy(path: str | Path, dtype: torch.dtype = torch.float64) -> Policy:
    """Rebuild the policy from a ``policy.h5`` written by ``rmp build-tree`` (needs no other file)."""
    from rmpcli.io import read_artifact
    from rmpcli.robots.panda import PandaModel

    art = read_artifact(Path(path), "policy")
    try:
        model = PandaModel.from_config(art.attrs["robot"], dtype=dtype, urdf_text=str(art.data["urdf"]))
        learned = {}
        for name, meta in art.attrs["learned"].items():
            arr = art.data["learned"][name]
            learned[name] = LearnedParts(
                centers=arr["centers"], biases=arr["biases"], tilt=arr["tilt"], sigma=meta["sigma"], eta=meta["eta"],
                metric_arch=meta["metric_arch"], metric_arrays=arr.get("metric"), gain=meta["gain"],
                damping=meta["damping"], goal_shift=arr["goal_shift"])
        return build_policy(art.attrs["spec"], model, learned, art.data["default_object_pose"])
    except KeyError as exc:
        raise ArtifactError(f"{path}: policy artifact is missing {exc}; rebuild it with rmp build-tree") from None
