"""Articulated scene objects for the dynamics simulation: a drawer on a prismatic joint between two bodies of
``task.scene`` (``task.articulated``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError
from rmpcli.inputs import mapping_with, number

FIELDS = ("fixed", "moving", "type", "axis", "mass", "friction", "damping", "opening", "max_opening",
          "closed_tolerance")


@dataclass
class Articulation:
    """A prismatic joint between two scene bodies, declared in the task config (``task.articulated``,
    name -> spec) over two bodies of ``task.scene``:

    - ``fixed``: the body that stays (the cabinet), ``moving``: the body on the joint (the drawer
      front the hand pushes);
    - ``axis`` (3,): the direction, in the object frame, in which the moving body travels as the
      drawer *opens* (normalised); the joint position is the opening (m): 0 = closed (the pose the
      scene gives the moving body), limits [0, ``max_opening``];
    - ``mass`` (kg) of the moving body, ``friction`` (N, Coulomb, at the joint) and ``damping``
      (N·s/m, viscous, at the joint);
    - ``opening``: the initial opening (m), or ``auto``: the length of the demonstrated final push
      along the closing direction (:func:`demonstrated_push`);
    - ``closed_tolerance`` (m): the drawer counts as closed at the end when its opening is at most this.

    In the kinematic mode the two bodies stay static boxes as declared; only ``simulate.mode=dynamics``
    builds the joint (:func:`drawer_urdf`, loaded by :class:`rmpcli.sim.scene.Scene`).
    """

    name: str
    fixed: str
    moving: str
    axis: np.ndarray  # (3,) unit, object frame, the opening direction
    mass: float  # kg
    friction: float  # N
    damping: float  # N·s/m
    opening: float | str  # m, or "auto"
    max_opening: float  # m
    closed_tolerance: float  # m


def parse_articulated(spec: Mapping | None, scene_names: Sequence[str]) -> list[Articulation]:
    """Validate ``task.articulated``; ConfigError (one line) naming the field otherwise."""
    out = []
    for name, a in (spec or {}).items():
        where = f"task.articulated.{name}"
        a = mapping_with(a, where, FIELDS)
        if a.get("type", "prismatic") != "prismatic":
            raise ConfigError(f"{where}.type = {a.get('type')!r}; only prismatic joints are supported")
        for key in ("fixed", "moving"):
            if a.get(key) not in scene_names:
                hint = "; a cleared scene needs ~task.articulated too" if not scene_names else ""
                raise ConfigError(f"{where}.{key} = {a.get(key)!r} is not a body of task.scene "
                                  f"({', '.join(scene_names) or 'none'}{hint})")
        if a["fixed"] == a["moving"]:
            raise ConfigError(f"{where}: fixed and moving must be two different bodies")
        try:
            axis = np.asarray([float(v) for v in a.get("axis")], dtype=np.float64)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            axis = np.zeros(0)
        if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9:
            raise ConfigError(f"{where}.axis = {a.get('axis')!r} must be 3 finite numbers, not all 0 (a direction "
                              "in the object frame)")
        opening = a.get("opening", "auto")
        if opening != "auto":
            opening = number(a, "opening", where, "m")
        max_opening = number(a, "max_opening", where, "m", strict=True)
        if opening != "auto" and float(opening) > max_opening:
            raise ConfigError(f"{where}.opening = {opening} m exceeds max_opening = {max_opening} m")
        out.append(Articulation(str(name), str(a["fixed"]), str(a["moving"]), axis / np.linalg.norm(axis),
                                number(a, "mass", where, "kg", strict=True), number(a, "friction", where, "N"),
                                number(a, "damping", where, "N·s/m"), opening, max_opening,
                                number(a, "closed_tolerance", where, "m", strict=True)))
    return out


def demonstrated_push(paths: Sequence[np.ndarray], closing: np.ndarray, lateral_tolerance: float = 0.02
                      ) -> tuple[float, np.ndarray]:
    """The length (m) of the demonstrated final push along the unit ``closing`` direction.

    For each path (T, 3) m (the gripper in the object frame, ending at its goal), walk back from
    the end while the hand stays within ``lateral_tolerance`` (m) of the closing line through the
    end point — the hand lined up with the drawer's axis, pushing; that demonstration's push is the
    distance covered along ``closing`` over that final stretch. Returns the median over the
    demonstrations and each one's length (K,) m. (On the shipped drawer demos: 0.147-0.231 m,
    median 0.195 m; four of the six also pause, < 3 cm/s, 15-16 cm before the end — the hand
    meeting the front — which this rule does not use.)"""
    closing = np.asarray(closing, dtype=np.float64) / np.linalg.norm(closing)
    lengths = []
    for p in paths:
        rel = np.asarray(p, dtype=np.float64) - np.asarray(p, dtype=np.float64)[-1]
        along = rel @ closing
        lateral = np.linalg.norm(rel - np.outer(along, closing), axis=1)
        start = len(rel) - 1
        while start > 0 and lateral[start - 1] <= lateral_tolerance:
            start -= 1
        lengths.append(float(-along[start]))
    arr = np.asarray(lengths)
    return float(np.median(arr)), arr


def _box_inertia(mass: float, half: np.ndarray) -> tuple[float, float, float]:
    a, b, c = 2 * np.asarray(half, dtype=np.float64)
    return mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    from scipy.spatial.transform import Rotation

    x, y, z = Rotation.from_matrix(R).as_euler("xyz")  # extrinsic x-y-z = URDF's R = Rz Ry Rx
    return float(x), float(y), float(z)


def drawer_urdf(art: Articulation, fixed: Any, moving: Any, colors: Mapping[str, Sequence[float]]) -> str:
    """URDF text of the drawer: base link = the ``fixed`` box (static), one link = the ``moving``
    box (``art.mass``) on a prismatic joint along ``art.axis``, limits [0, max_opening]. The base
    frame is the fixed body's frame; ``fixed`` and ``moving`` are :class:`SceneObject` boxes whose
    ``T_local`` are poses in the object frame. Friction and damping are applied by the simulator
    (URDF joint dynamics are left at 0)."""
    for o in (fixed, moving):
        if o.shape != "box":
            raise ConfigError(f"task.articulated.{art.name}: {o.name} must be a box (it is a {o.shape})")
    rel = np.linalg.inv(fixed.T_local) @ moving.T_local  # the moving body's closed pose in the base frame
    axis_link = moving.T_local[:3, :3].T @ art.axis  # the joint axis in the moving link's (= joint) frame
    ixx, iyy, izz = _box_inertia(art.mass, moving.dims["half_extents"])

    def box(o: Any) -> str:
        hx, hy, hz = (2 * np.asarray(o.dims["half_extents"])).tolist()
        r, g, b, a = colors[o.role]
        return (f'<visual><geometry><box size="{hx} {hy} {hz}"/></geometry><material name="{o.name}_m">'
                f'<color rgba="{r} {g} {b} {a}"/></material></visual>'
                f'<collision><geometry><box size="{hx} {hy} {hz}"/></geometry></collision>')

    xyz = " ".join(f"{v:.9g}" for v in rel[:3, 3])
    rpy = " ".join(f"{v:.9g}" for v in _rpy(rel[:3, :3]))
    ax = " ".join(f"{v:.9g}" for v in axis_link)
    return (f'<?xml version="1.0"?><robot name="{art.name}">'
            f'<link name="{fixed.name}"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" '
            f'izz="0"/></inertial>{box(fixed)}</link>'
            f'<link name="{moving.name}"><inertial><mass value="{art.mass}"/><inertia ixx="{ixx}" ixy="0" ixz="0" '
            f'iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>{box(moving)}</link>'
            f'<joint name="{art.name}_joint" type="prismatic"><parent link="{fixed.name}"/>'
            f'<child link="{moving.name}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{ax}"/>'
            f'<limit lower="0" upper="{art.max_opening}" effort="1000" velocity="10"/>'
            f'<dynamics damping="0" friction="0"/></joint></robot>')
