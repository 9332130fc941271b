"""ROS 2 bags, robomimic and LeRobot files, written with the real writer libraries (rosbags, h5py,
pyarrow) from the shipped drawer demonstrations: each loads as the same demonstrations as the CSV
folder, and bad files are refused in one line naming the file."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_names
from helpers_formats import RATE, bag, csv_folder, lerobot, robomimic

from rmpcli.demos.formats import detect_format, load_joint_demos
from rmpcli.demos.loaders import load_demo_folder
from rmpcli.errors import DemoError

pytest.importorskip("rosbags")
pytest.importorskip("pyarrow")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def demos() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(t (T,) s, q (T, 7) rad, fingers (T, 2) m) of each drawer demo at exactly 30 Hz."""
    out = []
    for d in load_demo_folder(ROOT / "data/franka/drawer_closing", "franka"):
        t = np.arange(0.0, d.t[-1], 1.0 / RATE)
        q = np.stack([np.interp(t, d.t, d.x[:, j]) for j in range(7)], axis=1)
        f = np.stack([np.interp(t, d.t, d.extra["fingers"][:, j]) for j in range(2)], axis=1)
        out.append((t, q, f))
    return out


def _same(a, b, tol: float = 1e-9) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.x.shape == y.x.shape and np.abs(x.x - y.x).max() < tol and np.abs(x.t - y.t).max() < 1e-6


def test_every_format_loads_the_same_demonstrations(tmp_path: Path, demos):
    ref = load_joint_demos(csv_folder(tmp_path / "csv", demos))
    bags = tmp_path / "bags"
    bags.mkdir()
    for k, d in enumerate(demos):
        bag(bags / f"demo_{k:02d}", [d], storage="sqlite3" if k % 2 else "mcap")
    one = bag(tmp_path / "one_bag", demos, storage="mcap")  # one bag, cut at the 5 s gaps
    h5 = robomimic(tmp_path / "demos.hdf5", demos)
    lr = lerobot(tmp_path / "lerobot", demos)
    for path, fmt in ((bags, "rosbag"), (one, "rosbag"), (h5, "robomimic"), (lr, "lerobot")):
        assert detect_format(path) == fmt
        got = load_joint_demos(path)
        _same(ref, got)
    assert [d.name for d in load_joint_demos(one)] == [f"one_bag_{k:02d}" for k in range(len(demos))]
    assert np.isfinite(load_joint_demos(h5)[0].extra["fingers"]).all()  # robomimic: the gripper recorded
    assert np.isnan(load_joint_demos(lr)[0].extra["fingers"]).all()  # LeRobot state: joints only, as picked


def test_bad_files_are_refused_in_one_line(tmp_path: Path, demos):
    d = demos[0]
    # besides the file (in full): the topic, joint, key, entry or sample, and what is valid
    cases = [
        (bag(tmp_path / "topic", [d], topic="/robot/joints"), {}, ("/joint_states", "/robot/joints", "task.topic")),
        (bag(tmp_path / "names", [d], names=[f"joint_{i}" for i in range(9)]), {}, ("panda_joint1", "joint_0")),
        (lerobot(tmp_path / "six", demos[:1], state_dim=6), {}, ("task.state_joints", "[6]")),
        (robomimic(tmp_path / "six.hdf5", demos[:1], q_cols=6), {}, ("data/demo_0", "(T, 7)")),
        (robomimic(tmp_path / "norate.hdf5", demos[:1], rate=None), {}, ("task.rate_hz",)),
        (robomimic(tmp_path / "empty.hdf5", [(d[0][:0], d[1][:0], d[2][:0])]), {},
         ("demo_0", re.compile(r"\b0\b"), re.compile(r"\b2\b"))),  # its 0 samples, the 2 needed
    ]
    # duplicate stamps: the same sample twice
    dup = (np.r_[d[0][:5], d[0][4:]], np.r_[d[1][:5], d[1][4:]], np.r_[d[2][:5], d[2][4:]])
    cases.append((bag(tmp_path / "dup", [dup]), {}, ("/joint_states", "sample 5", "1000.1333")))
    for path, kw, parts in cases:
        with pytest.raises(DemoError) as info:
            load_joint_demos(path, min_samples=2, **kw)
        assert_names(str(info.value).replace(str(path), "<file>"), "<file>", *parts)


def test_unknown_layouts_and_formats_are_named(tmp_path: Path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DemoError) as info:
        detect_format(tmp_path / "empty")
    assert_names(info.value, tmp_path / "empty", "task.format")
    (tmp_path / "x.bin").write_bytes(b"\0")
    with pytest.raises(DemoError) as info:
        detect_format(tmp_path / "x.bin")
    assert_names(info.value, tmp_path / "x.bin", ".mcap", ".db3", ".hdf5")  # the file, the formats it could be
    with pytest.raises(DemoError) as info:
        load_joint_demos(tmp_path, "bagz")
    assert_names(info.value, "task.format", "bagz", "auto", "csv", "rosbag", "robomimic", "lerobot")
