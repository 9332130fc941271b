"""Whole-robot rollouts of a compiled policy: batched kinematic integration + PyBullet scenes.

The policy's joint accelerations q̈ (rad/s²) are integrated with semi-implicit Euler at ``dt``
(s, default 1 ms = 1 kHz) for all R rollouts at once in torch, and applied kinematically to
each rollout's own PyBullet world (the URDF's inertias are placeholders, so no dynamics is
simulated). Two rates, as on the real robot:

- the **learned** leaves are evaluated every ``learned_every`` steps (default 20 = 50 Hz) and
  their pulled-back root RMP (f (R, 7), M (R, 7, 7)) is held in between (zero-order hold);
- the **hand-designed** leaves (joint limits, damping, collision avoidance, ...) every
  ``hand_every`` steps (default 1 = 1 kHz).

Every ``check_every`` steps each active rollout's scene is set to its q and queried: contact
with a ``fixture``/``obstacle`` body stops the rollout (``collision``); clearances to the
obstacles are recorded. Guards (every step): non-finite state -> ``diverged``; a joint beyond
its position limit -> ``limit``; a joint velocity above its limit -> ``velocity``. Convergence
(every check): every learned control point within ``stop_tolerance`` (m) of its goal and
‖q̇‖∞ < ``stop_speed`` (rad/s) -> ``converged``. Otherwise the rollout runs to its horizon
(``timeout``). A stopped rollout is frozen; its recorded samples after the stop are NaN.

Events (per rollout, at ``at`` s after its start): ``move_object`` (the object frame — and the
learned leaves' goals with it — is moved by a rigid transform) and ``add_obstacle`` (an
obstacle body appears and its collision leaves switch on).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from rmpcli.rmp.core import resolve

STOP_REASONS = ("converged", "timeout", "collision", "limit", "velocity", "diverged")


@dataclass
class Event:
    """``kind`` move_object | add_obstacle; ``at`` (R,) s per rollout; ``T`` (4, 4) or (R, 4, 4)
    base-frame transform applied to the object frame (move_object: T_new = T · T_old); ``obstacle``
    the obstacle's name (add_obstacle)."""

    kind: str
    at: np.ndarray
    T: np.ndarray | None = None
    obstacle: str | None = None


