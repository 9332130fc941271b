"""Franka Emika Panda kinematics for RMPflow: batched positions, Jacobians and J̇q̇ of points
(:class:`PandaModel`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError
from rmpcli.inputs import config_dir
from rmpcli.robots.checks import (
    N_JOINTS,
    arm_joints,
    check_finger_opening,
    joint_limits,
    parse_robot,
    task_points,
    vec7,
)

#: the arms of ``conf/robot/``: one kinematic chain (the Panda's), each with its own limits
ARMS = ("panda", "fr3")


def is_arm(name: Any) -> bool:
    """Whether ``robot.name`` is an arm (a robot task), not the point robot."""
    return str(name) in ARMS

@functools.cache
def defaults() -> dict[str, Any]:
    """The Panda's constants from ``conf/robot/panda.yaml``, the one place they are written (the
    config's ``robot=panda`` reads the same file), read on first use: a ``policy.h5`` carries its
    robot in full, so ``rmpcli.load_policy`` never needs the file. Keys:

    - ``DATASHEET_LOWER``, ``DATASHEET_UPPER`` (7,) rad: datasheet joint limits of the real arm (the
      recorded demonstrations respect them; pybullet's URDF limits are 0.07 rad looser);
    - ``DATASHEET_VELOCITY`` (7,) rad/s: datasheet joint velocity limits;
    - ``DEFAULT_FINGER_OPENING`` m: each finger's opening, fixed;
    - ``DEFAULT_CONTROL_POINTS``: name -> (link, offset (3,) m in the link frame), the authors' points
      relative to ``panda_hand`` with the fingers at 0.03999 m (data/franka/README.md);
    - ``DEFAULT_SPHERES``: (link, centre (3,) m in the link frame, radius m) covering the arm from
      link3 to the hand, placed on pybullet's collision meshes (each link's union of spheres contains
      85-100 % of the mesh surface, 95 % of it within 6 mm of a sphere; the fingers, which carry the
      control points that touch the task objects, are not covered).
    """
    import yaml

    path = config_dir() / "robot" / "panda.yaml"
    try:
        spec = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the Panda's constants ({exc})") from None
    if not isinstance(spec, dict) or not {"lower", "upper", "velocity_limit", "control_points",
                                          "collision_spheres", "finger_opening"} <= set(spec):
        raise ConfigError(f"{path}: needs lower, upper, velocity_limit, control_points, collision_spheres and "
                          "finger_opening")
    return {
        "DATASHEET_LOWER": tuple(float(v) for v in spec["lower"]),
        "DATASHEET_UPPER": tuple(float(v) for v in spec["upper"]),
        "DATASHEET_VELOCITY": tuple(float(v) for v in spec["velocity_limit"]),
        "DEFAULT_FINGER_OPENING": float(spec["finger_opening"]),
        "DEFAULT_CONTROL_POINTS": {str(name): (str(v["link"]), tuple(float(x) for x in v["offset"]))
                                   for name, v in spec["control_points"].items()},
        "DEFAULT_SPHERES": tuple((str(v["link"]), tuple(float(x) for x in v["offset"]), float(v["radius"]))
                                 for v in spec["collision_spheres"]),
    }


def __getattr__(name: str) -> Any:
    """``DATASHEET_*`` and ``DEFAULT_*`` as module attributes (read from the yaml on first use)."""
    if name.startswith(("DATASHEET_", "DEFAULT_")) and name in defaults():
        return defaults()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def panda_urdf_path(urdf: str | None = None) -> Path:
    """The Panda URDF file: ``urdf`` if given, else pybullet_data's ``franka_panda/panda.urdf``.

    Raises ConfigError when the file does not exist.
    """
    if urdf is None:
        import pybullet_data

        path = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
        what = "pybullet_data's franka_panda/panda.urdf"
    else:
        path = Path(str(urdf)).expanduser()
        what = f"robot.urdf = {str(urdf)!r}"
    if not path.is_file():
        raise ConfigError(
            f"{what}: no such file ({path}); give an existing URDF path or null for pybullet_data's Panda"
        )
    return path


def _field(cfg: Any, key: str, default: Any) -> Any:
    """``cfg[key]`` for mappings (dict, OmegaConf DictConfig), ``cfg.key`` otherwise; default if absent."""
    if isinstance(cfg, Mapping):
        value = cfg.get(key, default)
    else:
        value = getattr(cfg, key, default)
    return default if value is None and default is not None else value


class PandaModel:
    """Batched Panda kinematics of control points and collision-sphere centres.

    The kinematics are those of the engine (:class:`rmpcli.engine.kinematics.Chain`, the one
    implementation, float64 from the URDF text): this class parses and validates the robot
    configuration (URDF, control points, collision spheres, limits) and holds it as numpy arrays.

    Frames and units:

    - Base frame: ``panda_link0`` of pybullet_data's ``franka_panda/panda.urdf`` (the arm chain of
      the authors' model). All returned positions are in metres in this frame.
    - Joint space: ``q`` (B, 7) rad and ``qd`` (B, 7) rad/s, columns ``panda_joint1..7`` in
      URDF order. The two prismatic finger joints are *not* degrees of freedom: they are held at
      ``finger_opening`` (m, per finger) and have no Jacobian column.
    - Points: ``P = n_control_points + n_spheres`` task-space points, control points first (in the
      order given), then the collision-sphere centres ``sphere_0, sphere_1, ...``. A point is a
      fixed ``offset`` (3,) in metres expressed in the URDF frame of its link (the link frame, not
      the centre of mass; the same convention as pybullet's ``calculateJacobian`` localPosition).

    Args:
        control_points: name -> (link, offset (3,) m in the link frame).
        spheres: sequence of (link, centre offset (3,) m in the link frame, radius m > 0).
        urdf: URDF path; None = pybullet_data's ``franka_panda/panda.urdf``.
        finger_opening: m per finger, the fixed position of every prismatic (finger) joint (None: the yaml's).
        lower, upper: (7,) joint limits, rad (default: datasheet). Stored, not enforced here.
        velocity_limit: (7,) rad/s (default: datasheet). Stored, not enforced here.

    Attributes:
        n_joints (7), joint_names (7 revolute arm joints, URDF order), link_names (all URDF links),
        point_names (P,), point_links (P,), offsets (P, 3) m, n_control_points, n_spheres, n_points,
        sphere_radii (S,) m, lower / upper (7,) rad, velocity_limit (7,) rad/s (numpy float64),
        urdf_path, urdf_text, chain (the engine's :class:`~rmpcli.engine.kinematics.Chain`).
    """

    n_joints = N_JOINTS
    name = "panda"  # robot.name: which arm's limits (ARMS); from_config sets it
    #: (7,) N·m, the drives' torque limits (Franka datasheet, the same for the Panda and the FR3)
    torque_limit = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

    def __init__(
        self,
        control_points: Mapping[str, tuple[str, Sequence[float]]],
        spheres: Sequence[tuple[str, Sequence[float], float]] = (),
        urdf: str | None = None,
        finger_opening: float | None = None,
        *,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        velocity_limit: Sequence[float] | None = None,
        urdf_text: str | None = None,
    ) -> None:
        from rmpcli.engine.kinematics import Chain

        # urdf_text (e.g. from a compiled policy.h5) wins over the path: no file needed
        self.urdf_path = Path("<policy>") if urdf_text is not None else panda_urdf_path(urdf)
        text = urdf_text if urdf_text is not None else self.urdf_path.read_text()
        self.urdf_text = text
        robot = parse_robot(text, self.urdf_path)
        self.link_names: list[str] = [link.name for link in robot.links]
        joints = arm_joints(robot, self.urdf_path)
        self.joint_names: list[str] = joints.arm
        self.finger_opening = check_finger_opening(
            defaults()["DEFAULT_FINGER_OPENING"] if finger_opening is None else finger_opening, joints)

        pts = task_points(control_points, spheres, self.link_names)
        self.n_control_points = pts.n_control_points
        self.n_spheres = len(pts.radii)
        self.n_points = len(pts.names)
        self.point_names: list[str] = pts.names
        self.point_links: list[str] = pts.links
        self.offsets = np.asarray(pts.offsets, dtype=np.float64).reshape(-1, 3)  # (P, 3) m, link frames
        self.sphere_radii = np.asarray(pts.radii, dtype=np.float64).reshape(-1)  # (S,) m

        lo_v, hi_v, vel = joint_limits(defaults()["DATASHEET_LOWER"] if lower is None else lower,
                                       defaults()["DATASHEET_UPPER"] if upper is None else upper,
                                       defaults()["DATASHEET_VELOCITY"] if velocity_limit is None else velocity_limit,
                                       joints.arm)
        self.lower = np.asarray(lo_v, dtype=np.float64)  # (7,) rad
        self.upper = np.asarray(hi_v, dtype=np.float64)  # (7,) rad
        self.velocity_limit = np.asarray(vel, dtype=np.float64)  # (7,) rad/s
        try:
            self.chain = Chain(text, joints.arm, self.finger_opening, pts.links, self.offsets)
        except ValueError as exc:
            raise ConfigError(f"robot.urdf = {str(self.urdf_path)!r}: {exc}") from None

    @classmethod
    def from_config(cls, robot_cfg: Any, urdf_text: str | None = None) -> PandaModel:
        """Build from the ``robot`` config group (conf/robot/panda.yaml): a dict, an OmegaConf node or
        any attribute-style object with the yaml's fields. Missing fields take the defaults of this
        module, read from conf/robot/panda.yaml. Raises ConfigError naming the bad value.
        """
        name = _field(robot_cfg, "name", "panda")
        if not is_arm(name):
            raise ConfigError(f"robot.name = {name!r}: PandaModel builds an arm: robot={' or robot='.join(ARMS)}")
        cps_cfg = _field(robot_cfg, "control_points", None)
        control_points = dict(defaults()["DEFAULT_CONTROL_POINTS"]) if cps_cfg is None else cps_cfg
        sph_cfg = _field(robot_cfg, "collision_spheres", None)
        spheres = list(defaults()["DEFAULT_SPHERES"]) if sph_cfg is None else sph_cfg
        if isinstance(spheres, (str, bytes, Mapping)) or not isinstance(spheres, Sequence):
            raise ConfigError(f"robot.collision_spheres = {spheres!r} must be a list of {{link, offset, radius}}")

        model = cls(
            control_points,
            spheres,
            urdf=_field(robot_cfg, "urdf", None),
            finger_opening=_field(robot_cfg, "finger_opening", None),
            lower=_field(robot_cfg, "lower", None),
            upper=_field(robot_cfg, "upper", None),
            velocity_limit=_field(robot_cfg, "velocity_limit", None),
            urdf_text=urdf_text,
        )
        model.name = str(name)
        tl = _field(robot_cfg, "torque_limit", None)
        if tl:
            model.torque_limit = np.asarray(vec7(tl, "robot.torque_limit", "N·m"), dtype=np.float64)
            if not (model.torque_limit > 0).all():
                raise ConfigError(f"robot.torque_limit = {list(tl)} must be > 0 (N·m) for every joint")
        jn = _field(robot_cfg, "joint_names", None)
        if jn is not None and [str(n) for n in jn] != model.joint_names:
            raise ConfigError(
                f"robot.joint_names = {list(jn)!r} must be the URDF's revolute joints in order: {model.joint_names}"
            )
        return model

    # ------------------------------------------------------------------------------------------
    def forward(self, q: Any, qd: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, Jacobians and J̇q̇ of all P points (base frame ``panda_link0``).

        Args:
            q: (B, 7) joint positions, rad (numpy, torch or lists).
            qd: (B, 7) joint velocities, rad/s, or None (zero velocity).

        Returns:
            x (B, P, 3) point positions, m, base frame; J (B, P, 3, 7) ∂x/∂q, m/rad, base frame;
            Jdqd (B, P, 3) J̇(q, q̇) q̇, m/s², base frame (zero velocity when ``qd`` is None); float64 numpy.
        """
        q = _numpy(q)
        if q.ndim != 2 or q.shape[1] != N_JOINTS:
            raise ValueError(f"q must have shape (B, {N_JOINTS}), got {tuple(q.shape)}")
        if qd is not None:
            qd = _numpy(qd)
            if qd.shape != q.shape:
                raise ValueError(f"qd must have the shape of q {tuple(q.shape)}, got {tuple(qd.shape)}")
        return self.chain.forward(q, qd)

    __call__ = forward


def _numpy(a: Any) -> np.ndarray:
    if type(a).__module__.startswith("torch"):
        a = a.detach().cpu().numpy()
    return np.asarray(a, dtype=np.float64)
