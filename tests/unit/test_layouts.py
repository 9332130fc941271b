"""The artifact kinds' one declaration (rmpcli/io/kind_tables.py): docs/artifacts.md's tables are its
rendering, and the check (rmpcli/io/kinds.py) finds each way a tree can break it — a missing path at
any depth, an empty group, a row that applies only to some artifacts, another dtype, another shape,
a symbol whose sizes disagree, a dataset nobody documented — on small trees built by hand here.
Every artifact the pipeline writes passes it strictly: the writer checks each one
(rmpcli/io/h5write.py), so every stage test exercises that; test_cli_lasa also checks a run's files
afterwards."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_names

from rmpcli.errors import ArtifactError
from rmpcli.io import Artifact, read_artifact, write_artifact
from rmpcli.io.kind_tables import KINDS
from rmpcli.io.kinds import DTYPES, layout_error, render_table, rewrite_doc


def _size(symbol: str, value: int) -> re.Pattern:
    """A layout symbol's size as a message states it (``T = 4``)."""
    return re.compile(rf"\b{symbol} ?= ?{value}\b")


DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "artifacts.md"


def test_the_doc_tables_are_the_declarations_rendering():
    doc = DOC_PATH.read_text()
    assert rewrite_doc(doc, KINDS) == doc, "docs/artifacts.md differs from rmpcli/io/kind_tables.py: run " \
        "`python -m rmpcli.io docs/artifacts.md`"
    # each kind's table sits in that kind's own section, and shows every row
    for name, kind in KINDS.items():
        section = doc.split(f"\n## {name}\n", 1)[1].split("\n## ", 1)[0]
        assert render_table(kind) in section
        assert all(f"| `{e.path}` |" in section for e in kind.entries)


def test_every_declaration_is_well_formed():
    for kind in KINDS.values():
        paths = [e.path for e in kind.entries]
        assert len(paths) == len(set(paths)), kind.name
        for e in kind.entries:
            assert e.dtype in DTYPES, (kind.name, e.path)
            assert e.when in ("", "optional") or e.when in kind.when, (kind.name, e.path, e.when)
            assert e.doc and all(isinstance(d, int) or d == "*" or d.replace("+1", "").isalpha() for d in e.shape)
            assert e.dtype != "str" or len(e.shape) <= 1


def _potential(m: int = 2, T: int = 4, subtasks=("a", "b")) -> tuple[dict, dict]:
    data = {"subtasks": {s: {"centers": np.zeros((T, m)), "biases": np.zeros(T), "tilt": np.zeros(m)}
                         for s in subtasks}}
    attrs = {"task": "t", "subtasks": list(subtasks), "fit": {}, "certificate": {}}
    return data, attrs


def test_a_complete_tree_passes_and_each_gap_is_named():
    kind = KINDS["potential"]
    data, attrs = _potential()
    assert layout_error(kind, data, attrs, strict=True) is None
    del data["subtasks"]["b"]["tilt"]
    assert_names(layout_error(kind, data, attrs), "/data/subtasks/b/tilt")
    data["subtasks"] = {}
    assert_names(layout_error(kind, data, attrs), "/data/subtasks/<s>", "empty")
    data, attrs = _potential()
    del attrs["fit"]
    assert_names(layout_error(kind, data, attrs), "attribute", "'fit'")
    data, attrs = _potential()
    data["subtasks"]["a"]["tilt"] = {"x": np.zeros(2)}
    assert_names(layout_error(kind, data, attrs), "/data/subtasks/a/tilt", "group", "dataset")  # found, layout
    data["subtasks"] = np.zeros(3)
    assert_names(layout_error(kind, data, attrs), "/data/subtasks", "dataset", "group")


