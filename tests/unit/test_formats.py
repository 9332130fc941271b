"""ROS 2 bags, robomimic and LeRobot files, written with the real writer libraries (rosbags, h5py,
pyarrow) from the shipped drawer demonstrations: each loads as the same demonstrations as the CSV
folder, and bad files are refused in one line naming the file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rmpcli.demos.formats import detect_format, load_joint_demos
from rmpcli.demos.loaders import load_demo_folder
from rmpcli.errors import DemoError

pytest.importorskip("rosbags")
pytest.importorskip("pyarrow")

ROOT = Path(__file__).resolve().parents[2]
RATE = 30.0  # Hz: the demos resampled to a uniform rate, which every format can hold exactly
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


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


def _csv(folder: Path, demos) -> Path:
    folder.mkdir(parents=True)
    for k, (t, q, f) in enumerate(demos):
        rows = np.column_stack([t, q, f])
        np.savetxt(folder / f"demo_{k:02d}.csv", rows, delimiter=",", fmt="%.17g",
                   header="time," + ",".join(JOINTS + FINGERS), comments="")
    return folder


def _joint_state(ts, t: float, names: list[str], pos: np.ndarray):
    JS = ts.types["sensor_msgs/msg/JointState"]
    H, T = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    sec = int(np.floor(t))
    return JS(header=H(stamp=T(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=""), name=names,
              position=np.asarray(pos, dtype=np.float64), velocity=np.zeros(0), effort=np.zeros(0))


def _bag(path: Path, series, storage: str = "sqlite3", topic: str = "/joint_states", names=None,
         t0: float = 1000.0) -> Path:
    """One bag holding ``series`` (list of (t, q, f)), each shifted by 5 s after the previous one."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    names = names or list(reversed(JOINTS + FINGERS))  # another order than the robot's: matched by name
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conn = w.add_connection(topic, "sensor_msgs/msg/JointState", typestore=ts)
        start = t0
        for t, q, f in series:
            full = dict(zip(JOINTS + FINGERS, np.column_stack([q, f]).T, strict=True))
            for k in range(len(t)):
                pos = np.array([full[n][k] if n in full else 0.0 for n in names])
                stamp = start + t[k]
                w.write(conn, int(round(stamp * 1e9)), ts.serialize_cdr(_joint_state(ts, stamp, names, pos),
                                                                        "sensor_msgs/msg/JointState"))
            start += t[-1] + 5.0
    return path


def _robomimic(path: Path, demos, rate: float | None = RATE, q_cols: int = 7) -> Path:
    import h5py

    with h5py.File(path, "w") as fh:
        data = fh.create_group("data")
        if rate is not None:
            data.attrs["env_args"] = json.dumps({"env_name": "Lift", "env_kwargs": {"control_freq": rate}})
        for k, (_t, q, f) in enumerate(demos):
            obs = data.create_group(f"demo_{k}/obs")
            obs["robot0_joint_pos"] = q[:, :q_cols]
            obs["robot0_gripper_qpos"] = f
    return path


def _lerobot(folder: Path, demos, state_dim: int = 9) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (folder / "meta").mkdir(parents=True)
    (folder / "meta/info.json").write_text(json.dumps({"fps": RATE, "features": {
        "observation.state": {"dtype": "float32", "shape": [state_dim]}, "timestamp": {"dtype": "float32"}}}))
    (folder / "data/chunk-000").mkdir(parents=True)
    for k, (t, q, f) in enumerate(demos):
        state = np.column_stack([q, f])[:, :state_dim]
        table = pa.table({"observation.state": [list(map(float, r)) for r in state], "timestamp": t.tolist(),
                          "episode_index": [k] * len(t), "frame_index": list(range(len(t)))})
        pq.write_table(table, folder / f"data/chunk-000/episode_{k:06d}.parquet")
    return folder


def _same(a, b, tol: float = 1e-9) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.x.shape == y.x.shape and np.abs(x.x - y.x).max() < tol and np.abs(x.t - y.t).max() < 1e-6


def test_every_format_loads_the_same_demonstrations(tmp_path: Path, demos):
    ref = load_joint_demos(_csv(tmp_path / "csv", demos))
    bags = tmp_path / "bags"
    bags.mkdir()
    for k, d in enumerate(demos):
        _bag(bags / f"demo_{k:02d}", [d], storage="sqlite3" if k % 2 else "mcap")
    one = _bag(tmp_path / "one_bag", demos, storage="mcap")  # one bag, cut at the 5 s gaps
    h5 = _robomimic(tmp_path / "demos.hdf5", demos)
    lr = _lerobot(tmp_path / "lerobot", demos)
    for path, fmt in ((bags, "rosbag"), (one, "rosbag"), (h5, "robomimic"), (lr, "lerobot")):
        assert detect_format(path) == fmt
        got = load_joint_demos(path)
        _same(ref, got)
    assert [d.name for d in load_joint_demos(one)] == [f"one_bag_{k:02d}" for k in range(len(demos))]
    assert np.isfinite(load_joint_demos(h5)[0].extra["fingers"]).all()  # robomimic: the gripper recorded
    assert np.isnan(load_joint_demos(lr)[0].extra["fingers"]).all()  # LeRobot state: joints only, as picked


def test_bad_files_are_refused_in_one_line(tmp_path: Path, demos):
    d = demos[0]
    cases = [
        (_bag(tmp_path / "topic", [d], topic="/robot/joints"), {}, ("topic", "no topic '/joint_states'",
                                                                    "/robot/joints", "task.topic")),
        (_bag(tmp_path / "names", [d], names=[f"joint_{i}" for i in range(9)]), {},
         ("names", "no joint 'panda_joint1'", "joint_0")),
        (_lerobot(tmp_path / "six", demos[:1], state_dim=6), {}, ("six", "task.state_joints", "shape [6]")),
        (_robomimic(tmp_path / "six.hdf5", demos[:1], q_cols=6), {}, ("six.hdf5", "data/demo_0", "(T, 7)")),
        (_robomimic(tmp_path / "norate.hdf5", demos[:1], rate=None), {}, ("norate.hdf5", "task.rate_hz")),
        (_robomimic(tmp_path / "empty.hdf5", [(d[0][:0], d[1][:0], d[2][:0])]), {}, ("empty.hdf5", "demo_0",
                                                                                   "0 samples")),
    ]
    # duplicate stamps: the same sample twice
    dup = (np.r_[d[0][:5], d[0][4:]], np.r_[d[1][:5], d[1][4:]], np.r_[d[2][:5], d[2][4:]])
    cases.append((_bag(tmp_path / "dup", [dup]), {}, ("dup", "not greater than", "strictly increasing")))
    for path, kw, needles in cases:
        with pytest.raises(DemoError) as info:
            load_joint_demos(path, min_samples=2, **kw)
        msg = str(info.value)
        assert "\n" not in msg
        for n in needles:
            assert n in msg, (n, msg)


def test_unknown_layouts_and_formats_are_named(tmp_path: Path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DemoError, match="no demonstrations found"):
        detect_format(tmp_path / "empty")
    (tmp_path / "x.bin").write_bytes(b"\0")
    with pytest.raises(DemoError, match="unknown format"):
        detect_format(tmp_path / "x.bin")
    with pytest.raises(DemoError, match="task.format='bagz'"):
        load_joint_demos(tmp_path, "bagz")
