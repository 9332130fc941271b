"""robot=fr3: the Panda's kinematic chain with the FR3's limits (conf/robot/fr3.yaml), checked against
franka_description's FR3 URDF shipped in data/robots/fr3/."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from rmpcli.config.compose import compose
from rmpcli.robots import PandaModel

ROOT = Path(__file__).resolve().parents[2]
FR3_URDF = ROOT / "data/robots/fr3/fr3.urdf"


def _urdf_limits() -> dict[str, np.ndarray]:
    joints = [j for j in ET.parse(FR3_URDF).getroot().iter("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in joints] == [f"fr3_joint{i}" for i in range(1, 8)]
    lim = [j.find("limit") for j in joints]
    return {k: np.array([float(x.get(a)) for x in lim]) for k, a in
            (("lower", "lower"), ("upper", "upper"), ("velocity_limit", "velocity"), ("torque_limit", "effort"))}


def test_the_fr3_config_holds_the_limits_of_franka_description():
    cfg = compose(["task=drawer_closing", "robot=fr3"])
    want = _urdf_limits()
    for key, v in want.items():
        assert np.array(cfg.robot[key]) == pytest.approx(v, abs=0), key
    panda = yaml.safe_load((ROOT / "conf/robot/panda.yaml").read_text())
    assert OmegaConf.to_container(cfg.robot.control_points) == panda["control_points"]  # the Panda's points
    assert cfg.robot.lower[5] == pytest.approx(0.4398) and panda["lower"][5] == pytest.approx(-0.0175)
    m = PandaModel.from_config(cfg.robot)
    assert m.name == "fr3" and m.lower == pytest.approx(want["lower"]) and m.torque_limit == pytest.approx(
        want["torque_limit"])


def test_the_fr3_chain_is_the_pandas_to_a_nanometre():
    """Pinocchio on the FR3's URDF (franka_description) against this project's Panda model (the
    engine's kinematics of pybullet_data's panda.urdf): every control point on random joints."""
    pin = pytest.importorskip("pinocchio")  # the robot extra
    model = pin.buildModelFromUrdf(str(FR3_URDF))
    data = model.createData()
    hand = model.getFrameId("fr3_hand")
    panda = PandaModel.from_config(compose(["task=drawer_closing", "robot=fr3"]).robot)
    rng = np.random.default_rng(0)
    cps = panda.n_control_points
    worst = 0.0
    for _ in range(200):
        q7 = rng.uniform(panda.lower, panda.upper)
        full = np.zeros(model.nq)
        full[:7] = q7
        full[7:] = panda.finger_opening
        pin.framesForwardKinematics(model, data, full)
        T = data.oMf[hand]
        x_fr3 = (T.rotation @ panda.offsets[:cps].T).T + T.translation
        x_panda = panda.forward(q7[None])[0][0, :cps]
        worst = max(worst, float(np.abs(x_fr3 - x_panda).max()))
    assert worst < 1e-9, worst
