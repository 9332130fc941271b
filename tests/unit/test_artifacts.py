"""Unit tests for rmpcli.io (HDF5 artifacts, provenance, atomic writes)."""

from __future__ import annotations

import hashlib
import json
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from datetime import datetime
from pathlib import Path

import h5py  # tests may craft foreign/corrupt files directly
import numpy as np
import pytest
from helpers import assert_names
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import rmpcli
import rmpcli.io.artifacts as artifacts_mod
import rmpcli.io.atomic as atomic_mod
import rmpcli.io.h5write as h5write_mod
import rmpcli.io.provenance as provenance_mod
from rmpcli.errors import ArtifactError, OutputExistsError, RmpError
from rmpcli.io import (
    KIND_PRODUCER,
    SCHEMA_VERSION,
    Artifact,
    array_digest,
    ensure_outputs_free,
    make_provenance,
    read_artifact,
    sha256_file,
    write_artifact,
    write_json_atomic,
    write_text_atomic,
)

# These tests are of the container (any tree of arrays and strings round trips); each kind's own
# layout is checked by tests/unit/test_layouts.py, so they write and read with layout=False.
_write_any, _read_any = write_artifact, read_artifact


def write_artifact(path, art, **kw):  # noqa: F811
    return _write_any(path, art, layout=False, **kw)


def read_artifact(path, kind, **kw):  # noqa: F811
    return _read_any(path, kind, layout=False, **kw)

# ----------------------------------------------------------------------------- helpers


def _tmp_files(folder: Path) -> list[Path]:
    return sorted(folder.glob(".*.tmp"))


def _sample_data() -> dict:
    """A nested data tree covering every supported value type."""
    rng = np.random.default_rng(0)
    return {
        "x": rng.normal(size=(4, 3)),  # float64 (4, 3)
        "x32": rng.normal(size=(5,)).astype(np.float32),
        "idx": np.arange(7, dtype=np.int32),
        "big_int": np.array([2**62, -(2**62)], dtype=np.int64),
        "u8": np.array([0, 255], dtype=np.uint8),
        "mask": np.array([True, False, True]),
        "cplx": np.array([1 + 2j, -3j]),
        "empty1": np.zeros((0,)),
        "empty2": np.zeros((0, 3), dtype=np.float32),
        "scalar0d": np.array(2.5),
        "name": "LASA/Angle – ünïcode",
        "empty_str": "",
        "labels": np.array(["a", "bb", ""], dtype="U7"),
        "raw": np.array([b"ab", b"c"]),
        "py_float": 1.25,  # python scalars become 0-d arrays
        "py_int": 3,
        "py_bool": True,
        "groups": {
            "deeper": {"leaf": np.ones((2, 2, 2)), "note": "deep"},
            "empty_group": {},
            "z_first": np.array([1.0]),
            "a_second": np.array([2.0]),
        },
    }


def _artifact(kind: str = "demos", data: dict | None = None, **kw) -> Artifact:
    return Artifact(
        kind=kind,
        schema_version=kw.pop("schema_version", SCHEMA_VERSION[kind]),
        attrs=kw.pop("attrs", {"n_demos": 3, "dt": 0.01, "names": ["a", "b"], "nested": {"k": None}}),
        data=_sample_data() if data is None else data,
        provenance=kw.pop("provenance", {"config_yaml": "seed: 0\n", "seed": 0, "inputs": {}}),
    )


def _assert_tree_equal(got: dict, want: dict, where: str = "data") -> None:
    assert list(got) == list(want), f"{where}: keys/order differ"
    for k, w in want.items():
        g = got[k]
        if isinstance(w, dict):
            assert isinstance(g, dict), f"{where}/{k}"
            _assert_tree_equal(g, w, f"{where}/{k}")
        elif isinstance(w, str):
            assert isinstance(g, str) and g == w, f"{where}/{k}"
        else:
            w = np.asarray(w)
            assert isinstance(g, np.ndarray), f"{where}/{k}: {type(g)}"
            assert g.dtype == w.dtype, f"{where}/{k}: {g.dtype} != {w.dtype}"
            assert g.shape == w.shape, f"{where}/{k}"
            np.testing.assert_array_equal(g, w)


