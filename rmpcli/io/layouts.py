"""What each artifact kind must hold under ``/data``, checked when it is read.

``docs/artifacts.md`` documents every path with its shape, unit and frame; this table lists the
ones every artifact of a kind has (rows of the doc marked for some runs only — robot tasks, learned
leaves, ``loss=path``, a physics run — are in :data:`REQUIRED_IF` or not checked).
``tests/unit/test_layouts.py`` checks that every path here is documented under its kind, and that
every artifact the pipeline writes passes. A ``<name>`` segment stands for every key of that group
(``subtasks/<s>/x``: each subtask has ``x``), and the group must have at least one.

A file that lacks a required path — written by a foreign tool, an older rmpcli, or damaged — is
refused on read in one line naming the path and the stage that writes the kind, instead of a
``KeyError`` deep inside the stage that reads it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rmpcli.errors import ArtifactError

_SUB = "subtasks/<s>/"

#: paths every artifact of a kind has under /data
REQUIRED: dict[str, tuple[str, ...]] = {
    "demos": ("demo_names", "duration", "speed", "path_length", "n_static_start", "n_static_end", "static_threshold",
              *(_SUB + k for k in ("x", "v", "u", "t", "offsets", "shift", "raw_x", "raw_t", "raw_offsets",
                                   "path_length"))),
    "nominal": (_SUB + "dtw", _SUB + "mean_dtw"),
    "potential": (_SUB + "centers", _SUB + "biases", _SUB + "tilt"),
    "metric": (_SUB + "loss_history",),
    "policy": ("urdf", "default_object_pose", "object_poses", "start_q"),
    "rollouts": ("t", "demo_index", "horizon", "stop_reason", _SUB + "x", _SUB + "energy"),
}

#: (kind, attribute path, value) -> further paths such artifacts have. An attribute path with a
#: ``<s>`` segment is read per key of that group (``architecture/<s>/type``: each subtask's
#: architecture), and the paths are required for the keys whose value matches, ``<s>`` filled in.
REQUIRED_IF: dict[tuple[str, str, str], tuple[str, ...]] = {
    ("demos", "robot", "panda"): ("joints/q", "joints/offsets", "joints/raw_q", "joints/raw_offsets", "T_base_object"),
    ("rollouts", "robot", "panda"): ("q", "qd", "clearance", "stop_time", "joint_margin", "max_speed_ratio", "start_q",
                                     "object_pose_start", "object_pose_end"),
    ("rollouts", "mode", "dynamics"): ("dynamics/q_des", "dynamics/tau_cmd", "dynamics/tau_applied",
                                       "dynamics/tracking_error", "dynamics/n_clipped", "dynamics/n_ticks"),
    ("metric", "architecture/<s>/type", "cholesky_mlp"): (_SUB + "shift", _SUB + "scale"),
    ("metric", "warp/<s>/type", "residual"): (_SUB + "warp/centers", _SUB + "warp/weights", _SUB + "warp/length"),
    ("policy", "learned/<s>/warp", "residual"): ("learned/<s>/warp/centers", "learned/<s>/warp/weights",
                                                 "learned/<s>/warp/length"),
}


def _missing(tree: Any, parts: list[str], done: str) -> str | None:
    """The first path of ``parts`` (relative to ``tree``) that is absent, or None."""
    if not parts:
        return None
    head, rest = parts[0], parts[1:]
    if not isinstance(tree, Mapping):
        return done.rstrip("/") or "/"
    if head.startswith("<") and head.endswith(">"):
        if not tree:
            return f"{done}{head} (an empty group)"
        for key in tree:
            found = _missing(tree[key], rest, f"{done}{key}/")
            if found:
                return found
        return None
    if head not in tree:
        return done + head
    return _missing(tree[head], rest, f"{done}{head}/")


def _matches(attrs: Any, parts: list[str], value: str) -> list[str | None]:
    """The keys of the ``<s>`` group for which the attribute path ``parts`` holds ``value`` ([None]:
    a path without a placeholder that holds it; []: none)."""
    head, rest = parts[0], parts[1:]
    if not isinstance(attrs, Mapping):
        return []
    if head == "<s>":
        return [k for k, sub in attrs.items() if _matches(sub, rest, value)]
    if not rest:
        return [None] if attrs.get(head) == value else []
    return _matches(attrs.get(head), rest, value)


def missing_path(kind: str, data: Mapping[str, Any], attrs: Mapping[str, Any]) -> str | None:
    """The first required path (``REQUIRED`` and the ``REQUIRED_IF`` rows that apply) that ``data``
    lacks, e.g. ``subtasks/gripper/x``; None when the layout is complete."""
    paths = list(REQUIRED.get(kind, ()))
    for (k, attr, value), more in REQUIRED_IF.items():
        if k == kind:
            paths += [p if key is None else p.replace("<s>", key)
                      for key in _matches(attrs, attr.split("/"), value) for p in more]
    for p in paths:
        found = _missing(data, p.split("/"), "")
        if found:
            return found
    return None


def check_layout(art: Any) -> None:
    """Refuse an :class:`~rmpcli.io.artifacts.Artifact` whose ``/data`` lacks a required path
    (:func:`missing_path`), in one line naming the file, the path and the stage that writes the kind."""
    from rmpcli.io.artifacts import KIND_PRODUCER

    gap = missing_path(art.kind, art.data, art.attrs)
    if gap is not None:
        producer = KIND_PRODUCER.get(art.kind, "its stage")
        raise ArtifactError(f"{art.path}: this {art.kind!r} artifact has no /data/{gap} (docs/artifacts.md); it was "
                            f"not written by this rmpcli, or is damaged: rerun `{producer} --force`")
