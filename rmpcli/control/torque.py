"""Computed torque + joint PD tracking a compiled policy: the one controller of
``simulate.mode=dynamics`` (PyBullet's inverse dynamics) and of ``rmp deploy`` (libfranka's model).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rmpcli.policy import Policy

REFERENCES = ("desired", "integrated", "anchored")


@dataclass(frozen=True)
class Rates:
    """The controller's tick and the policy's two rates."""

    dt: float  # s, the control tick
    learned_every: int  # ticks between evaluations of the learned leaves
    hand_every: int  # ticks between evaluations of the hand-designed leaves


@dataclass(frozen=True)
class Gains:
    """The tracking law's gains and options (docs/control.md)."""

    kp: float = 900.0  # 1/s², joint PD stiffness (per unit joint inertia)
    kd: float = 60.0  # 1/s, joint PD damping
    reference: str = "desired"  # what the policy reads: desired | integrated | anchored (REFERENCES)
    delay_ticks: int = 0  # 0, or 1: the torque computed from tick k-1's state
    torque_limit: Sequence[float] | np.ndarray = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # N·m per joint


class TorqueController:
    """State and step of the controller for one motion.

    Every control tick of ``dt`` s (``docs/control.md``):

    1. the policy is evaluated — the learned leaves every ``learned_every`` ticks (their root RMP
       held in between), the hand-designed ones every ``hand_every`` ticks; q̈_p = resolve(f, M) — at
       the state that ``reference`` names, and q̈_p is integrated (semi-implicit Euler) into the
       desired state (q_d, q̇_d) for the next tick:

       - ``desired`` (default): at the desired state itself, q̇_d += q̈_p·dt, q_d += q̇_d·dt: the
         policy runs open loop and the arm tracks it;
       - ``integrated``: at the measured state, the desired state integrated open loop (winds up
         while the arm is blocked);
       - ``anchored``: at the measured state, the desired state one tick ahead of it, q̇_d = q̇ +
         q̈_p·dt, q_d = q + q̇_d·dt (no integral action: stalls on friction);
    2. the joint acceleration a = q̈_p + kp·(q_r − q_m) + kd·(q̇_r − q̇), with (q_r, q̇_r) the
       reference the previous tick set for this one and q_m the measured joints (with encoder noise
       where simulated);
    3. τ = ``inverse_dynamics(a)``, given by the caller for the current measured state: PyBullet's
       M(q)a + C(q, q̇)q̇ + g(q) in simulation, libfranka's M(q)a + c(q, q̇) on the robot (which adds
       gravity itself);
    4. τ clipped to ``torque_limit`` (N·m); with ``delay_ticks`` = 1 the caller gets the previous
       tick's torque.

    Units: q rad, q̇ rad/s, q̈ rad/s², kp 1/s², kd 1/s, τ N·m; all arrays (7,).

    ``policy``: a :class:`rmpcli.policy.Policy` (its object pose is the caller's to set);
    ``learned``/``hand``: the leaves evaluated at the slow and the fast rate (names).
    After :meth:`command`: ``tau_cmd`` the computed torque before clipping, ``tau_out`` the torque
    returned, ``clipped`` whether a joint was clipped, ``tracking`` max_j |q_j − q_r,j| (rad) of
    this tick, ``ref_q``/``ref_qd`` the reference for the next tick, ``q_des``/``qd_des`` the
    desired state.
    """

    def __init__(self, policy: Policy, q0: np.ndarray, rates: Rates, gains: Gains = Gains(),  # noqa: B008 (frozen)
                 *, learned: Sequence[str], hand: Sequence[str]) -> None:
        if gains.reference not in REFERENCES:
            raise ValueError(f"reference={gains.reference!r}; use one of {', '.join(REFERENCES)}")
        self.policy = policy
        self.dt, self.learned_every, self.hand_every = float(rates.dt), int(rates.learned_every), int(rates.hand_every)
        self.kp, self.kd = float(gains.kp), float(gains.kd)
        self.reference, self.delay_ticks = gains.reference, int(gains.delay_ticks)
        self.limit = np.asarray(gains.torque_limit, dtype=np.float64)
        self.en_l = policy.program.mask(list(learned))
        self.en_h = policy.program.mask(list(hand))
        self.q_des = np.array(q0, dtype=np.float64)
        self.qd_des = np.zeros(7)
        self.ref_q, self.ref_qd = self.q_des.copy(), self.qd_des.copy()
        self._FL, self._ML = np.zeros((1, 7)), np.zeros((1, 7, 7))
        self._FH, self._MH = np.zeros((1, 7)), np.zeros((1, 7, 7))
        self._pending = np.zeros(7)
        self.tau_cmd, self.tau_out = np.zeros(7), np.zeros(7)
        self.clipped, self.tracking, self.qdd = False, 0.0, np.zeros(7)

    def reset(self, q0: np.ndarray) -> None:
        """Start the desired state at rest at ``q0`` (7,) rad."""
        self.q_des = np.array(q0, dtype=np.float64)
        self.qd_des = np.zeros(7)
        self.ref_q, self.ref_qd = self.q_des.copy(), self.qd_des.copy()

    def set_hand_leaves(self, mask: np.ndarray) -> None:
        """Change the fast-rate leaves (e.g. an obstacle that appears): a mask of ``program.mask``."""
        self.en_h = mask

    def prepare(self, k: int, q: np.ndarray | None = None, qd: np.ndarray | None = None) -> None:
        """Step 1 for tick ``k``: the policy's q̈ and the desired state it leads to. With
        ``reference=desired`` it reads only the desired state, so it can run before tick ``k``'s
        state arrives (``rmp deploy`` runs it after writing tick k − 1's torque); the other
        references need the measured ``q`` (as the controller sees it) and ``qd``."""
        from rmpcli.engine.linalg import resolve
        from rmpcli.engine.tree import root_batch

        pol = self.policy
        if self.reference == "desired":
            Q, QD = self.q_des[None], self.qd_des[None]
        else:
            assert q is not None and qd is not None, "reference integrated/anchored: prepare needs q and qd"
            Q, QD = q[None], qd[None]
        if k % self.learned_every == 0:
            self._FL, self._ML = root_batch(Q, QD, pol._R, pol._t, self.en_l, pol.program.arrays)
        if k % self.hand_every == 0:
            self._FH, self._MH = root_batch(Q, QD, pol._R, pol._t, self.en_h, pol.program.arrays)
        qdd = resolve(self._FL + self._FH, self._ML + self._MH, pol.rcond)[0]
        if self.reference == "anchored":
            assert q is not None and qd is not None
            self._next_qd = qd + qdd * self.dt
            self._next_q = q + self._next_qd * self.dt
        else:
            self._next_qd = self.qd_des + qdd * self.dt
            self._next_q = self.q_des + self._next_qd * self.dt
        self.qdd = qdd

    def torque(self, q: np.ndarray, qd: np.ndarray, qm: np.ndarray,
               inverse_dynamics: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Steps 2-4 for the tick :meth:`prepare` prepared: the torque (7,) N·m at the measured
        joints ``q`` (true, for the tracking error), ``qm`` (what the controller sees), ``qd``."""
        self.q_des, self.qd_des = self._next_q, self._next_qd
        a = self.qdd + self.kp * (self.ref_q - qm) + self.kd * (self.ref_qd - qd)
        self.tracking = float(np.abs(q - self.ref_q).max())
        self.ref_q, self.ref_qd = self.q_des, self.qd_des
        tau = np.asarray(inverse_dynamics(a), dtype=np.float64)
        clipped = np.clip(tau, -self.limit, self.limit)
        self.clipped = bool((clipped != tau).any())
        out = self._pending if self.delay_ticks else clipped
        self._pending = clipped
        self.tau_cmd, self.tau_out = tau, out
        return out

    def command(self, k: int, q: np.ndarray, qd: np.ndarray, qm: np.ndarray,
                inverse_dynamics: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Both steps for tick ``k`` (:meth:`prepare` at the measured state, then :meth:`torque`)."""
        self.prepare(k, qm, qd)
        return self.torque(q, qd, qm, inverse_dynamics)