# ---------------------------------------------------------------------------- round trip


def test_round_trip_nested(tmp_path: Path) -> None:
    src = tmp_path / "inputs.txt"
    src.write_text("hello\n")
    big_yaml = "".join(f"key_{i}: {i}  # padding padding padding\n" for i in range(4000))
    assert len(big_yaml) > 100_000
    prov = make_provenance(big_yaml, [src], seed=42)
    art = _artifact(provenance=prov)
    out = write_artifact(tmp_path / "a.h5", art)
    assert out == tmp_path / "a.h5"

    back = read_artifact(out, "demos")
    assert back.kind == "demos" and back.schema_version == SCHEMA_VERSION["demos"]
    assert back.path == out
    assert back.attrs == art.attrs
    assert back.provenance == prov
    assert back.provenance["config_yaml"] == big_yaml
    _assert_tree_equal(back.data, _artifact().data)
    assert array_digest(back) == array_digest(art)
    assert _tmp_files(tmp_path) == []


def test_layout_on_disk(tmp_path: Path) -> None:
    write_artifact(tmp_path / "a.h5", _artifact("metric", {"w": np.eye(2), "s": "x"}))
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert f.attrs["kind"] == "metric"
        assert int(f.attrs["schema_version"]) == SCHEMA_VERSION["metric"]
        assert f.attrs["rmpcli_version"] == rmpcli.__version__
        assert json.loads(f.attrs["attrs_json"])["n_demos"] == 3
        assert f["provenance/config_yaml"].asstr()[()] == "seed: 0\n"  # dataset, not attribute
        assert f["provenance/config_yaml"].attrs["encoding"] == "text"
        assert json.loads(f["provenance/seed"].asstr()[()]) == 0
        assert f["data/w"].dtype == np.float64 and f["data/w"].compression is None
        assert f["data/s"].asstr()[()] == "x"


def test_attrs_numpy_values_become_json(tmp_path: Path) -> None:
    art = _artifact(attrs={"n": np.int64(3), "v": np.array([1.5, 2.0]), "f": np.float32(0.5)})
    write_artifact(tmp_path / "a.h5", art)
    assert read_artifact(tmp_path / "a.h5", "demos").attrs == {"n": 3, "v": [1.5, 2.0], "f": 0.5}


def test_identical_content_gives_identical_bytes(tmp_path: Path) -> None:
    """No HDF5 timestamps: reruns differ only where provenance differs."""
    art = _artifact()
    write_artifact(tmp_path / "a.h5", art)
    time.sleep(1.05)  # HDF5 object times have 1 s resolution
    write_artifact(tmp_path / "b.h5", art)
    assert (tmp_path / "a.h5").read_bytes() == (tmp_path / "b.h5").read_bytes()


nested_arrays = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.uint16, np.bool_]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4),
)
keys = st.text(
    alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="/\0"), min_size=1, max_size=8
).filter(lambda k: k not in (".", ".."))
trees = st.recursive(
    nested_arrays | st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\0")),
    lambda children: st.dictionaries(keys, children, max_size=4),
    max_leaves=8,
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=st.dictionaries(keys, trees, max_size=4))
def test_round_trip_property(tree: dict) -> None:
    with tempfile.TemporaryDirectory() as d:
        art = Artifact("nominal", 1, {}, tree, {})
        back = read_artifact(write_artifact(Path(d) / "p.h5", art), "nominal")
        _assert_tree_equal(back.data, tree)
        assert array_digest(back) == array_digest(art)


# -------------------------------------------------------------------------- provenance


def test_make_provenance_fields(tmp_path: Path) -> None:
    f1 = tmp_path / "one.bin"
    f1.write_bytes(b"\x00\x01" * 1000)
    folder = tmp_path / "folder"
    (folder / "sub").mkdir(parents=True)
    (folder / "sub" / "x.txt").write_text("x")
    prov = make_provenance("a: 1\n", [f1, folder], seed=7)
    assert prov["config_yaml"] == "a: 1\n"
    assert prov["inputs"][str(f1)] == hashlib.sha256(f1.read_bytes()).hexdigest() == sha256_file(f1)
    assert len(prov["inputs"][str(folder)]) == 64
    assert prov["seed"] == 7 and prov["package_version"] == rmpcli.__version__
    assert isinstance(prov["git_commit"], str) and prov["git_commit"]
    assert datetime.fromisoformat(prov["created_utc"]).utcoffset().total_seconds() == 0
    assert prov["python"].count(".") == 2
    json.dumps({k: v for k, v in prov.items() if k != "config_yaml"})  # JSON-serialisable
    assert make_provenance("", [], None)["seed"] is None


