"""The artifact layouts checked on read (rmpcli/io/layouts.py) against docs/artifacts.md, and the check
itself on small trees: a required path missing at any depth, an empty group, a row that applies only
to some artifacts."""

from __future__ import annotations

import re
from pathlib import Path

from rmpcli.io.layouts import REQUIRED, REQUIRED_IF, missing_path

DOC = (Path(__file__).resolve().parents[2] / "docs" / "artifacts.md").read_text()


def _norm(path: str) -> str:
    return "/".join("<*>" if (seg.startswith("<") and seg.endswith(">")) or seg == "NN" else seg
                    for seg in path.split("/"))


def _documented(kind: str) -> set[str]:
    """Every path in the first column of the tables of the doc's ``## kind`` section (its ``###``
    subsections included): ``a/b/x``, ``y`` -> a/b/x, a/b/y; ``{w,b}`` expanded; ``.../y`` and a
    name whose first segment occurs in the first path are placed beside it."""
    section = DOC.split(f"\n## {kind}\n", 1)[1].split("\n## ", 1)[0]
    out: set[str] = set()
    for line in section.splitlines():
        if not line.startswith("| `"):
            continue
        names = re.findall(r"`([^`]+)`", line.split("|")[1])
        first = names[0].split("/")
        for name in names:
            segs = name.split("/")
            if name is names[0]:
                full = segs
            elif segs[0] == "...":
                full = first[:-1] + segs[1:]
            elif segs[0] in first:
                full = first[: first.index(segs[0])] + segs
            else:
                full = first[:-1] + segs
            path = "/".join(full)
            brace = re.search(r"\{([^}]+)\}", path)
            alts = [path[: brace.start()] + a.strip() + path[brace.end():] for a in brace.group(1).split(",")] \
                if brace else [path]
            out.update(_norm(p) for p in alts)
    return out


def test_the_doc_parser_reads_the_tables():
    demos = _documented("demos")
    assert {"demo_names", "subtasks/<*>/raw_t", "joints/raw_offsets", "T_base_object"} <= demos
    assert {"learned/<*>/metric/layers/<*>/bias", "learned/<*>/metric/scale", "demos/frame_point/offsets"} <= \
        _documented("policy")
    assert {"contacts/body", "dynamics/tracking_p99", "objects/<*>/q_final"} <= _documented("rollouts")


def test_every_required_path_is_documented_under_its_kind():
    rows = [(k, p) for k, ps in REQUIRED.items() for p in ps]
    rows += [(k, p) for (k, _attr, _value), ps in REQUIRED_IF.items() for p in ps]
    assert len(rows) > 50
    missing = [(k, p) for k, p in rows if _norm(p) not in _documented(k)]
    assert not missing, missing


def test_missing_path_finds_the_first_gap_at_any_depth():
    demos = {k: 1 for k in REQUIRED["demos"] if "/" not in k}
    sub = {k.split("/")[-1]: 1 for k in REQUIRED["demos"] if "/" in k}
    data = {**demos, "subtasks": {"gripper": dict(sub), "finger_left": dict(sub)}}
    assert missing_path("demos", data, {"robot": "point"}) is None
    del data["subtasks"]["finger_left"]["raw_t"]
    assert missing_path("demos", data, {"robot": "point"}) == "subtasks/finger_left/raw_t"
    data["subtasks"] = {}
    assert missing_path("demos", data, {"robot": "point"}) == "subtasks/<s> (an empty group)"
    data["subtasks"] = {"gripper": dict(sub)}
    # a robot task's demos also need the joint trajectories
    assert missing_path("demos", data, {"robot": "panda"}) == "joints"
    # a cholesky metric's subtask needs its input normalisation; an identity one does not
    metric = {"subtasks": {"a": {"loss_history": 1}, "b": {"loss_history": 1}}}
    arch = {"a": {"type": "identity"}, "b": {"type": "cholesky_mlp"}}
    assert missing_path("metric", metric, {"architecture": arch}) == "subtasks/b/shift"
    assert missing_path("metric", metric, {"architecture": {"a": {"type": "identity"}}}) is None
