"""Whole-robot rollouts of a compiled policy (:func:`rollout_robot`): batched kinematic integration at the paper's
two rates, with optional PyBullet scenes and scripted events (method: :class:`_KinematicRun`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

STOP_REASONS = ("settled", "timeout", "collision", "limit", "velocity", "diverged")


@dataclass
class Event:
    """``kind`` move_object | add_obstacle; ``at`` (R,) s per rollout; ``T`` (4, 4) or (R, 4, 4)
    base-frame transform applied to the object frame (move_object: T_new = T · T_old); ``obstacle``
    the obstacle's name (add_obstacle)."""

    kind: str
    at: np.ndarray
    T: np.ndarray | None = None
    obstacle: str | None = None


@dataclass(frozen=True)
class RolloutSettings:
    """What both integrators take (:func:`rollout_robot`, kinematic; and
    :func:`rmpcli.sim.dynamics.rollout_dynamics`, torque-controlled): the rates, the checks, the
    events, the recorded points with their goals, and the stop rule.

    ``dt`` s, the integration step; ``learned_every`` / ``hand_every`` / ``check_every`` /
    ``record_every`` steps between evaluations of the learned leaves (20 at 1 ms = 50 Hz), of the
    hand-designed leaves, between PyBullet checks and between recorded samples. ``obstacle_names``
    the obstacles whose clearance is recorded (m); ``events`` scripted :class:`Event` s.
    ``point_leaves`` {control point: index in the model's points} recorded, ``goal_shift``
    {name: (3,) m} the goal of each in object coordinates (the learned leaves' goals),
    ``stop_points`` the names whose distance decides convergence (None: all of them): a rollout
    converges once each is within ``stop_tolerance`` m of its goal and the joints move slower than
    ``stop_speed`` rad/s. ``contact_distance`` m: a body closer than this is a contact;
    ``max_clearance`` m: distances are capped there.
    """

    dt: float = 1e-3
    learned_every: int = 20
    hand_every: int = 1
    check_every: int = 10
    record_every: int = 20
    obstacle_names: Sequence[str] = ()
    events: Sequence[Event] = ()
    point_leaves: Mapping[str, int] = field(default_factory=dict)
    goal_shift: Mapping[str, np.ndarray] = field(default_factory=dict)
    stop_points: Sequence[str] | None = None
    stop_tolerance: float = 0.005
    stop_speed: float = 0.01
    contact_distance: float = 0.0
    max_clearance: float = 0.5

    def plan(self, policy: Any) -> tuple[list[str], list[int], list[int], np.ndarray, list[str], set[str],
                                    Callable[[set[str]], np.ndarray]]:
        """What both integrators derive from these settings and ``policy``: the recorded points'
        names, their indices in the model's points, the columns that decide convergence, their goals
        (C, 3) m in object coordinates; the learned leaves; the obstacles an ``add_obstacle`` event
        adds later (absent until then); and ``hand_mask(active)``, the program's enable mask of the
        hand-designed leaves without those of the later obstacles not yet in ``active``."""
        names = list(self.point_leaves)
        idx = [self.point_leaves[n] for n in names]
        stop_cols = [names.index(n) for n in (names if self.stop_points is None else self.stop_points)]
        shifts = np.stack([np.asarray(self.goal_shift.get(n, np.zeros(3)), dtype=np.float64) for n in names]) \
            if names else np.zeros((0, 3))
        learned = list(policy.learned_leaves)
        hand_all = [n for n in policy.leaf_names if n not in learned]
        pending = {str(e.obstacle) for e in self.events if e.kind == "add_obstacle"}
        obstacle_of = {n: policy.spec["leaves"].get(n, {}).get("obstacle") for n in hand_all}

        def hand_mask(active: set[str]) -> np.ndarray:
            return policy.program.mask([n for n in hand_all if not (obstacle_of[n] in pending
                                                                    and obstacle_of[n] not in active)])

        return names, idx, stop_cols, shifts, learned, pending, hand_mask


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