def test_make_provenance_missing_input(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError) as exc:
        make_provenance("", [tmp_path / "nope.csv"], 0)
    assert_names(exc.value, tmp_path / "nope.csv")


def test_git_commit_never_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*a, **k):
        raise OSError("git not installed")

    monkeypatch.setattr(provenance_mod.subprocess, "run", boom)
    assert provenance_mod.git_commit() == "unknown"


def test_git_commit_dirty_suffix(monkeypatch: pytest.MonkeyPatch) -> None:
    sha = "a" * 40
    outputs = {"rev-parse": (0, sha + "\n"), "ls-files": (0, "__init__.py\n"), "status": (0, " M x.py\n")}

    def fake(args, cwd, timeout):
        rc, out = outputs[args[0]]
        return subprocess.CompletedProcess(args, rc, out, "")

    monkeypatch.setattr(provenance_mod, "_run_git", fake)
    assert provenance_mod.git_commit() == sha + "-dirty"
    outputs["status"] = (0, "")
    assert provenance_mod.git_commit() == sha
    outputs["ls-files"] = (1, "")  # package not tracked by that repository
    assert provenance_mod.git_commit() == "unknown"


# ------------------------------------------------------------------- refusing / forcing


def test_refuses_overwrite_without_force(tmp_path: Path) -> None:
    p = tmp_path / "a.h5"
    write_artifact(p, _artifact())
    before = p.read_bytes()
    with pytest.raises(OutputExistsError, match=r"a\.h5.*--force"):
        write_artifact(p, _artifact("demos", {"v": np.zeros(2)}))
    assert p.read_bytes() == before
    write_artifact(p, _artifact("demos", {"v": np.zeros(2)}), force=True)
    assert list(read_artifact(p, "demos").data) == ["v"]
    assert _tmp_files(tmp_path) == []


def test_non_force_never_clobbers_a_file_created_meanwhile(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = tmp_path / "a.h5"
    real = h5write_mod._write_tree

    def racing(group, tree, where):
        real(group, tree, where)
        if where == "data":
            p.write_bytes(b"someone else")

    monkeypatch.setattr(h5write_mod, "_write_tree", racing)
    with pytest.raises(OutputExistsError):
        write_artifact(p, _artifact())
    assert p.read_bytes() == b"someone else"
    assert _tmp_files(tmp_path) == []


def test_ensure_outputs_free(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.h5", tmp_path / "b.json", tmp_path / "c.csv"
    a.write_bytes(b"1")
    c.write_bytes(b"3")
    with pytest.raises(OutputExistsError) as exc:
        ensure_outputs_free([a, b, c], force=False)
    msg = str(exc.value)  # several outputs of one run: the folder, the count and one example, on one line
    assert_names(msg.replace(str(tmp_path), "<tmp>"), "<tmp>", re.compile(r"\b2\b"), "a.h5", "--force")
    assert "c.csv" not in msg and len(msg) < 250
    with pytest.raises(OutputExistsError) as exc:  # one output: named in full
        ensure_outputs_free([b, c], force=False)
    assert_names(exc.value, c, "--force")
    ensure_outputs_free([a, b, c], force=True)
    ensure_outputs_free([b], force=False)
    with pytest.raises(ArtifactError, match="directory"):
        ensure_outputs_free([tmp_path], force=True)


def test_creates_parent_folders(tmp_path: Path) -> None:
    p = tmp_path / "x" / "y" / "a.h5"
    write_artifact(p, _artifact())
    assert read_artifact(p, "demos").kind == "demos"


# --------------------------------------------------------------------------- atomicity


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.array([1, "a"], dtype=object), "object"),
        ([1.0, 2.0], "list"),
        (np.array(["2020-01-01"], dtype="datetime64[D]"), "datetime64"),
        ("nul\0char", "NUL"),
        (b"raw bytes", "bytes"),
        (np.ma.masked_array([1.0, 2.0], mask=[0, 1]), "masked"),
    ],
)
def test_unsupported_value_deep_in_data_leaves_old_file(tmp_path: Path, bad, match: str) -> None:
    p = tmp_path / "a.h5"
    write_artifact(p, _artifact())
    before = p.read_bytes()
    data = _sample_data()
    data["groups"]["deeper"]["bad"] = bad
    with pytest.raises(ArtifactError) as exc:
        write_artifact(p, _artifact(data=data), force=True)
    assert_names(exc.value, "data/groups/deeper/bad", match)
    assert p.read_bytes() == before
    assert _tmp_files(tmp_path) == []


