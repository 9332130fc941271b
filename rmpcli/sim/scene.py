"""PyBullet scenes: the Panda, the task's objects (``task.scene``) and the tree's obstacles, one world per
rollout."""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError

SHAPES = ("box", "sphere", "cylinder", "capsule")
PLANE_SLAB = 0.01  # m: half the thickness of the slab that stands for a plane obstacle in PyBullet
ROLES = ("target", "fixture", "obstacle")
FRAMES = ("object", "base")
_COLORS = {"target": (0.85, 0.55, 0.2, 1.0), "fixture": (0.6, 0.6, 0.65, 1.0), "obstacle": (0.8, 0.15, 0.15, 1.0)}


def rpy_matrix(rpy_rad: Any) -> np.ndarray:
    """(3, 3) rotation R = Rz(yaw) Ry(pitch) Rx(roll) (URDF fixed-axis convention)."""
    r, p, y = (float(v) for v in rpy_rad)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _quat_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (pybullet's order)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()
    return float(x), float(y), float(z), float(w)


@dataclass
class SceneObject:
    """One rigid body. ``T_local`` (4, 4): its pose in ``frame`` (m). Dimensions in m."""

    name: str
    shape: str
    role: str
    frame: str
    T_local: np.ndarray
    dims: dict[str, Any] = field(default_factory=dict)
    appear_at: float | None = None  # s; None = present from the start (an "add obstacle" event sets it)


def _vec(value: Any, n: int, key: str, unit: str) -> np.ndarray:
    try:
        arr = np.asarray([float(v) for v in value], dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{key} = {value!r} must be a list of {n} numbers ({unit})") from None
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ConfigError(f"{key} = {value!r} must be a list of {n} finite numbers ({unit})")
    return arr


def _positive(value: Any, key: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{key} = {value!r} must be a finite number > 0 (m)")
    return v


def parse_task_objects(scene: Mapping | None) -> list[SceneObject]:
    """Validate ``task.scene`` (name -> object); ConfigError naming the field.

    A scene is declared in the task config (``task.scene``, a mapping name -> object) plus the obstacles of
    the tree spec (``tree.obstacles``, the same geometry the collision RMPs avoid). Each object has

    - ``shape``: ``box`` (``half_extents`` (3,) m), ``sphere`` (``radius`` m), ``cylinder``
      (``radius`` m, ``length`` m, along the object's local z axis);
    - ``frame``: ``object`` (its pose is given in the task's object frame and follows it: the
      drawer front at the virtual drawer frame, the handle at each demonstration's measured pose)
      or ``base`` (``panda_link0``);
    - ``position`` (3,) m and ``rpy_deg`` (3,) degrees (URDF convention R = Rz Ry Rx) in that frame;
    - ``role``: ``target`` (the thing the skill touches: contacts are recorded, never a failure),
      ``fixture`` (cabinet body, door panel: a contact is a collision) or ``obstacle`` (a contact is
      a collision; clearance is recorded)."""
    out: list[SceneObject] = []
    for name, spec in (scene or {}).items():
        key = f"task.scene.{name}"
        if not isinstance(spec, Mapping):
            raise ConfigError(f"{key} = {spec!r} must be a mapping with shape, role, frame, position, ...")
        allowed = {"shape", "role", "frame", "position", "rpy_deg", "half_extents", "radius", "length"}
        unknown = sorted(set(spec) - allowed)
        if unknown:
            raise ConfigError(f"{key}: unknown field {unknown[0]!r}; valid: {', '.join(sorted(allowed))}")
        shape, role, frame = spec.get("shape"), spec.get("role", "fixture"), spec.get("frame", "base")
        if shape not in ("box", "sphere", "cylinder"):
            raise ConfigError(f"{key}.shape = {shape!r}; use box, sphere or cylinder")
        if role not in ROLES:
            raise ConfigError(f"{key}.role = {role!r}; use {', '.join(ROLES)}")
        if frame not in FRAMES:
            raise ConfigError(f"{key}.frame = {frame!r}; use object or base")
        T = np.eye(4)
        T[:3, 3] = _vec(spec.get("position", [0, 0, 0]), 3, f"{key}.position", "m")
        T[:3, :3] = rpy_matrix(np.radians(_vec(spec.get("rpy_deg", [0, 0, 0]), 3, f"{key}.rpy_deg", "degrees")))
        if shape == "box":
            dims: dict[str, Any] = {"half_extents": _vec(spec.get("half_extents"), 3, f"{key}.half_extents", "m")}
            if (dims["half_extents"] <= 0).any():
                raise ConfigError(f"{key}.half_extents = {list(spec['half_extents'])} must all be > 0 (m)")
        elif shape == "sphere":
            dims = {"radius": _positive(spec.get("radius"), f"{key}.radius")}
        else:
            dims = {"radius": _positive(spec.get("radius"), f"{key}.radius"),
                    "length": _positive(spec.get("length"), f"{key}.length")}
        out.append(SceneObject(str(name), str(shape), str(role), str(frame), T, dims))
    return out


@contextlib.contextmanager
def _quiet(stream_name: str = "stdout"):
    """Silence C-level writes to ``sys.stdout`` or ``sys.stderr``'s file descriptor inside the block."""
    stream = getattr(sys, stream_name)
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):  # no real file (captured): nothing to silence
        yield
        return
    stream.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


class Scene:
    """One PyBullet world (DIRECT, or GUI when ``gui``): the Panda + ``objects``.

    ``T_base_object`` (4, 4) places the ``frame: object`` bodies. Methods set the arm's joints
    (rad), move the object frame, and measure contacts and clearances (m).

    Geometry comes from pybullet primitives only (no files fetched). The robot is pybullet_data's
    ``franka_panda/panda.urdf`` (or ``robot.urdf``) with a fixed base. In a kinematic world its
    joints are *set*, never simulated (the bundled URDF's inertias are placeholders); a dynamics world
    (``dynamics=True``, ``simulate.mode=dynamics``) loads it with the identified inertials of
    :mod:`rmpcli.robots.panda_dynamics`, turns gravity on and builds the articulated objects
    (:mod:`rmpcli.sim.articulated`) as jointed bodies.
    """

    def __init__(self, objects: list[SceneObject], T_base_object: np.ndarray, urdf: str | None = None,
                 finger_opening: float = 0.04, gui: bool = False, dynamics: bool = False, dt: float = 1e-3,
                 articulations: Sequence[Any] = ()) -> None:
        """``dynamics``: a physics world (gravity, time step ``dt`` s, the Panda with its identified
        inertials — :mod:`rmpcli.robots.panda_dynamics` — and its arm's velocity motors off, for
        torque control; the fingers held at ``finger_opening`` by position control) with the
        ``articulations`` (:class:`rmpcli.sim.articulated.Articulation`) built as jointed bodies.
        Otherwise a kinematic world: joints are set, nothing is simulated."""
        with _quiet("stderr"):  # pybullet's C code prints "pybullet build time" on import (to stderr)
            import pybullet as pb
        import pybullet_data
        from pybullet_utils.bullet_client import BulletClient

        from rmpcli.robots.panda import panda_urdf_path

        self._pb = pb
        if gui:
            from rmpcli.errors import ConfigError
            from rmpcli.inputs import has_display

            if not has_display():
                raise ConfigError("simulate.gui=true: a PyBullet window needs a display and DISPLAY is not set "
                                  "(run under xvfb-run, or leave simulate.gui=false)")
        with _quiet("stdout"):  # ... and "argv[0]=" on connect
            self.client = BulletClient(connection_mode=pb.GUI if gui else pb.DIRECT)
        c = self.client
        c.setAdditionalSearchPath(pybullet_data.getDataPath())
        path = panda_urdf_path(urdf)
        self.dynamics = bool(dynamics)
        if self.dynamics:
            from rmpcli.robots.panda_dynamics import dynamics_urdf

            self.robot = c.loadURDF(str(dynamics_urdf(path)), useFixedBase=True,
                                    flags=pb.URDF_USE_INERTIA_FROM_FILE)
            c.setGravity(0.0, 0.0, -9.81)
            c.setTimeStep(float(dt))
        else:
            self.robot = c.loadURDF(str(path), useFixedBase=True)
        self.arm_joints: list[int] = []
        self.finger_joints: list[int] = []
        for j in range(c.getNumJoints(self.robot)):
            info = c.getJointInfo(self.robot, j)
            if info[2] == pb.JOINT_REVOLUTE:
                self.arm_joints.append(j)
            elif info[2] == pb.JOINT_PRISMATIC:
                self.finger_joints.append(j)
        if len(self.arm_joints) != 7:
            raise ConfigError(f"robot URDF {path} has {len(self.arm_joints)} revolute joints; the Panda scene needs 7")
        for j in self.finger_joints:
            c.resetJointState(self.robot, j, float(finger_opening))
        if self.dynamics:
            for j in range(-1, c.getNumJoints(self.robot)):  # no hidden damping: the model is the URDF's
                c.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0)
            c.setJointMotorControlArray(self.robot, self.arm_joints, pb.VELOCITY_CONTROL, forces=[0.0] * 7)
            c.setJointMotorControlArray(self.robot, self.finger_joints, pb.POSITION_CONTROL,
                                        targetPositions=[float(finger_opening)] * len(self.finger_joints),
                                        forces=[20.0] * len(self.finger_joints))
        self.objects = list(objects)
        self.bodies: dict[str, int] = {}
        self.links: dict[str, int] = {}  # body name -> link index in its multibody (-1: the base)
        self.articulations = list(articulations) if self.dynamics else []
        self.joint_of: dict[str, Any] = {}  # articulation name -> (multibody id, joint index 0)
        self.T_base_object = np.asarray(T_base_object, dtype=np.float64)
        jointed = {a.fixed for a in self.articulations} | {a.moving for a in self.articulations}
        for o in self.objects:
            if o.name not in jointed:
                self.bodies[o.name] = self._create(o)
                self.links[o.name] = -1
        for a in self.articulations:
            self._create_articulation(a)
        self.place_objects(self.T_base_object)

    def _create_articulation(self, art: Any) -> None:
        import tempfile

        from rmpcli.sim.articulated import drawer_urdf

        by_name = {o.name: o for o in self.objects}
        text = drawer_urdf(art, by_name[art.fixed], by_name[art.moving], _COLORS)
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
            fh.write(text)
        try:
            body = int(self.client.loadURDF(fh.name, useFixedBase=True, flags=self._pb.URDF_USE_INERTIA_FROM_FILE))
        finally:
            os.unlink(fh.name)
        c = self.client
        for j in range(-1, c.getNumJoints(body)):
            c.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0)
        # Coulomb friction at the joint: a velocity motor held at 0 that gives at most `friction` N
        c.setJointMotorControl2(body, 0, self._pb.VELOCITY_CONTROL, targetVelocity=0.0, force=float(art.friction))
        self.bodies[art.fixed] = self.bodies[art.moving] = body
        self.links[art.fixed], self.links[art.moving] = -1, 0
        self.joint_of[art.name] = (body, 0)

    def joint_position(self, articulation: str) -> tuple[float, float]:
        """(opening m, opening rate m/s) of an articulation's joint."""
        body, j = self.joint_of[articulation]
        pos, vel = self.client.getJointState(body, j)[:2]
        return float(pos), float(vel)

    def set_joint_position(self, articulation: str, opening: float) -> None:
        body, j = self.joint_of[articulation]
        self.client.resetJointState(body, j, float(opening), 0.0)

    def apply_joint_damping(self) -> None:
        """The articulations' viscous damping for the next step: -damping · rate at each joint."""
        for a in self.articulations:
            body, j = self.joint_of[a.name]
            rate = self.client.getJointState(body, j)[1]
            self.client.setJointMotorControl2(body, j, self._pb.TORQUE_CONTROL, force=-float(a.damping) * rate)

    def _create(self, o: SceneObject) -> int:
        pb, c = self._pb, self.client
        if o.shape == "box":
            col = c.createCollisionShape(pb.GEOM_BOX, halfExtents=list(o.dims["half_extents"]))
            vis = c.createVisualShape(pb.GEOM_BOX, halfExtents=list(o.dims["half_extents"]), rgbaColor=_COLORS[o.role])
        elif o.shape == "sphere":
            col = c.createCollisionShape(pb.GEOM_SPHERE, radius=o.dims["radius"])
            vis = c.createVisualShape(pb.GEOM_SPHERE, radius=o.dims["radius"], rgbaColor=_COLORS[o.role])
        else:
            geom = pb.GEOM_CYLINDER if o.shape == "cylinder" else pb.GEOM_CAPSULE
            col = c.createCollisionShape(geom, radius=o.dims["radius"], height=o.dims["length"])
            vis = c.createVisualShape(geom, radius=o.dims["radius"], length=o.dims["length"],
                                      rgbaColor=_COLORS[o.role])
        return int(c.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis))

    def place_objects(self, T_base_object: np.ndarray) -> None:
        """Move every ``frame: object`` body with the object frame ``T_base_object`` (4, 4)."""
        self.T_base_object = np.asarray(T_base_object, dtype=np.float64)
        for o in self.objects:
            if self.links.get(o.name, -1) != -1:  # a jointed link moves with its base
                continue
            T = self.T_base_object @ o.T_local if o.frame == "object" else o.T_local
            self.client.resetBasePositionAndOrientation(self.bodies[o.name], T[:3, 3].tolist(), _quat_xyzw(T[:3, :3]))

    def pose(self, name: str) -> np.ndarray:
        """(4, 4) world pose of object ``name`` (base frame, m)."""
        link = self.links.get(name, -1)
        if link == -1:
            pos, quat = self.client.getBasePositionAndOrientation(self.bodies[name])
        else:
            pos, quat = self.client.getLinkState(self.bodies[name], link)[4:6]
        T = np.eye(4)
        T[:3, :3] = np.asarray(self.client.getMatrixFromQuaternion(quat)).reshape(3, 3)
        T[:3, 3] = pos
        return T

    def set_q(self, q: np.ndarray) -> None:
        """Set the 7 arm joints (rad) kinematically."""
        for j, v in zip(self.arm_joints, q, strict=True):
            self.client.resetJointState(self.robot, j, float(v))

    def link_positions(self) -> list[np.ndarray]:
        """World positions (3,) m of every link frame of the robot at its current joint state."""
        c = self.client
        return [np.asarray(c.getLinkState(self.robot, j)[4]) for j in range(c.getNumJoints(self.robot))]

    def distance(self, name: str, max_distance: float) -> float:
        """Smallest distance (m) between the robot and object ``name`` (negative: penetration),
        or ``max_distance`` when nothing is closer: ``getClosestPoints`` between the robot's collision
        meshes and the object. The rollouts count a contact where it is ≤ ``contact_distance`` (m) and
        record a clearance capped at ``max_clearance`` (m; reported as that cap when nothing is closer)."""
        link = self.links.get(name, -1)
        if self.bodies[name] in self.joint_of_bodies():  # one link of a jointed body
            pts = self.client.getClosestPoints(self.robot, self.bodies[name], float(max_distance), linkIndexB=link)
        else:
            pts = self.client.getClosestPoints(self.robot, self.bodies[name], float(max_distance))
        return min((p[8] for p in pts), default=float(max_distance))

    def joint_of_bodies(self) -> set[int]:
        return {b for b, _ in self.joint_of.values()}

    def body_name(self, body: int, link: int) -> str | None:
        """The scene name of (multibody id, link index), None for the robot or an unknown body."""
        for name, b in self.bodies.items():
            if b == body and (b not in self.joint_of_bodies() or self.links[name] == link):
                return name
        return None

    def close(self) -> None:
        try:
            self.client.disconnect()
        except Exception:  # already gone (a GUI window closed by the user)
            pass

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def scene_urdf(robot_cfg: Any) -> str | None:
    """The URDF path the scene loads for a robot config (None = pybullet_data's Panda)."""
    urdf = robot_cfg.get("urdf") if isinstance(robot_cfg, Mapping) else getattr(robot_cfg, "urdf", None)
    return None if urdf is None else str(Path(str(urdf)).expanduser())
