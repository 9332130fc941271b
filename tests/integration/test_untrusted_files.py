"""A ``policy.h5`` from someone else is data, never a door: crafted copies of a real policy (a smoke
drawer run) are refused in one line by ``rmpcli.load_policy`` and by ``rmp simulate`` — an external
link to another file, a soft link, a virtual dataset, a filtered dataset, a dataset claiming 74 GiB,
NaN in the numbers — before anything is followed or allocated."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import assert_names
from test_cli_lasa import _user_error, rmp

import rmpcli
from rmpcli.errors import ArtifactError

pytestmark = pytest.mark.sim

POSE = "data/default_object_pose"


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("untrusted") / "drawer"
    res = rmp("run", "task=drawer_closing", "profile=smoke", "simulate.max_starts=1", "--run-dir", str(d),
              "--no-report", "-q")
    assert res.returncode == 0, res.stderr[-3000:]
    return d


def _external(f: h5py.File, other: Path) -> None:
    with h5py.File(other, "w") as g:
        g["pose"] = np.eye(4)
    del f[POSE]
    f[POSE] = h5py.ExternalLink(str(other), "/pose")


def _soft(f: h5py.File, other: Path) -> None:
    f["data/elsewhere"] = f[POSE][()]
    del f[POSE]
    f[POSE] = h5py.SoftLink("/data/elsewhere")


def _virtual(f: h5py.File, other: Path) -> None:
    with h5py.File(other, "w") as g:
        g["pose"] = np.eye(4)
    layout = h5py.VirtualLayout(shape=(4, 4), dtype="f8")
    layout[:] = h5py.VirtualSource(str(other), "pose", shape=(4, 4))
    del f[POSE]
    f.create_virtual_dataset(POSE, layout)


def _filtered(f: h5py.File, other: Path) -> None:
    del f[POSE]
    f.create_dataset(POSE, data=np.eye(4), compression="gzip")


def _huge(f: h5py.File, other: Path) -> None:  # chunked and never written: the file stays small
    del f["data/start_q"]
    f.create_dataset("data/start_q", shape=(100_000, 100_000), dtype="f8", chunks=(100, 100))


def _nan(f: h5py.File, other: Path) -> None:
    b = f["data/learned/gripper/biases"]
    v = b[()]
    v[3] = np.nan
    b[...] = v


CASES = {  # the dataset, what is wrong with it (and where it points, its size against the limit)
    "external link": (_external, ["/data/default_object_pose", "external", "other.h5"]),
    "soft link": (_soft, ["/data/default_object_pose", "soft", "/data/elsewhere"]),
    "virtual dataset": (_virtual, ["/data/default_object_pose", "virtual"]),
    "filtered dataset": (_filtered, ["/data/default_object_pose", "filtered"]),
    "huge dataset": (_huge, ["/data/start_q", "74.5 GiB", "(100000, 100000)", "1 GiB"]),
    "NaN in the numbers": (_nan, ["data/learned/gripper/biases", "NaN"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_crafted_policy_is_refused_in_one_line(case: str, run: Path, tmp_path: Path):
    craft, parts = CASES[case]
    src = run / "05_build_tree/policy.h5"
    bad = tmp_path / "policy.h5"
    shutil.copy(src, bad)
    with h5py.File(bad, "a") as f:
        craft(f, tmp_path / "other.h5")
    with pytest.raises(ArtifactError) as err:
        rmpcli.load_policy(bad)
    assert_names(err.value, bad, *parts)
    if case not in ("external link", "NaN in the numbers"):  # the command's path is the same for every case
        return
    # through the command: the run's policy replaced by the crafted one, the previous rollouts kept
    other_run = tmp_path / "run"
    shutil.copytree(run, other_run)
    shutil.copy(bad, other_run / "05_build_tree/policy.h5")
    before = (other_run / "06_simulate/rollouts.h5").read_bytes()
    line = _user_error(rmp("simulate", "task=drawer_closing", "profile=smoke", "simulate.max_starts=1",
                           "--run-dir", str(other_run), "--force", "--allow-stale", "-q"))
    assert_names(line, other_run / "05_build_tree/policy.h5", *parts)
    assert (other_run / "06_simulate/rollouts.h5").read_bytes() == before