@pytest.mark.parametrize("key", ["a/b", "", ".", 3])
def test_bad_keys_rejected(tmp_path: Path, key) -> None:
    with pytest.raises(ArtifactError, match="key"):
        write_artifact(tmp_path / "a.h5", _artifact(data={"g": {key: np.zeros(1)}}))
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_write_leaves_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "a.h5"
    write_artifact(p, _artifact())
    before = p.read_bytes()
    real = h5write_mod._write_dataset
    calls = {"n": 0}

    def flaky(group, name, value):
        calls["n"] += 1
        if calls["n"] == 5:
            raise RuntimeError("disk on fire")
        real(group, name, value)

    monkeypatch.setattr(h5write_mod, "_write_dataset", flaky)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_artifact(p, _artifact(data={f"d{i}": np.full(10, i) for i in range(10)}), force=True)
    assert calls["n"] == 5
    assert p.read_bytes() == before
    assert _tmp_files(tmp_path) == []


def test_failure_at_rename_leaves_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "a.h5"
    write_artifact(p, _artifact())
    before = p.read_bytes()

    def no_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic_mod.os, "replace", no_replace)  # the module that renames into place
    with pytest.raises(ArtifactError) as exc:
        write_artifact(p, _artifact(data={"v": np.ones(3)}), force=True)
    assert "space" in assert_names(exc.value, "a.h5").lower()  # the file and the cause (errno 28)
    assert p.read_bytes() == before
    assert _tmp_files(tmp_path) == []


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temp_files_removed_on_next_write(tmp_path: Path) -> None:
    p = tmp_path / "we[ird] name.h5"  # glob metacharacters in the name
    dead = tmp_path / f".{p.name}.{_dead_pid()}.0123abcd.tmp"
    mine_leftover = tmp_path / f".{p.name}.{os.getpid()}.deadbeef.tmp"
    live = tmp_path / f".{p.name}.{os.getppid()}.89abcdef.tmp"  # a running process: concurrent writer
    other_artifact = tmp_path / f".{p.name}.bak.1.0123abcd.tmp"  # temp of "we[ird] name.h5.bak"
    for f in (dead, mine_leftover, live, other_artifact):
        f.write_bytes(b"partial")
    write_artifact(p, _artifact())
    assert not dead.exists() and not mine_leftover.exists()
    assert live.exists() and other_artifact.exists()


