"""What a torque-controlled rollout records: the buffers filled while it runs and the record it returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rmpcli.engine.robot_rollout import RobotRollout


@dataclass
class DynamicsRecord:
    """What the dynamics mode adds to a rollout (R rollouts, S samples, NaN after a stop).

    q_des (R, S, 7) rad: the controller's desired joints; tau_cmd (R, S, 7) N·m: the computed
    torque before clipping; tau_applied (R, S, 7) N·m: what reached the joints (clipped, delayed);
    tracking_error (R, S) rad: max_j |q_j − q_des_j|; tracking_p50 / tracking_p99 (R,) rad of that
    error over every control tick; n_clipped (R,): control ticks with a clipped joint; n_ticks (R,);
    peak_force {body: (R,)} N: the largest total normal contact force between the robot and that body
    in one tick; objects_q {articulation: (R, S)} m: its joint position (0 = closed);
    objects_q_final {articulation: (R,)} m at the stop; pushes: (rollout, start s, duration s,
    force (3,) N) of every push applied."""

    q_des: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    tracking_error: np.ndarray
    tracking_p50: np.ndarray
    tracking_p99: np.ndarray
    n_clipped: np.ndarray
    n_ticks: np.ndarray
    peak_force: dict[str, np.ndarray]
    objects_q: dict[str, np.ndarray]
    objects_q_final: dict[str, np.ndarray]
    pushes: list[tuple[int, float, float, np.ndarray]] = field(default_factory=list)


class Recording:
    """The buffers of R rollouts: S samples each, NaN after a stop (the layout of :class:`RobotRollout`
    and :class:`DynamicsRecord`; C recorded points, O obstacles), and each rollout's summaries."""

    def __init__(self, R: int, n_rec: int, n_points: int, n_obs: int, arts: list[str], bodies: list[str],
                 horizon: np.ndarray) -> None:
        nan = np.nan
        self.q, self.qd = np.full((R, n_rec, 7), nan), np.full((R, n_rec, 7), nan)  # rad, rad/s
        self.q_des, self.tau_cmd, self.tau_applied = (np.full((R, n_rec, 7), nan) for _ in range(3))  # rad, N·m
        self.tracking = np.full((R, n_rec), nan)  # rad
        self.points = np.full((R, n_rec, n_points, 3), nan)  # m, object frame about each goal
        self.energy = np.full((R, n_rec), nan)
        self.clearance = np.full((R, n_rec, n_obs), nan)  # m
        self.objects_q = {a: np.full((R, n_rec), nan) for a in arts}  # m
        self.objects_q_final = {a: np.full(R, nan) for a in arts}  # m
        self.peak = {b: np.zeros(R) for b in bodies}  # N
        self.reasons = ["timeout"] * R
        self.stop_time = np.asarray(horizon, dtype=np.float64).copy()  # s
        self.min_margin, self.max_ratio = np.full(R, np.inf), np.zeros(R)  # rad, no unit
        self.contacts: list[tuple[int, float, str, float]] = []
        self.p50, self.p99 = np.zeros(R), np.zeros(R)  # rad
        self.n_clipped, self.n_ticks = np.zeros(R, dtype=np.int64), np.zeros(R, dtype=np.int64)
        self.pushes: list[tuple[int, float, float, np.ndarray]] = []

    def sample(self, s: Any, i: int, q: np.ndarray, qd: np.ndarray, pts: np.ndarray, energy: float,
               objects: dict[str, float]) -> None:
        """Sample ``i`` of rollout ``s.r``: the joints, the controller's reference and torques, the
        points ``pts`` (C, 3) m, the energy, the last clearances and each articulation's position (m)."""
        r, ctl = s.r, s.ctl
        self.q[r, i], self.qd[r, i], self.q_des[r, i] = q, qd, ctl.ref_q
        self.tau_cmd[r, i], self.tau_applied[r, i] = ctl.tau_cmd, ctl.tau_out
        self.tracking[r, i] = float(np.abs(q - ctl.ref_q).max())
        self.points[r, i] = pts
        self.energy[r, i] = energy
        self.clearance[r, i] = s.last_clear
        for a, v in objects.items():
            self.objects_q[a][r, i] = v

    def results(self, t: np.ndarray, poses: np.ndarray) -> tuple[RobotRollout, DynamicsRecord]:
        """The recording with the sample times ``t`` (S,) s and the objects' final poses (R, 4, 4)."""
        ro = RobotRollout(t=t, q=self.q, qd=self.qd, points=self.points, energy=self.energy,
                          clearance=self.clearance, object_pose=poses, stop_reason=self.reasons,
                          stop_time=self.stop_time, min_margin=self.min_margin, max_speed_ratio=self.max_ratio,
                          contacts=self.contacts)
        rec = DynamicsRecord(q_des=self.q_des, tau_cmd=self.tau_cmd, tau_applied=self.tau_applied,
                             tracking_error=self.tracking, tracking_p50=self.p50, tracking_p99=self.p99,
                             n_clipped=self.n_clipped, n_ticks=self.n_ticks, peak_force=self.peak,
                             objects_q=self.objects_q, objects_q_final=self.objects_q_final, pushes=self.pushes)
        return ro, rec