def test_dtypes_and_shapes_are_checked_with_their_symbols():
    kind = KINDS["potential"]
    data, attrs = _potential()
    data["subtasks"]["a"]["biases"] = np.zeros(4, dtype=np.int64)
    assert_names(layout_error(kind, data, attrs), "/data/subtasks/a/biases", "int64", "float")  # found, layout
    data, attrs = _potential()
    data["subtasks"]["a"]["biases"] = np.zeros(5)  # T is 4 in this subtask's centers
    assert_names(layout_error(kind, data, attrs), "/data/subtasks/a/biases", "(5,)", "(T,)", _size("T", 4))
    data, attrs = _potential()
    data["subtasks"]["a"]["tilt"] = np.zeros((2, 1))
    assert_names(layout_error(kind, data, attrs), "/data/subtasks/a/tilt", "(2, 1)", "(m,)")
    # symbols under a placeholder are per key: another subtask may have another m and T
    data, attrs = _potential()
    data["subtasks"]["b"] = _potential(m=3, T=7)[0]["subtasks"]["a"]
    assert layout_error(kind, data, attrs) is None
    # a global symbol (K demos) must agree everywhere, K+1 included
    demos = KINDS["demos"]
    names = np.array(["d0", "d1", "d2"])
    assert_names(_demos_error(demos, names, duration=np.ones(4)), "duration", "(4,)", "(K,)", _size("K", 3))
    assert _demos_error(demos, names) is None
    assert_names(_demos_error(demos, names, offsets=np.array([0, 2, 4])), "offsets", "(3,)", "(K+1,)", _size("K", 3))
    # a fixed size
    pol = KINDS["policy"]
    assert_names(layout_error(pol, {"urdf": "<robot/>", "default_object_pose": np.eye(3),
                                    "object_poses": np.zeros((1, 4, 4)), "start_q": np.zeros((1, 7))},
                              {"task": "t", "spec": {}, "robot": {}, "learned": {}, "certificates": {}, "leaves": []}),
                 "/data/default_object_pose", "(3, 3)", "(4, 4)")


def _demos_error(kind, names, duration=None, offsets=None) -> str | None:
    K, n = len(names), 2
    sub = {"x": np.zeros((K * n, 2)), "v": np.zeros((K * n, 2)), "u": np.zeros((K * n, 2)), "t": np.zeros(K * n),
           "offsets": np.arange(0, K * n + 1, n) if offsets is None else offsets, "shift": np.zeros((K, 2)),
           "raw_x": np.zeros((9, 2)), "raw_t": np.zeros(9), "raw_offsets": np.array([0, 3, 6, 9]),
           "path_length": np.ones(K), "used": np.ones(K, dtype=bool), "goal": np.zeros(2)}
    data = {"demo_names": names, "duration": np.ones(K) if duration is None else duration, "speed": np.ones(K),
            "path_length": np.ones(K), "n_static_start": np.zeros(K, dtype=np.int64),
            "n_static_end": np.zeros(K, dtype=np.int64), "static_threshold": np.zeros((K, 2)), "subtasks": {"x": sub}}
    attrs = {"task": "t", "units": "mm", "subtasks": ["x"], "dim": 2, "robot": "point", "sources": []}
    return layout_error(kind, data, attrs, strict=True)


def test_rows_for_some_artifacts_apply_where_their_attribute_says():
    metric = KINDS["metric"]
    sub = {"loss_history": np.zeros(3)}
    data = {"subtasks": {"a": dict(sub), "b": dict(sub)}}
    base = {"task": "t", "subtasks": ["a", "b"], "fit": {}, "certificate": {}}
    ident = {"a": {"type": "identity"}, "b": {"type": "identity"}}
    assert layout_error(metric, data, {**base, "architecture": ident}) is None
    # a network metric's subtask needs its layers and input normalisation; an identity one does not
    arch = {"a": {"type": "identity"}, "b": {"type": "cholesky_mlp"}}
    assert_names(layout_error(metric, data, {**base, "architecture": arch}), "/data/subtasks/b/layers")
    layer = {"weight": np.zeros((4, 2), np.float32), "bias": np.zeros(4, np.float32)}
    data["subtasks"]["b"].update(layers={"00": layer}, shift=np.zeros(2, np.float32), scale=np.float64(1.0))
    assert layout_error(metric, data, {**base, "architecture": arch}, strict=True) is None
    data["subtasks"]["b"]["layers"]["01"] = {"weight": np.zeros((4, 2))}  # float64, and no bias
    assert_names(layout_error(metric, data, {**base, "architecture": arch}), "/data/subtasks/b/layers/01/weight",
                 "float64", "float32")
    # the path loss's histories, per subtask whose fit says loss=path
    del data["subtasks"]["b"]["layers"]["01"]
    fit = {"a": {"loss": "direction"}, "b": {"loss": "path"}}
    assert_names(layout_error(metric, data, {**base, "architecture": arch, "fit": fit}),
                 "/data/subtasks/b/path_loss_history")
    # a row with no placeholder of its condition's group is required once (a policy's fine_tune/ histories)
    pol = KINDS["policy"]
    demos = {"duration": np.ones(2), "goal_shift": {"g": np.zeros(3)},
             "frame_point": {"x": np.zeros((10, 3)), "offsets": np.array([0, 5, 10])}}
    pdata = {"urdf": "<robot/>", "default_object_pose": np.eye(4), "object_poses": np.zeros((2, 4, 4)),
             "start_q": np.zeros((2, 7)), "learned": {"g": {"centers": np.zeros((5, 3)), "biases": np.zeros(5),
                                                           "tilt": np.zeros(3), "goal_shift": np.zeros(3)}},
             "demos": demos}
    pattrs = {"task": "t", "spec": {}, "robot": {}, "learned": {"g": {"metric_arch": "identity"}},
              "certificates": {}, "leaves": ["g"]}
    assert layout_error(pol, pdata, pattrs) is None
    assert_names(layout_error(pol, pdata, {**pattrs, "fine_tune": {"kept": False}}), "/data/fine_tune")
    # every policy holds the demos' facts simulate reads, a hand-designed tree's (no learned leaf) too
    hand = {k: v for k, v in pdata.items() if k != "learned"}
    assert layout_error(pol, hand, {**pattrs, "learned": {}}) is None
    assert_names(layout_error(pol, {k: v for k, v in hand.items() if k != "demos"}, {**pattrs, "learned": {}}),
                 "/data/demos")