@dataclass
class RobotRollout:
    """Recorded every ``record_every`` steps (S samples, NaN after a rollout's stop).

    t (S,) s; q, qd (R, S, 7) rad, rad/s; points (R, S, C, 3) m, control points in the object
    frame current at that time; energy (R, S); clearance (R, S, O) m per obstacle (NaN where not
    checked); object_pose (R, 4, 4) final; stop_reason (R,); stop_time (R,) s; min_margin (R,)
    rad, the smallest distance to a joint limit over every integrated step (negative: violated);
    max_speed_ratio (R,) the largest |q̇_j| / limit_j over every step; contacts: list of
    (rollout, time s, body, distance m) for every checked contact, targets included.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    points: np.ndarray
    energy: np.ndarray
    clearance: np.ndarray
    object_pose: np.ndarray
    stop_reason: list[str]
    stop_time: np.ndarray
    min_margin: np.ndarray
    max_speed_ratio: np.ndarray
    contacts: list[tuple[int, float, str, float]] = field(default_factory=list)


class _Dynamics:
    """Root RMPs of leaf subsets from the torch tree, or from a FastPolicy (numpy) when given."""

    def __init__(self, policy, fast=None) -> None:
        self.policy, self.fast = policy, fast

    def set_object_pose(self, poses: np.ndarray) -> None:
        self.policy.set_object_pose(poses)
        if self.fast is not None:
            self.fast.set_object_pose(poses)

    def root_rmp(self, q: torch.Tensor, qd: torch.Tensor, leaves: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        if self.fast is None:
            return self.policy.tree.root_rmp(q, qd, include=leaves)
        f, M = self.fast.root_rmp(q.numpy(), qd.numpy(), leaves)
        return torch.from_numpy(np.asarray(f, dtype=np.float64)), torch.from_numpy(np.asarray(M, dtype=np.float64))


def rollout_robot(
    policy,
    q0: np.ndarray,
    poses: np.ndarray,
    horizon: np.ndarray,
    *,
    dt: float = 1e-3,
    learned_every: int = 20,
    hand_every: int = 1,
    check_every: int = 10,
    record_every: int = 20,
    scenes: Sequence | None = None,
    obstacle_names: Sequence[str] = (),
    events: Sequence[Event] = (),
    point_leaves: dict[str, int] | None = None,
    goal_shift: dict[str, np.ndarray] | None = None,
    stop_points: Sequence[str] | None = None,
    stop_tolerance: float = 0.005,
    stop_speed: float = 0.01,
    contact_distance: float = 0.0,
    max_clearance: float = 0.5,
    progress: Callable[[int], None] | None = None,
    fast=None,
) -> RobotRollout:
    """Roll out ``policy`` (rmpcli.policy.Policy) from rest at ``q0`` (R, 7) rad.

    ``poses`` (R, 4, 4) each rollout's T_base_object; ``horizon`` (R,) s. ``point_leaves``:
    recorded control points {name: index in the model's points}; ``goal_shift`` {name: (3,) m}
    the goal of each in object coordinates (the learned leaves' goals); ``stop_points``: the
    names whose distance decides convergence (default all: give the learned ones). Obstacles named in an
    ``add_obstacle`` event are absent (no leaf, no body check) until it fires. ``fast``: a
    :class:`rmpcli.rmp.fast.FastPolicy` of the same policy evaluates the leaves (numpy, equal
    to the torch tree to rounding); the torch tree still gives the recorded energy.
    """
    model, tree = policy.model, policy.tree
    dtype = model.dtype
    R = q0.shape[0]
    poses = np.array(poses, dtype=np.float64, copy=True)
    point_leaves = dict(point_leaves or {})
    goal_shift = {k: np.asarray(v, dtype=np.float64) for k, v in (goal_shift or {}).items()}
    names = list(point_leaves)
    idx_pts = [point_leaves[n] for n in names]
    stop_cols = [names.index(n) for n in (names if stop_points is None else stop_points)]
    shifts = np.stack([goal_shift.get(n, np.zeros(3)) for n in names]) if names else np.zeros((0, 3))

    learned = [n for n in tree.leaf_names if type(tree.leaf(n)).__name__ == "LearnedAdapter"]
    hand_all = [n for n in tree.leaf_names if n not in learned]
    pending = {e.obstacle for e in events if e.kind == "add_obstacle"}

    def hand_leaves(active_obstacles: set[str]) -> list[str]:
        out = []
        for n in hand_all:
            obst = policy.spec["leaves"].get(n, {}).get("obstacle")
            if obst is not None and obst in pending and obst not in active_obstacles:
                continue
            out.append(n)
        return out

    n_steps = int(np.ceil(float(np.max(horizon)) / dt))
    n_rec = n_steps // record_every + 1
    q = torch.as_tensor(q0, dtype=dtype).clone()
    qd = torch.zeros_like(q)
    lower, upper, vmax = model.lower, model.upper, model.velocity_limit
    alive = np.ones(R, dtype=bool)
    reasons = ["timeout"] * R
    stop_time = np.asarray(horizon, dtype=np.float64).copy()
    n_obs = len(obstacle_names)
    rec_q = np.full((R, n_rec, 7), np.nan)
    rec_qd = np.full((R, n_rec, 7), np.nan)
    rec_pts = np.full((R, n_rec, len(names), 3), np.nan)
    rec_e = np.full((R, n_rec), np.nan)
    rec_clear = np.full((R, n_rec, n_obs), np.nan)
    last_clear = np.full((R, n_obs), np.nan)
    contacts: list[tuple[int, float, str, float]] = []
    min_margin = torch.minimum(q - lower, upper - q).amin(1).numpy().copy()
    max_ratio = np.zeros(R)
    fired = [np.zeros(R, dtype=bool) for _ in events]
    active_obst: list[set[str]] = [set() for _ in range(R)]
    dyn = _Dynamics(policy, fast)
    dyn.set_object_pose(poses)

    def points_object_frame(qn: torch.Tensor) -> np.ndarray:
        with torch.no_grad():
            x, _, _ = model.forward(qn)
        x = x.numpy()[:, idx_pts]  # (R, C, 3) base frame
        rot, trans = poses[:, :3, :3], poses[:, :3, 3]
        return np.einsum("rji,rcj->rci", rot, x - trans[:, None]) - shifts[None]

    fl = torch.zeros(R, 7, dtype=dtype)
    ml = torch.zeros(R, 7, 7, dtype=dtype)
    fh = torch.zeros(R, 7, dtype=dtype)
    mh = torch.zeros(R, 7, 7, dtype=dtype)
    hand_sets: dict[frozenset, list[str]] = {}
    with torch.no_grad():
        for k in range(n_steps + 1):
            t = k * dt
            # -- events ----------------------------------------------------------------------
            moved = False
            for ei, ev in enumerate(events):
                due = alive & ~fired[ei] & (t >= ev.at - 1e-12)
                if not due.any():
                    continue
                fired[ei] |= due
                for r in np.flatnonzero(due):
                    if ev.kind == "move_object" and ev.T is not None:
                        poses[r] = (ev.T[r] if ev.T.ndim == 3 else ev.T) @ poses[r]
                        if scenes is not None:
                            scenes[int(r)].place_objects(poses[r])
                        moved = True
                    else:
                        active_obst[r].add(str(ev.obstacle))
            if moved:
                dyn.set_object_pose(poses)
            # -- record / check --------------------------------------------------------------
            qn = q.numpy()
            checking = k % check_every == 0
            recording = k % record_every == 0
            if checking or recording:
                pts = points_object_frame(q) if names else np.zeros((R, 0, 3))
            if checking:
                speed = np.abs(qd.numpy()).max(1)
                for r in np.flatnonzero(alive):
                    if scenes is not None:
                        sc = scenes[int(r)]
                        sc.set_q(qn[r])
                        for o in sc.objects:
                            if o.name in pending and o.name not in active_obst[r]:
                                continue
                            d = sc.distance(o.name, max_clearance if o.role == "obstacle" else 0.05)
                            if o.role == "obstacle":
                                last_clear[r, obstacle_names.index(o.name)] = d
                            if d <= contact_distance:
                                contacts.append((int(r), t, o.name, float(d)))
                                if o.role != "target" and alive[r]:
                                    alive[r], reasons[r], stop_time[r] = False, "collision", t
                    if alive[r] and stop_cols and np.linalg.norm(pts[r, stop_cols], axis=-1).max() < stop_tolerance \
                            and speed[r] < stop_speed:
                        alive[r], reasons[r], stop_time[r] = False, "converged", t
            if recording:
                i = k // record_every
                rows = alive | (stop_time >= t - 1e-12)  # the stopping sample itself is kept
                rec_q[rows, i] = qn[rows]
                rec_qd[rows, i] = qd.numpy()[rows]
                rec_pts[rows, i] = pts[rows]
                rec_clear[rows, i] = last_clear[rows]
                rec_e[rows, i] = tree.energy(q, qd).numpy()[rows]
            over = alive & (t >= np.asarray(horizon) - 1e-12)
            alive &= ~over
            if not alive.any() or k == n_steps:
                break
            # -- policy ----------------------------------------------------------------------
            if k % learned_every == 0 and learned:
                fl, ml = dyn.root_rmp(q, qd, learned)
            if k % hand_every == 0:
                key = frozenset().union(*active_obst) if pending else frozenset()
                inc = hand_sets.setdefault(key, hand_leaves(set(key)))
                fh, mh = dyn.root_rmp(q, qd, inc) if inc else (fh.zero_(), mh.zero_())
            qdd = resolve(fl + fh, ml + mh, tree.rcond)
            live = torch.as_tensor(alive)
            qd_new = torch.where(live[:, None], qd + dt * qdd, qd)
            q_new = torch.where(live[:, None], q + dt * qd_new, q)
            # -- guards ----------------------------------------------------------------------
            bad = ~torch.isfinite(q_new).all(1) | ~torch.isfinite(qd_new).all(1)
            lim = ((q_new < lower) | (q_new > upper)).any(1)
            vel = (qd_new.abs() > vmax).any(1)
            for r in np.flatnonzero(alive):
                why = "diverged" if bad[r] else "limit" if lim[r] else "velocity" if vel[r] else None
                if why:
                    alive[r], reasons[r], stop_time[r] = False, why, t + dt
            keep = torch.as_tensor(alive)[:, None] | lim[:, None] | vel[:, None]
            keep &= ~bad[:, None]  # a limit/velocity stop keeps its offending state; NaN never
            q = torch.where(keep, q_new, q)
            qd = torch.where(keep, qd_new, qd)
            ok = torch.isfinite(q).all(1)
            np.minimum(min_margin, torch.where(ok, torch.minimum(q - lower, upper - q).amin(1), torch.inf).numpy(),
                       out=min_margin)
            np.maximum(max_ratio, torch.nan_to_num((qd.abs() / vmax).amax(1), nan=0.0).numpy(), out=max_ratio)
            if progress is not None:
                progress(1)
    return RobotRollout(t=np.arange(n_rec) * record_every * dt, q=rec_q, qd=rec_qd, points=rec_pts, energy=rec_e,
                        clearance=rec_clear, object_pose=poses, stop_reason=reasons, stop_time=stop_time,
                        min_margin=min_margin, max_speed_ratio=max_ratio, contacts=contacts)