_CODES = {0: "timeout", 3: "limit", 4: "velocity", 5: "diverged"}


def _event_step(at: float, dt: float) -> int:
    """The first step k with k·dt ≥ at − 1e-12."""
    k = max(int(np.ceil((at - 1e-12) / dt)), 0)
    while k * dt < at - 1e-12:
        k += 1
    while k > 0 and (k - 1) * dt >= at - 1e-12:
        k -= 1
    return k


def rollout_robot(
    policy: Any,
    q0: np.ndarray,
    poses: np.ndarray,
    horizon: np.ndarray,
    settings: RolloutSettings = RolloutSettings(),  # noqa: B008  (frozen)
    *,
    scenes: Sequence | None = None,
    progress: Callable[[int], None] | None = None,
) -> RobotRollout:
    """Roll out ``policy`` (:class:`rmpcli.policy.Policy`) from rest at ``q0`` (R, 7) rad.

    ``poses`` (R, 4, 4) each rollout's T_base_object; ``horizon`` (R,) s; ``settings`` the rates,
    checks, events, recorded points and stop rule (:class:`RolloutSettings`); ``scenes`` one
    PyBullet :class:`rmpcli.sim.scene.Scene` per rollout (None: no collision checks). Obstacles
    named in an ``add_obstacle`` event are absent (no leaf, no body check) until it fires.
    ``progress(k)`` gets the cumulative number of integrated steps.
    """
    return _KinematicRun(policy, q0, poses, horizon, settings, scenes).run(progress)