def test_strict_refuses_an_undocumented_dataset_or_group():
    kind = KINDS["potential"]
    data, attrs = _potential()
    data["subtasks"]["a"]["extra"] = np.zeros(1)
    assert layout_error(kind, data, attrs) is None  # a reader tolerates it
    assert_names(layout_error(kind, data, attrs, strict=True), "/data/subtasks/a/extra", "'potential'")
    data, attrs = _potential()
    data["notes"] = {"x": np.zeros(1)}
    assert_names(layout_error(kind, data, attrs, strict=True), "/data/notes/", "'potential'")


def test_the_writer_and_the_reader_hold_to_the_layout(tmp_path: Path):
    data, attrs = _potential()
    good = Artifact("potential", 1, attrs, data, {"seed": 0})
    path = write_artifact(tmp_path / "p.h5", good)
    assert read_artifact(path, "potential").data["subtasks"]["a"]["tilt"].shape == (2,)
    bad = Artifact("potential", 1, attrs, {"subtasks": {"a": {**data["subtasks"]["a"], "tilt": np.zeros(3)}}}, {})
    with pytest.raises(ValueError) as err:
        write_artifact(tmp_path / "q.h5", bad)
    assert_names(err.value, "/data/subtasks/a/tilt", "(3,)", "(m,)")
    assert not (tmp_path / "q.h5").exists() and not list(tmp_path.glob(".*.tmp"))
    # a file written by another tool with that layout is refused on read in one line
    write_artifact(tmp_path / "q.h5", bad, layout=False)
    with pytest.raises(ArtifactError) as err:
        read_artifact(tmp_path / "q.h5", "potential")
    assert_names(err.value, tmp_path / "q.h5", "/data/subtasks/a/tilt", "(3,)", "(m,)", _size("m", 2),
                 "rmp fit-potential --force")


def _policy(leaves: dict[str, int], arch: str = "identity", demos: bool = True) -> tuple[dict, dict]:
    data = {"urdf": "<robot/>", "default_object_pose": np.eye(4), "object_poses": np.zeros((2, 4, 4)),
            "start_q": np.zeros((2, 7)),
            "learned": {n: {"centers": np.zeros((T, 3)), "biases": np.zeros(T), "tilt": np.zeros(3),
                            "goal_shift": np.zeros(3)} for n, T in leaves.items()}}
    if demos:
        data["demos"] = {"duration": np.ones(2), "goal_shift": {n: np.zeros(3) for n in leaves},
                         "frame_point": {"x": np.zeros((6, 3)), "offsets": np.array([0, 3, 6])}}
    attrs = {"task": "t", "spec": {}, "robot": {}, "certificates": {}, "leaves": list(leaves),
             "learned": {n: {"metric_arch": {"type": arch}, "warp": "none"} for n in leaves}}
    return data, attrs


