"""Whole-robot rollouts of a compiled policy: batched kinematic integration + PyBullet scenes.

The policy's joint accelerations q̈ (rad/s²) are integrated with semi-implicit Euler at ``dt``
(s, default 1 ms = 1 kHz) for all R rollouts by the engine (:func:`rmpcli.engine.integrate.robot_steps`,
one compiled loop between scene checks) and applied kinematically to each rollout's own PyBullet
world (no dynamics: :mod:`rmpcli.sim.dynamics` is the torque-controlled mode). Two rates, as on
the real robot:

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

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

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

    def plan(self, policy) -> tuple[list[str], list[int], list[int], np.ndarray, list[str], set[str],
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
    policy,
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
    from rmpcli.engine.integrate import robot_steps

    model, prog = policy.model, policy.program
    R = q0.shape[0]
    poses = np.array(poses, dtype=np.float64, copy=True)
    st, dt, record_every, check_every = settings, settings.dt, settings.record_every, settings.check_every
    names, idx_pts, stop_cols, shifts, learned, pending, hand_mask = settings.plan(policy)
    events, obstacle_names = st.events, list(st.obstacle_names)

    n_steps = int(np.ceil(float(np.max(horizon)) / dt))
    n_rec = n_steps // record_every + 1
    q = np.array(q0, dtype=np.float64, copy=True)
    qd = np.zeros_like(q)
    lower, upper = model.lower, model.upper
    vmax = model.velocity_limit
    alive = np.ones(R, dtype=bool)
    code = np.zeros(R, dtype=np.int64)
    reasons = ["timeout"] * R
    stop_time = np.asarray(horizon, dtype=np.float64).copy()
    horizon = np.asarray(horizon, dtype=np.float64)
    n_obs = len(obstacle_names)
    rec_q = np.full((R, n_rec, 7), np.nan)
    rec_qd = np.full((R, n_rec, 7), np.nan)
    rec_pts = np.full((R, n_rec, len(names), 3), np.nan)
    rec_e = np.full((R, n_rec), np.nan)
    rec_clear = np.full((R, n_rec, n_obs), np.nan)
    last_clear = np.full((R, n_obs), np.nan)
    contacts: list[tuple[int, float, str, float]] = []
    min_margin = np.minimum(q - lower, upper - q).min(1)
    max_ratio = np.zeros(R)
    fired = [np.zeros(R, dtype=bool) for _ in events]
    ev_steps = [np.array([_event_step(float(a), dt) for a in np.broadcast_to(ev.at, (R,))]) for ev in events]
    active_obst: list[set[str]] = [set() for _ in range(R)]
    en_learned = prog.mask(learned)
    en_hand = np.stack([hand_mask(set())] * R)
    boundaries = {n_steps}
    for ev_st in ev_steps:
        boundaries.update(int(k) for k in ev_st if k < n_steps)
    FL, FH = np.zeros((R, 7)), np.zeros((R, 7))
    ML, MH = np.zeros((R, 7, 7)), np.zeros((R, 7, 7))

    def points_object_frame(qn: np.ndarray) -> np.ndarray:
        x = prog.chain.forward(qn)[0][:, idx_pts]  # (R, C, 3) base frame
        rot, trans = poses[:, :3, :3], poses[:, :3, 3]
        return np.einsum("rji,rcj->rci", rot, x - trans[:, None]) - shifts[None]

    policy._place(poses)
    k = 0
    while True:
        t = k * dt
        # -- events ------------------------------------------------------------------------
        for ei, ev in enumerate(events):
            due = alive & ~fired[ei] & (ev_steps[ei] <= k)
            if not due.any():
                continue
            fired[ei] |= due
            for r in np.flatnonzero(due):
                if ev.kind == "move_object" and ev.T is not None:
                    poses[r] = (ev.T[r] if ev.T.ndim == 3 else ev.T) @ poses[r]
                    if scenes is not None:
                        scenes[int(r)].place_objects(poses[r])
                else:
                    active_obst[r].add(str(ev.obstacle))
                    en_hand[r] = hand_mask(active_obst[r])
            policy._place(poses)
        # -- record / check ----------------------------------------------------------------
        checking = k % check_every == 0
        recording = k % record_every == 0
        if checking or recording:
            pts = points_object_frame(q) if names else np.zeros((R, 0, 3))
        if checking:
            speed = np.abs(qd).max(1)
            for r in np.flatnonzero(alive):
                if scenes is not None:
                    sc = scenes[int(r)]
                    sc.set_q(q[r])
                    for o in sc.objects:
                        if o.name in pending and o.name not in active_obst[r]:
                            continue
                        d = sc.distance(o.name, st.max_clearance if o.role == "obstacle" else 0.05)
                        if o.role == "obstacle":
                            last_clear[r, obstacle_names.index(o.name)] = d
                        if d <= st.contact_distance:
                            contacts.append((int(r), t, o.name, float(d)))
                            if o.role != "target" and alive[r]:
                                alive[r], reasons[r], stop_time[r] = False, "collision", t
                if alive[r] and stop_cols and np.linalg.norm(pts[r, stop_cols], axis=-1).max() < st.stop_tolerance \
                        and speed[r] < st.stop_speed:
                    alive[r], reasons[r], stop_time[r] = False, "settled", t
        if recording:
            i = k // record_every
            rows = alive | (stop_time >= t - 1e-12)  # the stopping sample itself is kept
            rec_q[rows, i] = q[rows]
            rec_qd[rows, i] = qd[rows]
            rec_pts[rows, i] = pts[rows]
            rec_clear[rows, i] = last_clear[rows]
            rec_e[rows, i] = policy._energy(q, qd)[rows]
        alive &= ~(t >= horizon - 1e-12)
        if not alive.any() or k == n_steps:
            break
        # -- policy and integration up to the next check, record or event --------------------------
        nxt = min([n_steps, (k // check_every + 1) * check_every, (k // record_every + 1) * record_every]
                  + [b for b in boundaries if b > k])
        live_before = alive.copy()
        robot_steps(q, qd, alive, code, stop_time, horizon, k, nxt, float(dt), int(st.learned_every),
                    int(st.hand_every), policy._R, policy._t, en_learned, en_hand, prog.arrays, policy.rcond, lower,
                    upper, vmax, FL, ML, FH, MH, min_margin, max_ratio)
        for r in np.flatnonzero(live_before & ~alive & (code > 0)):
            reasons[r] = _CODES[int(code[r])]
        k = nxt
        if progress is not None:
            progress(k)
    return RobotRollout(t=np.arange(n_rec) * record_every * dt, q=rec_q, qd=rec_qd, points=rec_pts, energy=rec_e,
                        clearance=rec_clear, object_pose=poses, stop_reason=reasons, stop_time=stop_time,
                        min_margin=min_margin, max_speed_ratio=max_ratio, contacts=contacts)
