"""The checks that turn a ``robot`` config into :class:`~rmpcli.robots.panda.PandaModel`'s arrays: the URDF's serial
arm chain, the finger opening, the control points and collision spheres, the joint limits (m, rad, rad/s). Each
raises ConfigError naming the ``robot.*`` key, the value and what would be valid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from rmpcli.errors import ConfigError

N_JOINTS = 7

_FINGER_SLACK = 1e-3  # m: the drawer demos record 0.0405 m, 0.5 mm above the URDF's 0.04 limit


class ArmJoints(NamedTuple):
    """The URDF's movable joints, as the model uses them."""

    arm: list[str]  # (7,) the revolute arm joints, URDF order: the model's joint space
    fingers: list[str]  # the prismatic finger joints, held at the finger opening
    joints: dict[str, Any]  # every joint of the URDF by name (the parser's joint objects)


class Points(NamedTuple):
    """The model's task-space points: control points first, then the collision-sphere centres."""

    names: list[str]  # (P,) control point names, then sphere_0, sphere_1, ...
    links: list[str]  # (P,) each point's URDF link
    offsets: list[tuple[float, float, float]]  # (P,) m, each point in its link's frame
    radii: list[float]  # (S,) m, the collision spheres' radii

    @property
    def n_control_points(self) -> int:
        return len(self.names) - len(self.radii)  # every sphere adds one name and one radius


def vec3(value: Any, what: str) -> tuple[float, float, float]:
    """``value`` as 3 finite numbers (m); ConfigError naming ``what`` otherwise."""
    try:
        vals = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ConfigError(f"{what} = {value!r} must be a list of 3 numbers (m)") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{what} = {value!r} must be a list of 3 finite numbers (m)")
    return vals[0], vals[1], vals[2]


def vec7(value: Any, what: str, unit: str) -> list[float]:
    """``value`` as one finite number per joint (in ``unit``); ConfigError naming ``what`` otherwise."""
    try:
        vals = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ConfigError(f"{what} = {value!r} must be a list of {N_JOINTS} numbers ({unit})") from None
    if len(vals) != N_JOINTS or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{what} = {value!r} must be a list of {N_JOINTS} finite numbers ({unit}), one per joint")
    return vals


def parse_robot(text: str, urdf_path: Path) -> Any:
    """The URDF text parsed by the engine's parser (its robot: links, joints)."""
    from rmpcli.engine.urdf import parse_urdf

    try:  # quietly: the Panda URDF has <contact>/<material> tags the parser does not know
        return parse_urdf(text)
    except Exception as exc:  # a malformed user URDF
        raise ConfigError(f"robot.urdf = {str(urdf_path)!r} cannot be parsed as a URDF: {exc}") from None


def arm_joints(robot: Any, urdf_path: Path) -> ArmJoints:
    """The URDF's 7 revolute joints, which must form a serial chain in URDF order (the kinematics'
    ω_j = Σ_{k≤j} v_k relies on it), and its prismatic finger joints."""
    joints = {j.name: j for j in robot.joints}
    parent_of = {j.child: j for j in robot.joints}  # child link -> joint
    movable = [j.name for j in robot.joints if j.type != "fixed"]  # URDF order
    arm = [n for n in movable if joints[n].type in ("revolute", "continuous")]
    fingers = [n for n in movable if joints[n].type == "prismatic"]
    if len(arm) != N_JOINTS:
        raise ConfigError(
            f"robot.urdf = {str(urdf_path)!r} has {len(arm)} revolute joints ({', '.join(arm)}); "
            f"the Panda model needs {N_JOINTS}"
        )

    def ancestors(link: str) -> list[str]:  # joints from the link up to the root
        out = []
        while link in parent_of:
            out.append(parent_of[link].name)
            link = parent_of[link].parent
        return out

    for k in range(1, N_JOINTS):
        if arm[k - 1] not in ancestors(joints[arm[k]].child):
            raise ConfigError(
                f"robot.urdf = {str(urdf_path)!r}: joint {arm[k - 1]} is not an ancestor of {arm[k]}; "
                "the Panda model needs a serial chain of revolute joints"
            )
    return ArmJoints(arm, fingers, joints)


