"""The demos a leaf learns from: a ``demos`` artifact restricted to some of its K demonstrations
(:func:`learning_view`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rmpcli.io.ragged import concat, split

_PER_DEMO = ("demo_names", "duration", "speed", "path_length", "n_static_start", "n_static_end", "static_threshold",
             "T_base_object")
_SUB_PER_DEMO = ("shift", "path_length", "used")
_SUB_RAGGED = (("offsets", ("x", "v", "u", "t")), ("raw_offsets", ("raw_x", "raw_t")))


def goal_rule(demos: Any) -> str:
    """How a demos artifact's goals were set (attrs ``grasp/goal_rule``; point tasks: the mean end point)."""
    return str((demos.attrs.get("grasp") or {}).get("goal_rule", "the demos' mean end point"))


def used_mask(data: dict, s: str) -> np.ndarray:
    """(K,) bool: the demos subtask ``s`` learns from (all of them in artifacts without the mask)."""
    sub = data["subtasks"][s]
    k = len(np.asarray(data["duration"]))
    return np.asarray(sub["used"], dtype=bool) if "used" in sub else np.ones(k, dtype=bool)


def used_by_all(data: dict, subtasks: list[str]) -> np.ndarray:
    """(K,) bool: the demos every one of ``subtasks`` learns from."""
    k = len(np.asarray(data["duration"]))
    mask = np.ones(k, dtype=bool)
    for s in subtasks:
        mask &= used_mask(data, s)
    return mask


def _ragged(arrays: dict, offsets_key: str, keys: tuple[str, ...], keep: np.ndarray) -> dict:
    out = {}
    offsets = np.asarray(arrays[offsets_key])
    for key in keys:
        if key in arrays:
            parts = [p for p, k in zip(split(np.asarray(arrays[key]), offsets), keep, strict=True) if k]
            out[key], new_offsets = concat(parts)
    out[offsets_key] = new_offsets
    return out


def subset(data: dict, keep: np.ndarray) -> dict:
    """``data`` of a demos artifact with only the demos where ``keep`` (K,) is True."""
    keep = np.asarray(keep, dtype=bool)
    out = dict(data)
    for key in _PER_DEMO:
        if key in data:
            out[key] = np.asarray(data[key])[keep]
    subs = {}
    for s, sub in data["subtasks"].items():
        new = dict(sub)
        for key in _SUB_PER_DEMO:
            if key in sub:
                new[key] = np.asarray(sub[key])[keep]
        for offsets_key, keys in _SUB_RAGGED:
            new.update(_ragged(sub, offsets_key, keys, keep))
        subs[s] = new
    out["subtasks"] = subs
    if "joints" in data:
        joints = dict(data["joints"])
        joints.update(_ragged(data["joints"], "offsets", ("q",), keep))
        joints.update(_ragged(data["joints"], "raw_offsets", ("raw_q",), keep))
        out["joints"] = joints
    if "grasp" in data:
        out["grasp"] = {k: np.asarray(v)[keep] for k, v in data["grasp"].items()}
    return out


@dataclasses.dataclass
class LearningView:
    """A demos artifact restricted to the demos one leaf learns from."""

    demos: Any  # the restricted artifact (same kind and attrs)
    index: np.ndarray  # (K_used,) int: each kept demo's number in the full artifact

    def local(self, demo: int) -> int:
        """Position in the view of the full artifact's demo ``demo`` (ValueError if the leaf does not use it)."""
        hits = np.flatnonzero(self.index == int(demo))
        if not hits.size:
            raise ValueError(f"demo {demo} is not among the demos this leaf learns from ({self.index.tolist()})")
        return int(hits[0])


def learning_view(demos: Any, s: str) -> LearningView:
    """The artifact ``demos`` as subtask ``s`` learns from it.

    A robot task's control points may learn from different demos (``subtasks/<s>/used``, set by the grasp
    groups of :mod:`rmpcli.demos.grasps`). This gives the artifact as if only those demos had been recorded,
    so that nominal selection, the potential and the metric fits read it unchanged; its ``index`` (K_used,)
    maps each kept demo back to its number in the full artifact.
    """
    keep = used_mask(demos.data, s)
    if keep.all():
        return LearningView(demos, np.arange(len(keep)))
    return LearningView(dataclasses.replace(demos, data=subset(demos.data, keep)), np.flatnonzero(keep))


def mean_final_q(data: dict, subtasks: list[str]) -> list[float]:
    """(7,) rad: the mean final joint configuration of the demos every one of ``subtasks`` learns from and
    whose labels were not swapped (a demo turned 180° ends in the other joint configuration of its grasp)."""
    keep = used_by_all(data, subtasks)
    swapped = np.asarray(data.get("grasp", {}).get("swapped", np.zeros(len(keep), dtype=bool)), dtype=bool)
    if (keep & ~swapped).any():
        keep = keep & ~swapped
    ends = [q[-1] for q, k in zip(split(np.asarray(data["joints"]["q"]), np.asarray(data["joints"]["offsets"])),
                                  keep, strict=True) if k]
    return [float(v) for v in np.mean(ends, axis=0)]
