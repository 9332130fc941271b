"""A learned leaf's parts as stored in the run's artifacts: the potential of ``potential.h5`` and the
metric of ``metric.h5``, rebuilt for evaluation (no torch: the engine evaluates both)."""

from __future__ import annotations

from typing import Any

from rmpcli.engine.metric import MetricPack
from rmpcli.learn.potential import Potential


def load_potential(art: Any, s: str):
    """The :class:`~rmpcli.learn.potential.Potential` of subtask ``s`` of a potential artifact."""
    sub = art.data["subtasks"][s]
    fit = art.attrs["fit"][s]
    return Potential(sub["centers"], sub["biases"], float(fit["sigma"]), float(fit["eta"]), sub["tilt"])


def load_metric(art: Any, s: str) -> MetricPack | None:
    """The metric of subtask ``s`` as the engine evaluates it (``None`` for the identity metric)."""
    arch = art.attrs["architecture"][s]
    if arch["type"] == "identity":
        return None
    return MetricPack.from_arrays(arch, art.data["subtasks"][s])
