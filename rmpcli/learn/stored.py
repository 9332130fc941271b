"""A learned leaf's parts as stored in the run's artifacts: the potential of ``potential.h5`` and the
metric of ``metric.h5``, rebuilt for evaluation (no torch: the engine evaluates both)."""

from __future__ import annotations

import logging
from typing import Any

from rmpcli.engine.metric import MetricPack
from rmpcli.errors import FitError
from rmpcli.learn.potential import Potential

log = logging.getLogger("rmpcli")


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


def leaf_certificate(pot_art: Any, met_art: Any, s: str, where: str, allow_uncertified: bool = False) -> dict:
    """Subtask ``s``'s certificates from its potential and metric artifacts (the metric's prefixed
    ``metric_``). A failed stability certificate raises FitError naming ``where`` (a tree leaf) unless
    ``allow_uncertified``; a failed advisory check (``advisory: true``: the flow gain, a robot leaf's arrival
    alone) is logged and kept: the tree's own arrival is ``rmp evaluate``'s to judge."""
    cert = {**pot_art.attrs["certificate"][s], **{f"metric_{k}": v for k, v in met_art.attrs["certificate"][s].items()}}
    failed = [k for k, v in cert.items() if not v["passed"] and not v.get("advisory")]
    if failed and not allow_uncertified:
        k = failed[0]
        raise FitError(f"{where}: learned leaf {s!r} failed its stability certificate ({k}={cert[k]['value']:.3g}, "
                       f"limit {cert[k]['limit']}); refit it, or pass --allow-uncertified "
                       "(build_tree.allow_uncertified=true) to use it anyway")
    for k, v in cert.items():
        if not v["passed"] and v.get("advisory"):
            log.warning("build-tree: %s: learned leaf %r did not pass %s (%.3g, limit %g) after its refits; used, "
                        "see the report", where, s, k, v["value"], v["limit"])
    return cert
