"""Joint-space demonstrations in the formats robot labs record: ROS 2 bags, robomimic HDF5 files,
LeRobot datasets — beside the CSV folders of :mod:`rmpcli.demos.loaders` (:func:`load_joint_demos`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.demos.csvtable import check_time, require_samples
from rmpcli.demos.raw import RawDemo
from rmpcli.errors import DemoError

FORMATS = ("auto", "csv", "rosbag", "robomimic", "lerobot")
PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


def detect_format(path: Path) -> str:
    """The format of ``path`` by its layout; DemoError when none fits.

    ``task.format=auto`` (default) picks by layout: a folder of ``*.csv`` -> csv; a bag folder
    (``metadata.yaml``), an ``.mcap`` / ``.db3`` file, or a folder of bag folders -> rosbag; an
    ``.hdf5`` / ``.h5`` file -> robomimic; a folder with ``meta/info.json`` -> lerobot.
    """
    p = Path(path)
    if not p.exists():
        raise DemoError(f"{p}: demo file or folder not found")
    if p.is_file():
        if p.suffix in (".mcap", ".db3"):
            return "rosbag"
        if p.suffix in (".hdf5", ".h5"):
            return "robomimic"
        raise DemoError(f"{p}: a file of unknown format (expected a .mcap/.db3 bag or a robomimic .hdf5; or give "
                        "a folder of CSVs, a bag folder or a LeRobot dataset folder)")
    if (p / "metadata.yaml").is_file() or any(c.is_dir() and (c / "metadata.yaml").is_file() for c in p.iterdir()):
        return "rosbag"
    if (p / "meta" / "info.json").is_file():
        return "lerobot"
    if any(p.glob("*.csv")):
        return "csv"
    raise DemoError(f"{p}: no demonstrations found (no *.csv, no ROS 2 bag metadata.yaml, no LeRobot meta/info.json); "
                    "set task.format or check the folder")


def _demo(name: str, source: str, t: np.ndarray, q: np.ndarray, fingers: np.ndarray | None,
          min_samples: int, where: str) -> RawDemo:
    require_samples(where, len(t), min_samples)
    if not (np.isfinite(q).all()):
        i = int(np.flatnonzero(~np.isfinite(q).all(1))[0])
        raise DemoError(f"{where}: sample {i} has a NaN or infinite joint angle")
    tz = check_time(where, np.asarray(t, dtype=np.float64), None)
    f = np.full((len(t), 2), np.nan) if fingers is None else np.asarray(fingers, dtype=np.float64)
    return RawDemo(name=name, t=tz, x=np.asarray(q, dtype=np.float64), columns=[f"q{i}" for i in range(1, 8)],
                   source=source, extra={"fingers": f,
                                         "record_on": np.ones(len(t), dtype=bool), "t_file": np.asarray(t, float)})


# -- ROS 2 bags -------------------------------------------------------------------------------------
def _bag_messages(bag: Path, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(stamps (N,) s, q (N, 7) rad, fingers (N, 2) m or None) of the JointState topic of one bag."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - the `formats` extra
        raise DemoError("reading ROS 2 bags needs the rosbags package: pip install -e \".[formats]\"") from None
    stamps, qs, fs = [], [], []
    try:
        reader_cm = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        with reader_cm as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                topics = sorted({c.topic for c in reader.connections})
                raise DemoError(f"{bag}: no topic {topic!r} (the bag has {', '.join(topics) or 'no topics'}); set "
                                "task.topic")
            if any(c.msgtype != "sensor_msgs/msg/JointState" for c in conns):
                raise DemoError(f"{bag}: topic {topic!r} is {conns[0].msgtype}, expected sensor_msgs/msg/JointState")
            fingers_ok = True
            for i, (conn, _ts, raw) in enumerate(reader.messages(connections=conns)):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                names = list(msg.name)
                pos = np.asarray(msg.position, dtype=np.float64)
                if len(pos) != len(names):
                    raise DemoError(f"{bag}: {topic} message {i}: {len(names)} names but {len(pos)} positions")
                index = {n: k for k, n in enumerate(names)}
                missing = [j for j in PANDA_JOINTS if j not in index]
                if missing:
                    raise DemoError(f"{bag}: {topic} message {i}: no joint {missing[0]!r} (its joints: "
                                    f"{', '.join(names) or 'none'}); the Panda's are {', '.join(PANDA_JOINTS)}")
                stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
                qs.append(pos[[index[j] for j in PANDA_JOINTS]])
                fingers_ok &= all(f in index for f in PANDA_FINGERS)
                fs.append(pos[[index[f] for f in PANDA_FINGERS]] if fingers_ok else np.full(2, np.nan))
    except DemoError:
        raise
    except Exception as exc:  # a damaged or foreign file: say which, in one line
        raise DemoError(f"{bag}: cannot be read as a ROS 2 bag ({type(exc).__name__}: {str(exc).splitlines()[0]})"
                        ) from None
    if not stamps:
        raise DemoError(f"{bag}: topic {topic!r} holds no messages")
    return np.asarray(stamps), np.asarray(qs), (np.asarray(fs) if fingers_ok else None)


def load_rosbags(path: Path, *, topic: str = "/joint_states", split_gap: float = 1.0,
                 min_samples: int = 2) -> list[RawDemo]:
    """A folder of bags (one demonstration each) or one bag cut at gaps > ``split_gap`` s.

    ROS 2 bags (``task.format=rosbag``; rosbag2, sqlite3 or MCAP storage, read by ``rosbags``):
    ``sensor_msgs/msg/JointState`` on ``task.topic`` (default ``/joint_states``); the joints are
    matched by *name* (``panda_joint1..7``; ``panda_finger_joint1/2`` optional), the time is the
    header stamp. A folder of bags: one demonstration per bag. One bag: cut into demonstrations
    wherever the stamps jump by more than ``task.split_gap`` s (default 1 s).
    """
    p = Path(path)
    bags = sorted(c for c in p.iterdir() if c.is_dir() and (c / "metadata.yaml").is_file()) \
        if p.is_dir() and not (p / "metadata.yaml").is_file() else [p]
    demos = []
    for bag in bags:
        t, q, f = _bag_messages(bag, topic)
        order = np.argsort(t, kind="stable")  # messages come in log time; the stamps decide
        t, q = t[order], q[order]
        f = None if f is None else f[order]
        cuts = [0, *(np.flatnonzero(np.diff(t) > split_gap) + 1).tolist(), len(t)] if len(bags) == 1 else [0, len(t)]
        for k in range(len(cuts) - 1):
            a, b = cuts[k], cuts[k + 1]
            name = bag.name if len(cuts) == 2 else f"{bag.name}_{k:02d}"
            where = f"{bag}: {topic}" + ("" if len(cuts) == 2 else f" (demonstration {k}, messages {a}-{b - 1})")
            demos.append(_demo(name, str(bag), t[a:b], q[a:b], None if f is None else f[a:b], min_samples, where))
    return demos


# -- robomimic -------------------------------------------------------------------------------------
def load_robomimic(path: Path, *, rate_hz: float | None = None, min_samples: int = 2) -> list[RawDemo]:
    """The demos of a robomimic HDF5 file (``task.format=robomimic``).

    ``data/demo_<k>/obs/robot0_joint_pos`` (T, 7) rad, optional ``robot0_gripper_qpos`` (T, 2) m, demos in
    the order of k; the rate from the ``data`` group's ``env_args`` attribute (``env_kwargs.control_freq``,
    Hz) or ``task.rate_hz``.
    """
    import h5py

    p = Path(path)
    try:
        fh = h5py.File(p, "r")
    except OSError as exc:
        raise DemoError(f"{p}: cannot be read as an HDF5 file ({exc})") from None
    with fh:
        if "data" not in fh:
            raise DemoError(f"{p}: no group 'data' (a robomimic file holds data/demo_<k>/obs/robot0_joint_pos)")
        data = fh["data"]
        rate = rate_hz
        if rate is None and "env_args" in data.attrs:
            try:
                rate = float(json.loads(data.attrs["env_args"])["env_kwargs"]["control_freq"])
            except (KeyError, TypeError, ValueError, json.JSONDecodeError):
                rate = None
        if rate is None or not rate > 0:
            raise DemoError(f"{p}: no sampling rate (data.attrs['env_args'] has no env_kwargs.control_freq); set "
                            "task.rate_hz=HZ")
        keys = sorted((k for k in data if k.startswith("demo_")), key=lambda k: int(k.split("_")[1])
                      if k.split("_")[1].isdigit() else 1 << 30)
        if not keys:
            raise DemoError(f"{p}: data/ holds no demo_<k> groups")
        demos = []
        for k in keys:
            obs = data[k].get("obs")
            where = f"{p}: data/{k}"
            if obs is None or "robot0_joint_pos" not in obs:
                raise DemoError(f"{where}: no obs/robot0_joint_pos")
            q = np.asarray(obs["robot0_joint_pos"], dtype=np.float64)
            if q.ndim != 2 or q.shape[1] != 7:
                raise DemoError(f"{where}/obs/robot0_joint_pos has shape {q.shape}; expected (T, 7) joint angles, rad")
            f = np.asarray(obs["robot0_gripper_qpos"], dtype=np.float64) if "robot0_gripper_qpos" in obs else None
            if f is not None and f.shape != (len(q), 2):
                f = None
            demos.append(_demo(k, str(p), np.arange(len(q)) / rate, q, f, min_samples, where))
    return demos


# -- LeRobot ---------------------------------------------------------------------------------------
def load_lerobot(path: Path, *, state_joints: Sequence[int] | None = None, min_samples: int = 2) -> list[RawDemo]:
    """The episodes of a LeRobot dataset folder (``task.format=lerobot``).

    ``meta/info.json`` (``fps``, ``features``) and the parquet episodes under ``data/`` with
    ``observation.state``, ``timestamp`` and ``episode_index``; the 7 joints are the state entries
    ``task.state_joints`` (default the first 7).
    """
    p = Path(path)
    try:
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - the `formats` extra
        raise DemoError("reading LeRobot datasets needs pyarrow: pip install -e \".[formats]\"") from None
    try:
        info = json.loads((p / "meta" / "info.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DemoError(f"{p}/meta/info.json: cannot be read ({exc})") from None
    feats = info.get("features") or {}
    if "observation.state" not in feats:
        raise DemoError(f"{p}/meta/info.json: no feature 'observation.state' (features: {', '.join(feats) or 'none'})")
    dim = int(np.prod(feats["observation.state"].get("shape", [0])))
    idx = list(range(7)) if state_joints is None else [int(i) for i in state_joints]
    if len(idx) != 7 or not all(0 <= i < dim for i in idx):
        raise DemoError(f"{p}: task.state_joints={idx} must name 7 entries of observation.state (shape [{dim}]); "
                        "e.g. [0, 1, 2, 3, 4, 5, 6]")
    files = sorted((p / "data").rglob("*.parquet"))
    if not files:
        raise DemoError(f"{p}/data: holds no parquet episodes")
    episodes: dict[int, tuple[list, list, str]] = {}
    for f in files:
        try:
            table = pq.read_table(f, columns=["observation.state", "timestamp", "episode_index"])
        except Exception as exc:
            raise DemoError(f"{f}: cannot be read as a LeRobot episode ({str(exc).splitlines()[0]})") from None
        states = table.column("observation.state").to_pylist()
        stamps = table.column("timestamp").to_pylist()
        for s, ts, e in zip(states, stamps, table.column("episode_index").to_pylist(), strict=True):
            rec = episodes.setdefault(int(e), ([], [], str(f)))
            rec[0].append(s)
            rec[1].append(ts)
    demos = []
    for e in sorted(episodes):
        states, stamps, src = episodes[e]
        where = f"{src}: episode {e}"
        arr = np.asarray(states, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != dim:
            raise DemoError(f"{where}: observation.state rows have shape {arr.shape[1:]}, expected [{dim}]")
        demos.append(_demo(f"episode_{e:06d}", src, np.asarray(stamps, dtype=np.float64), arr[:, idx], None,
                           min_samples, where))
    return demos


def load_joint_demos(path: Path, fmt: str = "auto", *, topic: str = "/joint_states", split_gap: float = 1.0,
                     rate_hz: float | None = None, state_joints: Sequence[int] | None = None,
                     min_samples: int = 2) -> list[RawDemo]:
    """Joint-space demonstrations from ``path`` in ``fmt`` (:func:`detect_format` for ``auto``).

    Every loader returns :class:`~rmpcli.demos.loaders.RawDemo` s as the CSV loader does: ``x`` (T, 7)
    rad, the Panda's joints 1-7 in order; ``t`` (T,) s from the first sample (strictly increasing:
    irregular sampling is fine, preprocessing resamples); ``extra["fingers"]`` (T, 2) m (NaN when not
    recorded); ``extra["record_on"]`` all True. Bad input raises :class:`~rmpcli.errors.DemoError`, one
    line naming the file and the topic / episode / message.
    """
    from rmpcli.demos.loaders import load_demo_folder

    if fmt not in FORMATS:
        raise DemoError(f"task.format={fmt!r} is not valid; use {', '.join(FORMATS)}")
    fmt = detect_format(path) if fmt == "auto" else fmt
    if fmt == "csv":
        return load_demo_folder(Path(path), "franka", min_samples=min_samples)
    if fmt == "rosbag":
        return load_rosbags(Path(path), topic=topic, split_gap=split_gap, min_samples=min_samples)
    if fmt == "robomimic":
        return load_robomimic(Path(path), rate_hz=rate_hz, min_samples=min_samples)
    return load_lerobot(Path(path), state_joints=state_joints, min_samples=min_samples)
