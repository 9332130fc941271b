"""A minimal URDF reader (xml.etree): links, and joints with their type, parent, child, origin,
axis and limits — what the kinematics need, without importing a robotics stack (or torch).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass(frozen=True)
class Origin:
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Limit:
    lower: float
    upper: float


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: Origin = field(default_factory=Origin)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    limit: Limit | None = None


@dataclass(frozen=True)
class Link:
    name: str


@dataclass
class Robot:
    name: str
    links: list[Link]
    joints: list[Joint]

    @property
    def link_map(self) -> dict[str, Link]:
        return {link.name: link for link in self.links}

    def get_root(self) -> str:
        children = {j.child for j in self.joints}
        roots = [link.name for link in self.links if link.name not in children]
        if len(roots) != 1:
            raise ValueError(f"the URDF has {len(roots)} root links ({roots}); a robot needs exactly one")
        return roots[0]


def _vec(text: str | None, default: tuple[float, float, float], what: str) -> tuple[float, float, float]:
    if text is None:
        return default
    try:
        v = [float(x) for x in text.split()]
    except ValueError:
        raise ValueError(f"{what}={text!r} is not 3 numbers") from None
    if len(v) != 3:
        raise ValueError(f"{what}={text!r} is not 3 numbers")
    return v[0], v[1], v[2]


def parse_urdf(text: str) -> Robot:
    """The :class:`Robot` of a URDF document's text; raises ValueError naming what is malformed.

    Conventions (URDF): ``origin`` = (xyz (3,) m, rpy (3,) rad, R = Rz(yaw) Ry(pitch) Rx(roll)); a
    missing ``<origin>`` is the identity, a missing ``<axis>`` is (1, 0, 0); a missing ``<limit>`` is None.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise ValueError(f"the root element is <{root.tag}>, not <robot>")
    links = [Link(str(e.get("name"))) for e in root.findall("link")]
    joints = []
    for e in root.findall("joint"):
        name, kind = str(e.get("name")), str(e.get("type"))
        if kind not in JOINT_TYPES:
            raise ValueError(f"joint {name} has type {kind!r}; valid: {', '.join(JOINT_TYPES)}")
        parent, child = e.find("parent"), e.find("child")
        if parent is None or child is None or parent.get("link") is None or child.get("link") is None:
            raise ValueError(f"joint {name} needs <parent link=...> and <child link=...>")
        o = e.find("origin")
        origin = Origin() if o is None else Origin(_vec(o.get("xyz"), (0.0, 0.0, 0.0), f"joint {name} origin xyz"),
                                                   _vec(o.get("rpy"), (0.0, 0.0, 0.0), f"joint {name} origin rpy"))
        a = e.find("axis")
        axis = (1.0, 0.0, 0.0) if a is None else _vec(a.get("xyz"), (1.0, 0.0, 0.0), f"joint {name} axis")
        lim = e.find("limit")
        limit = None
        if lim is not None and (lim.get("lower") is not None or lim.get("upper") is not None):
            limit = Limit(float(lim.get("lower", 0.0)), float(lim.get("upper", 0.0)))
        joints.append(Joint(name, kind, str(parent.get("link")), str(child.get("link")), origin, axis, limit))
    names = {link.name for link in links}
    for j in joints:
        for end in (j.parent, j.child):
            if end not in names:
                raise ValueError(f"joint {j.name} refers to link {end!r}, which the URDF does not define")
    return Robot(str(root.get("name", "robot")), links, joints)