class _KinematicRun:
    """One batch of kinematic rollouts: the state of all R rollouts, advanced between checks by the engine.

    The policy's joint accelerations q̈ (rad/s²) are integrated with semi-implicit Euler at ``dt``
    (s, default 1 ms = 1 kHz) for all R rollouts by the engine (:func:`rmpcli.engine.integrate.robot_steps`,
    one compiled loop between scene checks). Scenes (PyBullet worlds, :mod:`rmpcli.sim.scene`) are passed
    in by the caller, one per rollout, and are set kinematically to each q (no dynamics:
    :mod:`rmpcli.sim.dynamics` is the torque-controlled mode). Two rates, as on the real robot:

    - the **learned** leaves are evaluated every ``learned_every`` steps (default 20 = 50 Hz) and
      their pulled-back root RMP (f (R, 7), M (R, 7, 7)) is held in between (zero-order hold);
    - the **hand-designed** leaves (joint limits, damping, collision avoidance, ...) every
      ``hand_every`` steps (default 1 = 1 kHz).

    Every ``check_every`` steps each active rollout's scene is set to its q and queried: contact
    with a ``fixture``/``obstacle`` body stops the rollout (``collision``); clearances to the
    obstacles are recorded. Guards (every step): non-finite state -> ``diverged``; a joint beyond
    its position limit -> ``limit``; a joint velocity above its limit -> ``velocity``. Convergence
    (every check): every learned control point within ``stop_tolerance`` (m) of its goal and
    ‖q̇‖∞ < ``stop_speed`` (rad/s) -> ``settled``. Otherwise the rollout runs to its horizon
    (``timeout``). A stopped rollout is frozen; its recorded samples after the stop are NaN.

    Events (per rollout, at ``at`` s after its start): ``move_object`` (the object frame — and the
    learned leaves' goals with it — is moved by a rigid transform) and ``add_obstacle`` (an
    obstacle body appears and its collision leaves switch on for that rollout).
    """

    def __init__(self, policy: Any, q0: np.ndarray, poses: np.ndarray, horizon: np.ndarray,
                 settings: RolloutSettings, scenes: Sequence | None) -> None:
        self.policy, self.st, self.scenes = policy, settings, scenes
        model, prog = policy.model, policy.program
        R = self.R = q0.shape[0]
        self.poses = np.array(poses, dtype=np.float64, copy=True)
        dt = settings.dt
        (self.names, self.idx_pts, self.stop_cols, self.shifts, learned, self.pending,
         self.hand_mask) = settings.plan(policy)
        self.events, self.obstacle_names = settings.events, list(settings.obstacle_names)
        self.n_steps = int(np.ceil(float(np.max(horizon)) / dt))
        self.n_rec = self.n_steps // settings.record_every + 1
        self.q = np.array(q0, dtype=np.float64, copy=True)  # rad
        self.qd = np.zeros_like(self.q)  # rad/s
        self.alive = np.ones(R, dtype=bool)
        self.code = np.zeros(R, dtype=np.int64)
        self.reasons = ["timeout"] * R
        self.stop_time = np.asarray(horizon, dtype=np.float64).copy()  # s
        self.horizon = np.asarray(horizon, dtype=np.float64)  # s
        n_obs, n_rec = len(self.obstacle_names), self.n_rec
        self.rec_q = np.full((R, n_rec, 7), np.nan)
        self.rec_qd = np.full((R, n_rec, 7), np.nan)
        self.rec_pts = np.full((R, n_rec, len(self.names), 3), np.nan)  # m, object frame about each goal
        self.rec_e = np.full((R, n_rec), np.nan)
        self.rec_clear = np.full((R, n_rec, n_obs), np.nan)  # m
        self.last_clear = np.full((R, n_obs), np.nan)  # m
        self.contacts: list[tuple[int, float, str, float]] = []
        self.min_margin = np.minimum(self.q - model.lower, model.upper - self.q).min(1)  # rad
        self.max_ratio = np.zeros(R)
        self.fired = [np.zeros(R, dtype=bool) for _ in self.events]
        self.ev_steps = [np.array([_event_step(float(a), dt) for a in np.broadcast_to(ev.at, (R,))])
                         for ev in self.events]
        self.active_obst: list[set[str]] = [set() for _ in range(R)]
        self.en_learned = prog.mask(learned)
        self.en_hand = np.stack([self.hand_mask(set())] * R)
        self.boundaries = {self.n_steps}
        for ev_st in self.ev_steps:
            self.boundaries.update(int(k) for k in ev_st if k < self.n_steps)
        self.FL, self.FH = np.zeros((R, 7)), np.zeros((R, 7))
        self.ML, self.MH = np.zeros((R, 7, 7)), np.zeros((R, 7, 7))

    def points_object_frame(self, qn: np.ndarray) -> np.ndarray:
        """The recorded points (R, C, 3) m in each rollout's object frame, about each goal."""
        x = self.policy.program.chain.forward(qn)[0][:, self.idx_pts]  # (R, C, 3) base frame
        rot, trans = self.poses[:, :3, :3], self.poses[:, :3, 3]
        return np.einsum("rji,rcj->rci", rot, x - trans[:, None]) - self.shifts[None]

    def run(self, progress: Callable[[int], None] | None) -> RobotRollout:
        st, dt = self.st, self.st.dt
        self.policy._place(self.poses)
        k = 0
        while True:
            t = k * dt
            self._fire_events(k)
            checking = k % st.check_every == 0
            recording = k % st.record_every == 0
            if checking or recording:
                pts = self.points_object_frame(self.q) if self.names else np.zeros((self.R, 0, 3))
            if checking:
                self._check(t, pts)
            if recording:
                self._record(k, t, pts)
            self.alive &= ~(t >= self.horizon - 1e-12)
            if not self.alive.any() or k == self.n_steps:
                break
            k = self._integrate(k)
            if progress is not None:
                progress(k)
        return RobotRollout(t=np.arange(self.n_rec) * st.record_every * dt, q=self.rec_q, qd=self.rec_qd,
                            points=self.rec_pts, energy=self.rec_e, clearance=self.rec_clear, object_pose=self.poses,
                            stop_reason=self.reasons, stop_time=self.stop_time, min_margin=self.min_margin,
                            max_speed_ratio=self.max_ratio, contacts=self.contacts)

    def _fire_events(self, k: int) -> None:
        """The events due at step ``k`` for the live rollouts: an object moved, an obstacle switched on."""
        for ei, ev in enumerate(self.events):
            due = self.alive & ~self.fired[ei] & (self.ev_steps[ei] <= k)
            if not due.any():
                continue
            self.fired[ei] |= due
            for r in np.flatnonzero(due):
                if ev.kind == "move_object" and ev.T is not None:
                    self.poses[r] = (ev.T[r] if ev.T.ndim == 3 else ev.T) @ self.poses[r]
                    if self.scenes is not None:
                        self.scenes[int(r)].place_objects(self.poses[r])
                else:
                    self.active_obst[r].add(str(ev.obstacle))
                    self.en_hand[r] = self.hand_mask(self.active_obst[r])
            self.policy._place(self.poses)

    def _check(self, t: float, pts: np.ndarray) -> None:
        """Scene contacts and clearances, then the stop rule, for every live rollout at time ``t`` s."""
        st, alive = self.st, self.alive
        speed = np.abs(self.qd).max(1)
        for r in np.flatnonzero(alive):
            if self.scenes is not None:
                sc = self.scenes[int(r)]
                sc.set_q(self.q[r])
                for o in sc.objects:
                    if o.name in self.pending and o.name not in self.active_obst[r]:
                        continue
                    d = sc.distance(o.name, st.max_clearance if o.role == "obstacle" else 0.05)
                    if o.role == "obstacle":
                        self.last_clear[r, self.obstacle_names.index(o.name)] = d
                    if d <= st.contact_distance:
                        self.contacts.append((int(r), t, o.name, float(d)))
                        if o.role != "target" and alive[r]:
                            alive[r], self.reasons[r], self.stop_time[r] = False, "collision", t
            if alive[r] and self.stop_cols and np.linalg.norm(pts[r, self.stop_cols], axis=-1).max() \
                    < st.stop_tolerance and speed[r] < st.stop_speed:
                alive[r], self.reasons[r], self.stop_time[r] = False, "settled", t

    def _record(self, k: int, t: float, pts: np.ndarray) -> None:
        i = k // self.st.record_every
        rows = self.alive | (self.stop_time >= t - 1e-12)  # the stopping sample itself is kept
        self.rec_q[rows, i] = self.q[rows]
        self.rec_qd[rows, i] = self.qd[rows]
        self.rec_pts[rows, i] = pts[rows]
        self.rec_clear[rows, i] = self.last_clear[rows]
        self.rec_e[rows, i] = self.policy._energy(self.q, self.qd)[rows]

    def _integrate(self, k: int) -> int:
        """The policy and the integration from step ``k`` up to the next check, record or event: that step."""
        from rmpcli.engine.integrate import robot_steps

        st, policy, model = self.st, self.policy, self.policy.model
        nxt = min([self.n_steps, (k // st.check_every + 1) * st.check_every,
                   (k // st.record_every + 1) * st.record_every] + [b for b in self.boundaries if b > k])
        live_before = self.alive.copy()
        robot_steps(self.q, self.qd, self.alive, self.code, self.stop_time, self.horizon, k, nxt, float(st.dt),
                    int(st.learned_every), int(st.hand_every), policy._R, policy._t, self.en_learned, self.en_hand,
                    policy.program.arrays, policy.rcond, model.lower, model.upper, model.velocity_limit,
                    self.FL, self.ML, self.FH, self.MH, self.min_margin, self.max_ratio)
        for r in np.flatnonzero(live_before & ~self.alive & (self.code > 0)):
            self.reasons[r] = _CODES[int(self.code[r])]
        return nxt
