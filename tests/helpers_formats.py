"""Writers of the joint-recording formats, with the real libraries (rosbags, h5py, pyarrow): a CSV folder,
ROS 2 bags (sqlite3 or MCAP), a robomimic HDF5 file, a LeRobot dataset. Each takes ``demos``, a list of
(t (T,) s, q (T, 7) rad, fingers (T, 2) m)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

RATE = 30.0  # Hz: the default rate of the robomimic and LeRobot files (the test demos are resampled to it)
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def csv_folder(folder: Path, demos) -> Path:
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


def bag(path: Path, series, storage: str = "sqlite3", topic: str = "/joint_states", names=None,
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


def robomimic(path: Path, demos, rate: float | None = RATE, q_cols: int = 7) -> Path:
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


def lerobot(folder: Path, demos, state_dim: int = 9, fps: float = RATE) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (folder / "meta").mkdir(parents=True)
    (folder / "meta/info.json").write_text(json.dumps({"fps": fps, "features": {
        "observation.state": {"dtype": "float32", "shape": [state_dim]}, "timestamp": {"dtype": "float32"}}}))
    (folder / "data/chunk-000").mkdir(parents=True)
    for k, (t, q, f) in enumerate(demos):
        state = np.column_stack([q, f])[:, :state_dim]
        table = pa.table({"observation.state": [list(map(float, r)) for r in state], "timestamp": t.tolist(),
                          "episode_index": [k] * len(t), "frame_index": list(range(len(t)))})
        pq.write_table(table, folder / f"data/chunk-000/episode_{k:06d}.parquet")
    return folder
