"""The tree's obstacles as scene bodies, and scene bodies as the tree's obstacles."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError
from rmpcli.sim.scene import PLANE_SLAB, SHAPES, SceneObject, parse_task_objects


def resolve_scene_obstacles(tree: dict, scene: Mapping | None) -> dict:
    """The tree spec with each ``tree.obstacles.X = {scene: NAME}`` replaced by the geometry of the
    ``task.scene`` object NAME (its shape, pose and frame: an object-frame body stays in the object
    frame), so that a collision leaf avoids exactly the body the simulation holds and the scene is
    declared once (the drawer's cabinet: a fixture the collision leaf keeps the arm off); it stays a body of
    the scene, not a second one. ConfigError naming the obstacle if NAME is not a scene object or has other
    fields."""
    obstacles = tree.get("obstacles") or {}
    if not any(isinstance(o, Mapping) and "scene" in o for o in obstacles.values()):
        return tree
    by_name = {o.name: o for o in parse_task_objects(scene)}
    out = {}
    for name, o in obstacles.items():
        key = f"tree.obstacles.{name}"
        if isinstance(o, Mapping) and "scene" in o and "shape" in o:
            raise ConfigError(f"{key}: declare either {{scene: NAME}} (a task.scene body) or a shape with its fields, "
                              "not both (rmp writes 'scene' beside the geometry it resolves into policy.h5)")
        if not (isinstance(o, Mapping) and "scene" in o):
            out[name] = o
            continue
        if set(o) != {"scene"}:
            raise ConfigError(f"{key}: an obstacle taken from the scene has the one field 'scene' (its geometry is the "
                              f"scene object's); got {sorted(o)}")
        obj = by_name.get(o["scene"]) if isinstance(o["scene"], str) else None
        if obj is None:
            users = [n for n, lf in (tree.get("leaves") or {}).items() if isinstance(lf, Mapping)
                     and lf.get("obstacle") == name]
            drop = " ".join([f"~tree.obstacles.{name}", *(f"~tree.leaves.{n}" for n in users)])
            raise ConfigError(f"{key}.scene={o['scene']!r} is not an object of task.scene "
                              f"({', '.join(by_name) or 'the task has no scene'}); without that body, drop it: {drop}")
        out[name] = scene_obstacle(obj)
    return {**tree, "obstacles": out}


def scene_obstacle(obj: SceneObject) -> dict:
    """A scene body as a tree obstacle spec (plain lists, its frame kept; ``scene`` names the body)."""
    c, R = obj.T_local[:3, 3], obj.T_local[:3, :3]
    if obj.shape == "box":
        geom: dict[str, Any] = {"shape": "box", "center": c.tolist(), "R": R.tolist(),
                                "half_extents": np.asarray(obj.dims["half_extents"], float).tolist()}
    elif obj.shape == "sphere":
        geom = {"shape": "sphere", "center": c.tolist(), "radius": float(obj.dims["radius"])}
    else:  # cylinder along the body's local z
        geom = {"shape": "cylinder", "center": c.tolist(), "axis": R[:, 2].tolist(),
                "radius": float(obj.dims["radius"]), "half_length": float(obj.dims["length"]) / 2}
    return {**geom, "frame": obj.frame, "scene": obj.name}


def obstacle_objects(obstacles: Mapping | None) -> list[SceneObject]:
    """The tree spec's obstacles (already validated by the tree parser) as bodies in their frame; those
    taken from the scene (``scene`` set) are already bodies of it and are left out.

    A tree obstacle (``tree.obstacles``, :data:`rmpcli.engine.registry.OBSTACLE_SHAPES`) is avoided by the
    collision leaves and stands in the PyBullet world as a body of role ``obstacle`` (its clearance
    recorded), in the frame its spec names (``base``: ``panda_link0``; ``object``: the task's object frame,
    moving with it). Lengths in m."""
    out = []
    for name, o in (obstacles or {}).items():
        if o.get("scene") is not None:
            continue
        shape = o["shape"]
        T = np.eye(4)
        if shape == "sphere":
            T[:3, 3] = o["center"]
            dims: dict[str, Any] = {"radius": float(o["radius"])}
        elif shape == "box":
            T[:3, 3] = o["center"]
            if o.get("R") is not None:
                T[:3, :3] = np.asarray(o["R"], dtype=np.float64)
            dims = {"half_extents": np.asarray(o["half_extents"], dtype=np.float64)}
        elif shape in ("cylinder", "capsule"):
            if shape == "cylinder":
                c, axis = np.asarray(o["center"], float), np.asarray(o["axis"], float)
                length = 2.0 * float(o["half_length"])
            else:
                p0, p1 = np.asarray(o["p0"], float), np.asarray(o["p1"], float)
                c, axis, length = (p0 + p1) / 2, p1 - p0, float(np.linalg.norm(p1 - p0))
            T[:3, 3] = c
            T[:3, :3] = _rotation_z_to(axis)
            dims = {"radius": float(o["radius"]), "length": length}
        elif shape == "plane":  # drawn and checked as a 4 m x 4 m slab, 2 cm thick, its top face on the plane
            n = np.asarray(o["normal"], float) / np.linalg.norm(o["normal"])
            T[:3, :3], T[:3, 3] = _rotation_z_to(n), np.asarray(o["point"], float) - PLANE_SLAB * n
            shape, dims = "box", {"half_extents": np.array([2.0, 2.0, PLANE_SLAB])}
        else:
            raise ConfigError(f"tree.obstacles.{name}.shape = {shape!r}; use {', '.join(SHAPES)}")
        out.append(SceneObject(str(name), shape, "obstacle", str(o.get("frame", "base")), T, dims))
    return out


def _rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is ``axis`` (normalised)."""
    z = np.asarray(axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)