def check_finger_opening(value: Any, joints: ArmJoints) -> float:
    """``value`` (m per finger) within every finger joint's URDF limits (+1 mm for the recorded 0.0405 m)."""
    opening = float(value)
    for n in joints.fingers:
        lim = joints.joints[n].limit
        lo, hi = (float(lim.lower), float(lim.upper)) if lim is not None else (-math.inf, math.inf)
        if not (math.isfinite(opening) and lo - _FINGER_SLACK <= opening <= hi + _FINGER_SLACK):
            raise ConfigError(f"robot.finger_opening = {opening!r} is outside [{lo}, {hi}] m ({n}, URDF limits)")
    return opening


def _control_points(control_points: Any, link_names: list[str], out: Points) -> None:
    """Append ``robot.control_points`` (name -> (link, offset) or {link, offset}) to ``out``."""
    valid_links = ", ".join(link_names)
    if not isinstance(control_points, Mapping):
        raise ConfigError(f"robot.control_points = {control_points!r} must be a mapping name -> {{link, offset}}")
    for name, spec in control_points.items():
        try:
            link, offset = (spec["link"], spec["offset"]) if isinstance(spec, Mapping) else spec
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"robot.control_points.{name} = {spec!r} must be (link, offset) / {{link, offset}}") \
                from None
        if link not in link_names:
            raise ConfigError(
                f"robot.control_points.{name}.link = {link!r} is not a link of the URDF; valid links: {valid_links}"
            )
        out.names.append(str(name))
        out.links.append(str(link))
        out.offsets.append(vec3(offset, f"robot.control_points.{name}.offset"))


def _spheres(spheres: Sequence[Any], link_names: list[str], out: Points) -> None:
    """Append ``robot.collision_spheres`` ((link, offset, radius) or {link, offset, radius}) to ``out``."""
    valid_links = ", ".join(link_names)
    for i, sph in enumerate(spheres):
        try:
            link, offset, radius = (sph["link"], sph["offset"], sph["radius"]) if isinstance(sph, Mapping) else sph
        except (KeyError, TypeError, ValueError):
            raise ConfigError(
                f"robot.collision_spheres[{i}] = {sph!r} must be (link, offset, radius) / {{link, offset, radius}}"
            ) from None
        if link not in link_names:
            raise ConfigError(
                f"robot.collision_spheres[{i}].link = {link!r} is not a link of the URDF; valid links: {valid_links}"
            )
        try:
            r = float(radius)
        except (TypeError, ValueError):
            r = math.nan
        if not (math.isfinite(r) and r > 0):
            raise ConfigError(f"robot.collision_spheres[{i}].radius = {radius!r} must be a finite number > 0 (m)")
        out.names.append(f"sphere_{i}")
        out.links.append(str(link))
        out.offsets.append(vec3(offset, f"robot.collision_spheres[{i}].offset"))
        out.radii.append(r)


def task_points(control_points: Any, spheres: Sequence[Any], link_names: list[str]) -> Points:
    """The control points, then the collision spheres, checked against the URDF's links; at least one."""
    out = Points([], [], [], [])
    _control_points(control_points, link_names, out)
    _spheres(spheres, link_names, out)
    if not out.names:
        raise ConfigError("robot.control_points is empty and there are no collision spheres: give at least one point")
    return out


def joint_limits(lower: Any, upper: Any, velocity_limit: Any,
                 arm: list[str]) -> tuple[list[float], list[float], list[float]]:
    """(lower, upper (7,) rad, velocity limit (7,) rad/s), checked: lower < upper, velocity limits > 0."""
    lo_v = vec7(lower, "robot.lower", "rad")
    hi_v = vec7(upper, "robot.upper", "rad")
    bad = [i for i in range(N_JOINTS) if not lo_v[i] < hi_v[i]]
    if bad:
        i = bad[0]
        raise ConfigError(f"robot.lower[{i}] = {lo_v[i]} must be < robot.upper[{i}] = {hi_v[i]} (rad, {arm[i]})")
    vel = vec7(velocity_limit, "robot.velocity_limit", "rad/s")
    if not all(v > 0 for v in vel):
        raise ConfigError(f"robot.velocity_limit = {vel} must be > 0 (rad/s) for every joint")
    return lo_v, hi_v, vel