_KILL_CHILD = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import numpy as np
    from rmpcli.io import Artifact, write_artifact
    # 200 datasets of 1 MiB (131072 float64 each): ~200 MiB, written one after another
    chunks = {f"c{i:03d}": np.full(1 << 17, float(i)) for i in range(200)}
    art = Artifact("rollouts", 2, {}, {"chunks": chunks}, {})
    print("ready", flush=True)
    while True:
        write_artifact(Path(sys.argv[1]), art, force=True, layout=False)
    """
)


@pytest.mark.skipif(os.name != "posix", reason="needs SIGKILL")
def test_sigkill_during_large_write_keeps_previous_artifact(tmp_path: Path) -> None:
    p = tmp_path / "roll.h5"
    original = _artifact("rollouts", {"q": np.arange(6.0).reshape(2, 3)})
    write_artifact(p, original)
    before = p.read_bytes()

    repo_root = Path(rmpcli.__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(repo_root), os.environ.get("PYTHONPATH", "")]))
    child = subprocess.Popen(
        [sys.executable, "-c", _KILL_CHILD, str(p)], stdout=subprocess.PIPE, env=env, text=True
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        pattern = f".{p.name}.{child.pid}.*.tmp"
        deadline = time.monotonic() + 10
        while True:  # wait until the child is well into writing its temp file (>= 20 MiB of ~200)
            temps = list(tmp_path.glob(pattern))
            if any(t.stat().st_size >= 20 << 20 for t in temps if t.exists()):
                break
            assert child.poll() is None, "writer died on its own"
            assert time.monotonic() < deadline, "writer never started writing"
            time.sleep(0.001)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
        if child.stdout is not None:
            child.stdout.close()
    assert child.returncode == -signal.SIGKILL

    assert p.read_bytes() == before  # the previous artifact is intact ...
    back = read_artifact(p, "rollouts")  # ... and still reads
    np.testing.assert_array_equal(back.data["q"], original.data["q"])
    stale = list(tmp_path.glob(pattern))
    assert len(stale) == 1  # SIGKILL cannot clean up: the next write does

    write_artifact(p, _artifact("rollouts", {"q": np.zeros(1)}), force=True)
    assert _tmp_files(tmp_path) == []


# ------------------------------------------------------------------------------ errors


def test_missing_file_names_producer(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError) as exc:
        read_artifact(tmp_path / "pot.h5", "potential")
    assert_names(exc.value, tmp_path / "pot.h5", "rmp fit-potential")
    with pytest.raises(ArtifactError, match="rmp fit-metric"):
        read_artifact(tmp_path / "x.h5", ("potential", "metric"))
    assert KIND_PRODUCER["rollouts"] == "rmp simulate"


def test_truncated_file(tmp_path: Path) -> None:
    p = tmp_path / "a.h5"
    write_artifact(p, _artifact())
    size = p.stat().st_size
    with open(p, "r+b") as fh:
        fh.truncate(size // 2)
    with pytest.raises(ArtifactError, match="truncated") as exc:
        read_artifact(p, "demos")
    assert str(p) in str(exc.value)


@pytest.mark.parametrize("content", [random.Random(0).randbytes(4096), b"", b"kind: demos\n"],
                         ids=["random_bytes", "empty", "yaml_text"])
def test_not_an_hdf5_file(tmp_path: Path, content: bytes) -> None:
    p = tmp_path / "junk.h5"
    p.write_bytes(content)
    with pytest.raises(ArtifactError) as exc:
        read_artifact(p, "demos")
    assert_names(exc.value, p, "HDF5")


def test_hdf5_but_not_an_rmp_artifact(tmp_path: Path) -> None:
    p = tmp_path / "foreign.h5"
    with h5py.File(p, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(ArtifactError) as exc:
        read_artifact(p, "demos")
    assert_names(exc.value, p, "kind")  # the file, and the attribute every rmp artifact has


def test_directory_is_not_an_artifact(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError, match="directory"):
        read_artifact(tmp_path, "demos")


def test_wrong_kind(tmp_path: Path) -> None:
    p = tmp_path / "m.h5"
    write_artifact(p, _artifact("metric", {"w": np.eye(2)}))
    with pytest.raises(ArtifactError) as exc:
        read_artifact(p, "potential")
    assert_names(exc.value, p, "'metric'", "'potential'")  # what it is, what was expected
    with pytest.raises(ArtifactError) as exc:
        read_artifact(p, ("potential", "policy"))
    assert_names(exc.value, p, "'metric'", "'potential'", "'policy'")
    assert read_artifact(p, ("potential", "metric")).kind == "metric"


def test_newer_schema_version(tmp_path: Path) -> None:
    p = tmp_path / "n.h5"
    write_artifact(p, _artifact("nominal", {"x": np.zeros(2)}, schema_version=3))
    with pytest.raises(ArtifactError) as exc:
        read_artifact(p, "nominal")
    assert_names(exc.value, p, "nominal", "v3", "v1", "upgrade rmpcli")  # its version, ours, what to do


def test_older_schema_version_unsupported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "n.h5"
    write_artifact(p, _artifact("nominal", {"x": np.zeros(2)}))
    monkeypatch.setitem(artifacts_mod.SCHEMA_VERSION, "nominal", 3)
    monkeypatch.setitem(artifacts_mod.MIN_SCHEMA_VERSION, "nominal", 2)
    with pytest.raises(ArtifactError) as exc:
        read_artifact(p, "nominal")
    assert_names(exc.value, p, "nominal", "v1", "v2", "rmp select-nominal")  # its version, the oldest read, redo


def test_errors_are_rmp_errors() -> None:
    assert issubclass(ArtifactError, RmpError) and issubclass(OutputExistsError, RmpError)


def test_unknown_kind_is_a_bug(tmp_path: Path) -> None:
    with pytest.raises(ValueError) as exc:
        write_artifact(tmp_path / "a.h5", Artifact("bogus", 1, {}, {}, {}))
    assert_names(exc.value, "bogus")
    with pytest.raises(ValueError) as exc:
        read_artifact(tmp_path / "a.h5", "bogus")
    assert_names(exc.value, "bogus")


# ------------------------------------------------------------------------------ digest


def test_array_digest(tmp_path: Path) -> None:
    data = _sample_data()
    a1 = _artifact(data=data, provenance={"created_utc": "2025-01-01T00:00:00+00:00"})
    a2 = _artifact(data=_sample_data(), provenance={"created_utc": "2025-06-01T12:34:56+00:00"})
    r1 = read_artifact(write_artifact(tmp_path / "1.h5", a1), "demos")
    r2 = read_artifact(write_artifact(tmp_path / "2.h5", a2), "demos")
    assert array_digest(r1) == array_digest(r2) == array_digest(a1)

    reordered = dict(reversed(list(_sample_data().items())))
    assert array_digest(_artifact(data=reordered)) == array_digest(a1)

    changed = _sample_data()
    changed["groups"]["deeper"]["leaf"][1, 1, 1] += 1e-12
    assert array_digest(_artifact(data=changed)) != array_digest(a1)
    retyped = _sample_data()
    retyped["x32"] = retyped["x32"].astype(np.float64)
    assert array_digest(_artifact(data=retyped)) != array_digest(a1)
    reshaped = _sample_data()
    reshaped["x"] = reshaped["x"].reshape(3, 4)
    assert array_digest(_artifact(data=reshaped)) != array_digest(a1)
    assert array_digest(_artifact(data={"g": {}})) != array_digest(_artifact(data={}))


# ---------------------------------------------------------------------- json / text


def test_write_json_atomic(tmp_path: Path) -> None:
    p = tmp_path / "metrics.json"
    obj = {
        "rmse": np.float64(0.5),
        "per_demo": np.array([1.0, np.nan]),
        "n": np.int32(2),
        "inf": float("inf"),
    }
    write_json_atomic(p, obj, force=False)
    text = p.read_text()
    assert text.endswith("\n") and "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"rmse": 0.5, "per_demo": [1.0, None], "n": 2, "inf": None}
    with pytest.raises(OutputExistsError, match="--force"):
        write_json_atomic(p, {"x": 1}, force=False)
    write_json_atomic(p, {"x": 1}, force=True)
    assert json.loads(p.read_text()) == {"x": 1}
    with pytest.raises(ArtifactError, match="JSON"):
        write_json_atomic(tmp_path / "bad.json", {"x": object()}, force=False)
    assert not (tmp_path / "bad.json").exists()
    assert _tmp_files(tmp_path) == []


def test_write_text_atomic(tmp_path: Path) -> None:
    p = tmp_path / "table.csv"
    write_text_atomic(p, "a,b\r\n1,ü\n", force=False)
    assert p.read_bytes() == "a,b\r\n1,ü\n".encode()
    with pytest.raises(OutputExistsError):
        write_text_atomic(p, "x", force=False)
    write_text_atomic(p, "x", force=True)
    assert p.read_text() == "x"
    assert _tmp_files(tmp_path) == []
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask  # the umask applies, not mkstemp's 0600
