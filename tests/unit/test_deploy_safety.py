"""The deploy safety envelope: each check trips on its own condition, names itself, the joint or
point and the value against its limit, and the torque-rate limit holds."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_names, number
from omegaconf import OmegaConf

from rmpcli.config.schema import DeploySafetyCfg
from rmpcli.deploy.safety import Envelope
from rmpcli.errors import ConfigError

LO = np.array([-2.9, -1.8, -2.9, -3.0, -2.8, 0.44, -3.0])
HI = np.array([2.9, 1.8, 2.9, -0.12, 2.8, 4.6, 3.0])
V = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
TAU = np.array([87.0] * 4 + [12.0] * 3)
Q = (LO + HI) / 2


def _env(**kw) -> Envelope:
    cfg = OmegaConf.merge(OmegaConf.structured(DeploySafetyCfg), kw)
    return Envelope(cfg, LO, HI, V, TAU, ["gripper"])


def _x(z: float = 0.5) -> np.ndarray:
    return np.array([[0.4, 0.0, z]])


def test_inside_the_envelope_nothing_trips():
    assert _env().state(0, Q, np.zeros(7), _x(), np.zeros(6), 0.001) is None


@pytest.mark.parametrize(("change", "check", "what"), [
    ({"q": 5, "v": HI[5] - 0.01}, "joint position margin", "q6"),
    ({"dq": 3, "v": 2.5}, "joint velocity", "dq4"),
    ({"x": 1.3}, "workspace box", "gripper z"),
    ({"f": 40.0}, "external force on the hand", "|O_F_ext_hat_K[:3]|"),
])
def test_each_check_trips_and_names_itself(change, check, what):
    q, dq, x, f = Q.copy(), np.zeros(7), _x(), np.zeros(6)
    if "q" in change:
        q[change["q"]] = change["v"]
    if "dq" in change:
        dq[change["dq"]] = change["v"]
    if "x" in change:
        x = _x(change["x"])
    if "f" in change:
        f[2] = change["f"]
    trip = _env().state(7, q, dq, x, f, 0.001)
    assert trip is not None and trip.check == check and trip.what == what
    assert_names(trip.message(), number(0.007), check, what)  # when (tick 7 of 1 kHz), which check, what tripped


def test_the_watchdog_trips_on_late_ticks_in_a_row_only():
    env = _env(max_late_ticks=3)
    late = [env.state(k, Q, np.zeros(7), _x(), np.zeros(6), p) for k, p in enumerate([0.002, 0.002, 0.001, 0.002,
                                                                                       0.002, 0.002])]
    assert late[:5] == [None] * 5 and late[5] is not None and late[5].check == "deadline watchdog"


def test_the_torque_rate_is_limited_and_a_long_clip_trips():
    env = _env(max_clipped_ticks=2)
    out, trip = env.torque(0, np.full(7, 50.0), np.zeros(7), clipped=False)
    assert trip is None and out == pytest.approx(np.full(7, 1.0))  # 1000 N·m/s over 1 ms
    _, trip = env.torque(1, np.full(7, 200.0), out, clipped=True)
    assert trip is None
    _, trip = env.torque(2, np.full(7, 200.0), out, clipped=True)
    assert trip is not None and trip.check == "torque limit" and "tau5" in trip.what  # 200 / 12 is the worst
    _, trip = env.torque(3, np.full(7, np.nan), out, clipped=False)
    assert trip is not None and trip.check == "torque"


def test_a_bad_setting_is_one_line():
    with pytest.raises(ConfigError, match="deploy.safety.velocity_fraction"):
        _env(velocity_fraction=1.5)
    with pytest.raises(ConfigError, match="workspace_lower/upper"):
        _env(workspace_lower=[0, 0, 2.0])