def test_a_rows_symbols_are_per_key_also_where_a_condition_picks_the_key():
    """Two learned leaves may have potentials of different lengths T (a row required because the
    attributes say the leaf is learned); a network metric's layers are checked for the leaves whose
    stored architecture says so, and only there."""
    pol = KINDS["policy"]
    data, attrs = _policy({"g": 5, "h": 8})
    assert layout_error(pol, data, attrs, strict=True) is None
    data, attrs = _policy({"g": 5, "h": 8}, arch="cholesky_mlp")
    assert_names(layout_error(pol, data, attrs), "/data/learned/g/metric")
    layer = {"00": {"weight": np.zeros((4, 3), np.float32), "bias": np.zeros(4, np.float32)}}
    for n in ("g", "h"):
        data["learned"][n]["metric"] = {"layers": layer, "shift": np.zeros(3, np.float32), "scale": np.float64(1)}
    assert layout_error(pol, data, attrs, strict=True) is None
    attrs["learned"]["h"]["metric_arch"]["type"] = "identity"  # h's network is then undocumented
    assert_names(layout_error(pol, data, attrs, strict=True), "/data/learned/h/metric/", "'policy'")
    # per key also under a condition: two warps with different numbers of centres
    metric = KINDS["metric"]
    warp = {s: {"loss_history": np.zeros(2), "warp": {"centers": np.zeros((W, 3)), "weights": np.zeros((W, 3)),
                                                      "length": np.float64(0.1)}} for s, W in (("a", 4), ("b", 6))}
    attrs_m = {"task": "t", "subtasks": ["a", "b"], "fit": {}, "certificate": {},
               "architecture": {"a": {"type": "identity"}, "b": {"type": "identity"}},
               "warp": {"a": {"type": "residual"}, "b": {"type": "residual"}}}
    assert layout_error(metric, {"subtasks": warp}, attrs_m, strict=True) is None
    warp["b"]["warp"]["weights"] = np.zeros((5, 3))
    assert_names(layout_error(metric, {"subtasks": warp}, attrs_m), "/data/subtasks/b/warp/weights", "(5, 3)",
                 "(W, m)", _size("W", 6))


def test_a_symbol_of_a_row_without_placeholder_holds_under_every_key():
    """A demos artifact's N (resampled points) is the joints' and every subtask's."""
    demos = KINDS["demos"]
    names = np.array(["d0", "d1", "d2"])
    assert _demos_error(demos, names) is None
    K, n = 3, 2
    sub = {"x": np.zeros((K * n, 3)), "v": np.zeros((K * n, 3)), "u": np.zeros((K * n, 3)), "t": np.zeros(K * n),
           "offsets": np.arange(0, K * n + 1, n), "shift": np.zeros((K, 3)), "raw_x": np.zeros((9, 3)),
           "raw_t": np.zeros(9), "raw_offsets": np.array([0, 3, 6, 9]), "path_length": np.ones(K),
           "used": np.ones(K, dtype=bool), "goal": np.zeros(3)}
    data = {"demo_names": names, "duration": np.ones(K), "speed": np.ones(K), "path_length": np.ones(K),
            "n_static_start": np.zeros(K, dtype=np.int64), "n_static_end": np.zeros(K, dtype=np.int64),
            "static_threshold": np.zeros((K, 2)), "subtasks": {"g": sub},
            "joints": {"q": np.zeros((K * n, 7)), "offsets": np.arange(0, K * n + 1, n), "raw_q": np.zeros((9, 7)),
                       "raw_offsets": np.array([0, 3, 6, 9])}, "T_base_object": np.zeros((K, 4, 4)),
            "grasp": {"group": np.zeros(K, dtype=np.int64), "swapped": np.zeros(K, dtype=bool)}}
    attrs = {"task": "t", "units": "m", "subtasks": ["g"], "dim": 3, "robot": "panda", "sources": []}
    assert layout_error(demos, data, attrs, strict=True) is None
    data["joints"]["q"] = np.zeros((4, 7))
    assert_names(layout_error(demos, data, attrs), "/data/subtasks/g/x", "(6, 3)", "(N, m)", _size("N", 4))


def test_strict_refuses_a_row_whose_condition_does_not_hold_and_reads_accept_old_empty_names():
    ro = KINDS["rollouts"]
    data = {"t": np.zeros(4), "demo_index": np.zeros(2, dtype=np.int64), "horizon": np.ones(2),
            "stop_reason": np.array(["timeout", "timeout"]),
            "subtasks": {"x": {"x": np.zeros((2, 4, 2)), "xd": np.zeros((2, 4, 2)), "energy": np.zeros((2, 4))}}}
    attrs = {"task": "t", "subtasks": ["x"], "units": "mm", "robot": "point", "space": "subtask", "dt": 0.01}
    assert layout_error(ro, data, attrs, strict=True) is None
    data["q"] = np.zeros(99)  # a robot rollout's row in a point rollout
    assert_names(layout_error(ro, data, attrs, strict=True), "/data/q", "'rollouts'")
    # an empty contact list written by rmpcli before December 20 2026 (bytes) still reads
    from rmpcli.io.kinds import _dtype_ok

    assert _dtype_ok(np.zeros(0, dtype="S1"), "str") and not _dtype_ok(np.zeros(2, dtype="S1"), "str")
    kind = KINDS["potential"]
    d, a = _potential()
    d["subtasks"]["a"]["tilt"] = [0.0, 0.0]  # a list, not an array: named, not a crash
    assert_names(layout_error(kind, d, a), "/data/subtasks/a/tilt", "list", "float")

