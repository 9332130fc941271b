"""The robot side of ``rmp deploy``: a Franka (FR3) through libfranka's Python bindings (``pylibfranka``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rmpcli.errors import RmpError


class RobotFault(RmpError):
    """The robot or the connection stopped the motion (a libfranka exception), named in one line."""


def _franka() -> Any:
    try:
        import pylibfranka
    except ImportError:
        raise RmpError("rmp deploy needs libfranka's Python bindings: pip install -e '.[robot]' (pylibfranka; "
                       "franky-sim for the simulator)") from None
    return pylibfranka


def fault_message(exc: BaseException) -> str:
    """libfranka's exception in one line (its text can span several)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass
class State:
    """What one tick reads: q, dq (7,), the external wrench (6,), the tick's period (s).

    Units: q rad, q̇ rad/s, τ N·m (7,); the mass matrix (7, 7) kg·m²; the external wrench on the hand
    ``O_F_ext_hat_K`` (6,) N, N·m in the base frame.
    """

    q: np.ndarray
    dq: np.ndarray
    f_ext: np.ndarray
    period: float
    success_rate: float
    raw: Any


class FrankaLink:
    """A connection to one robot: ``read()``, ``model terms``, ``move_to``, ``torque_control``.

    libfranka ≥ 0.10 serves the FR3 only; a Panda needs libfranka 0.9.2 (not supported here). The same
    client talks to a real arm and to a libfranka-protocol simulator (``franky-sim``), which is how this
    path is tested (``docs/deploy.md``).
    """

    def __init__(self, ip: str, realtime: str = "ignore", timeout: float = 10.0) -> None:
        fr = _franka()
        self._fr = fr
        mode = fr.RealtimeConfig.kEnforce if realtime == "enforce" else fr.RealtimeConfig.kIgnore
        t0, last = time.monotonic(), None
        while True:  # a simulator that was just started needs a moment to listen
            try:
                self.robot = fr.Robot(ip, mode)
                break
            except Exception as exc:  # noqa: BLE001  (libfranka raises NetworkException, IncompatibleVersion...)
                last = exc
                if time.monotonic() - t0 > timeout:
                    raise RmpError(f"deploy.robot_ip={ip}: no Franka answered in {timeout:.0f} s "
                                   f"({fault_message(last)}); check the address, the robot's FCI mode or the "
                                   "simulator (franky-sim -s mujoco --hostname IP)") from None
                time.sleep(0.3)
        self.model = self.robot.load_model()
        self.ip = ip

    def _state(self, s: Any, period: float) -> State:
        return State(np.asarray(s.q, dtype=np.float64), np.asarray(s.dq, dtype=np.float64),
                     np.asarray(s.O_F_ext_hat_K, dtype=np.float64), period,
                     float(s.control_command_success_rate), s)

    def read(self) -> State:
        """One state outside a motion."""
        try:
            return self._state(self.robot.read_once(), 0.0)
        except Exception as exc:  # noqa: BLE001
            raise RobotFault(f"robot {self.ip}: {fault_message(exc)}") from None

    def mass(self, state: State) -> np.ndarray:
        """libfranka's M(q) (7, 7) kg·m² (its 49 values are column-major)."""
        return np.asarray(self.model.mass(state.raw), dtype=np.float64).reshape(7, 7, order="F")

    def coriolis(self, state: State) -> np.ndarray:
        """c(q, q̇) = C(q, q̇)q̇ (7,) N·m."""
        return np.asarray(self.model.coriolis(state.raw), dtype=np.float64)

    def move_to(self, q_goal: np.ndarray, speed: float, should_stop: Callable[[], bool] = lambda: False) -> float:
        """A smooth joint motion (quintic in time, zero velocity and acceleration at both ends) from
        the current joints to ``q_goal`` whose largest joint speed is ``speed`` rad/s, in libfranka's
        joint position control; returns its duration (s). Ends with ``motion_finished``."""
        fr = self._fr
        q0 = self.read().q
        dist = float(np.abs(q_goal - q0).max())
        T = max(1.875 * dist / speed, 0.5)  # the quintic's peak speed is 1.875·dist/T
        n = int(np.ceil(T * 1000.0))
        try:
            ctl = self.robot.start_joint_position_control(fr.ControllerMode.JointImpedance)
            k, done = 0, False
            while not done:
                ctl.readOnce()
                k += 1
                s = min(k / n, 1.0)
                w = s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)
                done = k >= n or should_stop()
                cmd = fr.JointPositions((q0 + w * (q_goal - q0)).tolist())
                cmd.motion_finished = done
                ctl.writeOnce(cmd)
        except Exception as exc:  # noqa: BLE001
            raise RobotFault(f"robot {self.ip}: the move to the start stopped: {fault_message(exc)}") from None
        time.sleep(0.2)  # libfranka needs the motion to end before the next one starts
        return T

    def torque_control(self) -> TorqueLoop:
        try:
            return TorqueLoop(self, self.robot.start_torque_control())
        except Exception as exc:  # noqa: BLE001
            raise RobotFault(f"robot {self.ip}: torque control did not start: {fault_message(exc)}") from None


class TorqueLoop:
    """libfranka's active torque control: ``read()`` blocks until the next tick (1 kHz);
    ``write(tau, last)`` sends the tick's torque (without gravity: the robot adds it)."""

    def __init__(self, link: FrankaLink, ctl: Any) -> None:
        self.link, self._ctl, self._fr = link, ctl, link._fr

    def read(self) -> State:
        s, period = self._ctl.readOnce()
        return self.link._state(s, float(period.to_sec()))

    def write(self, tau: np.ndarray, last: bool = False) -> None:
        cmd = self._fr.Torques([float(v) for v in tau])
        cmd.motion_finished = bool(last)
        self._ctl.writeOnce(cmd)
