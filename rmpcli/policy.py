"""The compiled whole-robot policy: ``rmp build-tree`` validates the tree spec (:mod:`rmpcli.tree_spec`) against
the robot and the run's learned artifacts and writes one self-contained ``policy.h5``; :func:`load_policy`
rebuilds the :class:`Policy` from it alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rmpcli.engine.registry import leaf_params, pack_obstacle
from rmpcli.errors import ArtifactError, ConfigError
from rmpcli.tree_spec import validate_tree_spec

if TYPE_CHECKING:
    from rmpcli.engine.program import Program, ProgramBuilder
    from rmpcli.robots.panda import PandaModel


@dataclass
class LearnedParts:
    """Arrays of one learned leaf (as stored in policy.h5 under learned/<leaf>)."""

    centers: np.ndarray  # (T, 3) m, subtask frame
    biases: np.ndarray  # (T,) m
    tilt: np.ndarray  # (3,)
    sigma: float  # m
    eta: float  # 1/m
    metric_arch: dict
    metric_arrays: dict | None
    gain: float  # m/s²
    damping: float  # 1/s
    goal_shift: np.ndarray  # (3,) m, object frame
    #: the leaf's residual warp (rmpcli.engine.warp): {centers (K, 3) m, weights (K, 3) m, length () m}, or None
    warp: dict | None = None


def _as_rows(x: Any, n: int, what: str) -> tuple[np.ndarray, bool, Any]:
    """(B, n) contiguous float64 of ``x`` ((n,) or (B, n), numpy/torch/list), whether it was 1-D,
    and the torch dtype (None for non-torch input)."""
    tdt = None
    if type(x).__module__.startswith("torch"):
        tdt = x.dtype
        x = x.detach().cpu().numpy()
    a = np.asarray(x)
    if a.ndim == 1 and a.shape[0] == n:
        return np.ascontiguousarray(a.reshape(1, n), dtype=np.float64), True, tdt
    if a.ndim == 2 and a.shape[1] == n:
        return np.ascontiguousarray(a, dtype=np.float64), False, tdt
    raise ValueError(f"{what} must have shape ({n},) or (B, {n}), got {a.shape}")


class Policy:
    """(q, q̇, object pose) -> q̈ for the Panda. Built by :func:`build_policy` / :func:`load_policy`.

    ``policy(q, qd, object_pose=None)``: ``q`` (7,) or (B, 7) rad, ``qd`` the same shape rad/s,
    numpy, torch or lists; returns q̈ rad/s² of that shape, as a numpy array (torch tensor for
    torch input), in the input's float dtype (float32 in, float32 out; the arithmetic is float64).
    ``object_pose``: T_base_object (4, 4), or (B, 4, 4) one per row; it stays in effect for later
    calls (as :meth:`set_object_pose`). One call evaluates the whole tree in one compiled kernel of
    :mod:`rmpcli.engine` (float64 inside) on the calling thread (no thread pool, no BLAS threads).

    Frames and units: joint space q (B, 7) rad, q̇ rad/s, q̈ rad/s²; the robot base frame
    ``panda_link0`` (m); an object pose is T_base_object (4, 4) or (B, 4, 4) (the object frame
    in the base frame). A learned leaf lives in its control point's subtask space: the object
    frame shifted by the mean demonstrated end point (``goal_shift``, m), so moving the object
    moves every learned leaf's goal.

    Also :meth:`root_rmp` (f (B, 7), M (B, 7, 7) of a subset of leaves), :meth:`energy` (the
    tree's Lyapunov function (B,)), ``leaf_names``, ``learned_leaves``, ``model`` (the
    :class:`~rmpcli.robots.panda.PandaModel`), ``robot`` (the arm it was built for: panda or fr3),
    ``spec`` (the validated tree spec).
    """

    def __init__(self, model: PandaModel, program: Program, default_pose: np.ndarray, spec: dict) -> None:
        self.model = model
        self.robot: str = model.name  # robot.name it was built for (panda, fr3): its limits are in the tree
        self.program = program
        self.spec = spec
        self.rcond = program.rcond
        self.n_joints = program.chain.n_joints
        self.leaf_names: list[str] = list(program.names)
        self.learned_leaves: list[str] = [n for n, k in zip(program.names, program.kinds, strict=True)
                                          if k == "learned"]
        self.default_pose = np.asarray(default_pose, dtype=np.float64)
        self._all = program.mask()
        self._masks: dict[tuple, np.ndarray] = {}
        self.set_object_pose(self.default_pose)

    def leaf_kind(self, name: str) -> str:
        return self.program.kinds[self.program.leaf_index[name]]

    def set_object_pose(self, T_base_object: Any) -> None:
        """Move the object: ``T_base_object`` (4, 4) or (B, 4, 4) (m); every learned leaf and
        object-frame goal follows. ValueError (naming the row) for a pose that is not a finite
        rigid transform (‖RᵀR − I‖ > 1e-6, det R < 0, last row not [0, 0, 0, 1])."""
        from rmpcli.engine.guards import check_poses

        if type(T_base_object).__module__.startswith("torch"):
            T_base_object = T_base_object.detach().cpu().numpy()
        T = np.asarray(T_base_object, dtype=np.float64)
        if T.shape[-2:] != (4, 4) or T.ndim not in (2, 3):
            raise ValueError(f"object_pose must be (4, 4) or (B, 4, 4), got {T.shape}")
        T = np.ascontiguousarray(T.reshape(-1, 4, 4))
        code, r = check_poses(T, 1e-6)
        if code:
            where = f"object_pose[{r}]" if T.shape[0] > 1 or np.ndim(T_base_object) == 3 else "object_pose"
            why = ("holds NaN or inf", "has a last row other than [0, 0, 0, 1]",
                   "is not a rigid transform (R is not a rotation: |RᵀR − I| > 1e-6 or det R < 0)")[code - 1]
            raise ValueError(f"{where} {why}")
        self._place(T)

    def _place(self, T: np.ndarray) -> None:
        """Set the pose (Bp, 4, 4) unchecked: the simulators' own poses (from a checked policy.h5 and the
        config's events), whose guards then see what the numbers do."""
        T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
        self._R = np.ascontiguousarray(T[:, :3, :3])
        self._t = np.ascontiguousarray(T[:, :3, 3])

    @property
    def object_pose(self) -> np.ndarray:
        """The current T_base_object, (Bp, 4, 4)."""
        T = np.zeros((self._R.shape[0], 4, 4))
        T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = self._R, self._t, 1.0
        return T

    def _mask(self, leaves: Sequence[str] | None) -> np.ndarray:
        if leaves is None:
            return self._all
        key = tuple(leaves)
        m = self._masks.get(key)
        if m is None:
            m = self._masks[key] = self.program.mask(key)
        return m

    #: rad: ``policy(q, qd)`` refuses q further than this outside the joint limits (a reading that is wrong)
    limit_margin = 0.1

    def _check_states(self, Q: np.ndarray, QD: np.ndarray, one: bool) -> None:
        """ValueError naming the argument, row and joint of a NaN/inf or an out-of-limits q, before
        any arithmetic (one compiled pass: :mod:`rmpcli.engine.guards`)."""
        from rmpcli.engine.guards import check_states

        code, r, j = check_states(Q, QD, self.model.lower, self.model.upper, self.limit_margin)
        if not code:
            return
        at = f"[{j}]" if one else f"[{r}, {j}]"
        if code == 1:
            raise ValueError(f"q{at} = {Q[r, j]} is not finite (joint {j + 1}, rad)")
        if code == 2:
            raise ValueError(f"qd{at} = {QD[r, j]} is not finite (joint {j + 1}, rad/s)")
        lo, hi = self.model.lower[j], self.model.upper[j]
        raise ValueError(f"q{at} = {Q[r, j]:.4f} rad is outside joint {j + 1}'s limits [{lo:.4f}, {hi:.4f}] by more "
                         f"than {self.limit_margin} rad (robot={self.robot})")

    def _check_rows(self, b: int) -> None:
        if self._R.shape[0] not in (1, b):
            raise ValueError(f"the object pose has {self._R.shape[0]} rows for a batch of {b}; give one pose "
                             "or one per row")

    def __call__(self, q: Any, qd: Any, object_pose: Any = None, leaves: Sequence[str] | None = None) -> Any:
        """q̈ rad/s² for q, q̇ (see the class doc). ValueError, before any arithmetic, for NaN or
        inf in q or q̇, q more than :attr:`limit_margin` outside the joint limits, or an object pose
        that is not a rigid transform; and for a q̈ that is not finite. A (4, 4) ``object_pose`` stays
        in effect for later calls; a (B, 4, 4) one (a pose per row) holds for this call only."""
        kept = None
        if object_pose is not None:
            if np.ndim(object_pose) == 3:  # one pose per row: for this call only
                kept = (self._R, self._t)
            self.set_object_pose(object_pose)
        try:
            return self._qdd(q, qd, leaves)
        finally:
            if kept is not None:
                self._R, self._t = kept

    def _qdd(self, q: Any, qd: Any, leaves: Sequence[str] | None) -> Any:
        from rmpcli.engine.guards import first_not_finite
        from rmpcli.engine.tree import qdd_batch

        Q, QD, one, tdt = self._states(q, qd)
        out = np.empty_like(Q)
        qdd_batch(Q, QD, self._R, self._t, self._mask(leaves), self.program.arrays, self.rcond, out)
        r, j = first_not_finite(out)
        if r >= 0:
            raise ValueError(f"the policy's q̈ is not finite at {'' if one else f'row {r}, '}joint {j + 1} (finite "
                             "inputs): a damaged policy.h5 or a bug; nothing was returned")
        res = out[0] if one else out
        if tdt is not None:
            import torch

            return torch.from_numpy(res).to(tdt)
        in_dt = getattr(q, "dtype", None)
        return res.astype(in_dt, copy=False) if in_dt in (np.float32, np.float16) else res

    evaluate = __call__

    def root_rmp(self, q: Any, qd: Any, leaves: Sequence[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Root natural RMP of ``leaves`` (default all): f (B, 7), M (B, 7, 7), float64 numpy."""
        from rmpcli.engine.tree import root_batch

        Q, QD, _, _ = self._states(q, qd)
        return root_batch(Q, QD, self._R, self._t, self._mask(leaves), self.program.arrays)

    def resolve(self, f: Any, M: Any) -> np.ndarray:
        """q̈ = M^† f per row for root RMPs f (B, 7), M (B, 7, 7) (e.g. sums of :meth:`root_rmp` of
        leaf subsets evaluated at different rates), float64 numpy (B, 7)."""
        from rmpcli.engine.linalg import resolve

        return resolve(np.asarray(f).reshape(-1, self.n_joints), np.asarray(M).reshape(-1, self.n_joints,
                                                                                      self.n_joints), self.rcond)

    def energy(self, q: Any, qd: Any, leaves: Sequence[str] | None = None) -> np.ndarray | float:
        """Σ_leaves (½ ẏᵀGẏ + Φ(y)): the tree's Lyapunov function, (B,) float64 for a batch, a
        float for one state (q (7,))."""
        from rmpcli.engine.tree import energy_batch

        Q, QD, one, _ = self._states(q, qd)
        e = energy_batch(Q, QD, self._R, self._t, self._mask(leaves), self.program.arrays)
        return float(e[0]) if one else e

    def _energy(self, Q: np.ndarray, QD: np.ndarray) -> np.ndarray:
        """The energy (B,) of (B, 7) rows, unchecked: the simulators' recording, whose own guards
        see diverged or out-of-limit states."""
        from rmpcli.engine.tree import energy_batch

        Q, QD = np.asarray(Q, dtype=np.float64).reshape(-1, self.n_joints), np.asarray(QD, dtype=np.float64)
        return energy_batch(np.ascontiguousarray(Q), np.ascontiguousarray(QD.reshape(Q.shape)), self._R, self._t,
                            self._all, self.program.arrays)

    def _states(self, q: Any, qd: Any) -> tuple[np.ndarray, np.ndarray, bool, Any]:
        """q, q̇ as checked (B, 7) float64 rows (the checks of :meth:`__call__`), whether one state,
        and the torch dtype of a tensor input (None otherwise)."""
        Q, one, tdt = _as_rows(q, self.n_joints, "q")
        QD, _, _ = _as_rows(qd, self.n_joints, "qd")
        if QD.shape != Q.shape:
            raise ValueError(f"qd must have the shape of q {Q.shape}, got {QD.shape}")
        self._check_rows(Q.shape[0])
        self._check_states(Q, QD, one)
        return Q, QD, one, tdt


def build_policy(spec: dict, model: PandaModel, learned: dict[str, LearnedParts], default_pose: np.ndarray) -> Policy:
    """Compile a validated spec into a :class:`Policy` on ``model`` (a PandaModel).

    ``spec`` has passed :func:`validate_tree_spec` (every field checked by the registry)."""
    from rmpcli.engine.tree import ProgramBuilder

    builder = ProgramBuilder(model.chain)
    for name, leaf in spec["leaves"].items():
        params = leaf_params(leaf["type"], leaf)  # validate_tree_spec has checked them
        _add_leaf(builder, name, leaf, params, spec, model, learned)
    return Policy(model, builder.build(), default_pose, spec)


def _add_leaf(builder: ProgramBuilder, name: str, leaf: dict, params: dict, spec: dict, model: PandaModel,
              learned: dict[str, LearnedParts]) -> None:
    """Pack one leaf of a validated spec (see build_policy)."""
    from rmpcli.engine.metric import MetricPack

    names = model.point_names
    kind = leaf["type"]
    if kind == "learned":
        parts = learned[name]
        metric = None if parts.metric_arrays is None else MetricPack.from_arrays(parts.metric_arch,
                                                                                 parts.metric_arrays)
        # the spec's damping γ_d is the one knob: the gain follows it so that the terminal speed
        # gain/γ_d stays the fitted one (parts.gain / parts.damping)
        damping = params["damping"]
        gain = parts.gain * damping / parts.damping if parts.damping > 0 else parts.gain
        builder.add_learned(name, names.index(leaf["subtask"]), parts.centers, parts.biases, parts.tilt, parts.sigma,
                            parts.eta, metric, gain, damping, parts.goal_shift,
                            None if parts.warp is None else (parts.warp["centers"], parts.warp["weights"],
                                                             float(parts.warp["length"])))
    elif kind == "goal_attractor":
        builder.add_goal(name, names.index(leaf["point"]), params, leaf["goal"], leaf["frame"] == "object")
    elif kind == "joint_limit":
        builder.add_joint_limit(name, model.lower, model.upper, params)
    elif kind == "damping":
        builder.add_damping(name, params)
    elif kind == "velocity_cap":
        builder.add_velocity_cap(name, model.velocity_limit, params)
    elif kind == "posture":
        if isinstance(leaf["target"], str):
            raise ConfigError(f"tree.leaves.{name}.target={leaf['target']!r}: build-tree turns it into joint angles "
                              "from the run's demonstrations; give 7 angles (rad) to build a policy without them")
        builder.add_posture(name, leaf["target"], params)
    elif kind == "collision":
        obstacle = spec["obstacles"][leaf["obstacle"]]
        shape, prm = pack_obstacle(obstacle)  # checked by validate_tree_spec
        n_cp = model.n_control_points
        radii = model.sphere_radii.tolist()  # one leaf, all collision spheres
        builder.add_collision(name, shape, np.asarray(prm, dtype=np.float64), [n_cp + i for i in range(len(radii))],
                              radii, params, in_object_frame=obstacle.get("frame", "base") == "object")
    else:  # validate_tree_spec admits only registered types
        raise ConfigError(f"tree.leaves.{name}.type={kind!r} has no builder")


def load_policy(path: str | Path) -> Policy:
    """Rebuild the policy from a ``policy.h5`` written by ``rmp build-tree`` (needs no other file).

    The returned :class:`Policy` is called as ``policy(q, qd, object_pose=None)`` (see its doc)."""
    from rmpcli.io import non_finite_path, read_artifact
    from rmpcli.robots.panda import PandaModel

    art = read_artifact(Path(path), "policy")  # layout checked (rmpcli.io.kinds)
    bad = non_finite_path(art.data)
    if bad is not None:
        raise ArtifactError(f"{path}: data/{bad} holds NaN or inf; a policy's numbers must be finite (a damaged or "
                            "crafted file): rebuild it with rmp build-tree")
    try:
        model = PandaModel.from_config(art.attrs["robot"], urdf_text=str(art.data["urdf"]))
        learned = {}
        for name, meta in art.attrs["learned"].items():
            arr = art.data["learned"][name]
            learned[name] = LearnedParts(
                centers=arr["centers"], biases=arr["biases"], tilt=arr["tilt"], sigma=meta["sigma"], eta=meta["eta"],
                metric_arch=meta["metric_arch"], metric_arrays=arr.get("metric"), gain=meta["gain"],
                damping=meta["damping"], goal_shift=arr["goal_shift"], warp=arr.get("warp"))
        spec, pose = art.attrs["spec"], art.data["default_object_pose"]
    except KeyError as exc:  # only the reading of the stored fields: a KeyError in the build is a bug, not bad input
        raise ArtifactError(f"{path}: policy artifact is missing {exc}; rebuild it with rmp build-tree") from None
    try:  # the stored spec is input too: a hand-edited or foreign file gets the tree's checks
        validate_tree_spec(spec, control_points=model.point_names[: model.n_control_points], n_spheres=model.n_spheres,
                           subtasks=None, where=f"{path}: spec")
    except ConfigError as exc:
        raise ArtifactError(f"{exc}; rebuild it with rmp build-tree") from None
    return build_policy(spec, model, learned, pose)
