"""A learned leaf's parts as stored in the run's artifacts: the potential of ``potential.h5`` and the
metric of ``metric.h5``, rebuilt for evaluation (no torch: the engine evaluates both)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.engine.metric import MetricPack
from rmpcli.errors import ConfigError, FitError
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


def learned_leaves(spec: dict, demos: Any, pot: Any, met: Any, data: dict, allow_uncertified: bool,
                   potential_file: Path) -> tuple[dict, dict, dict]:
    """Each learned leaf of the validated tree ``spec`` from the run's demos, potential and metric artifacts: its
    :class:`~rmpcli.policy.LearnedParts`, its ``learned`` attrs and its certificate (policy.h5's layout); its
    arrays go into ``data["learned"]``. ``potential_file`` is named in errors."""
    from rmpcli.demos.tasks import mean_speed
    from rmpcli.demos.views import learning_view
    from rmpcli.policy import LearnedParts

    learned: dict[str, LearnedParts] = {}
    meta: dict = {}
    certs: dict = {}
    for name, leaf in spec["leaves"].items():
        if leaf["type"] != "learned":
            continue
        s = leaf["subtask"]
        certs[name] = leaf_certificate(pot, met, s, f"tree.leaves.{name}", allow_uncertified)
        sub = demos.data["subtasks"][s]
        goal_shift = np.asarray(sub["goal"], dtype=np.float64)  # (3,) m, object frame: the demos' goal
        speed = mean_speed(learning_view(demos, s).demos.data, s) if leaf["speed"] == "auto" else float(leaf["speed"])
        log.info("build-tree[%s]: speed %.3g m/s (%s), gain %.3g m/s² at damping %g 1/s", name, speed,
                 "auto: the demos' mean path length / duration" if leaf["speed"] == "auto" else "set",
                 float(leaf["damping"]) * speed, float(leaf["damping"]))
        fit = pot.attrs["fit"][s]
        arch = met.attrs["architecture"][s]
        marr = None if arch["type"] == "identity" else {k: v for k, v in met.data["subtasks"][s].items()
                                                        if k in ("layers", "shift", "scale")}
        psub = pot.data["subtasks"][s]
        dim = int(np.asarray(psub["centers"]).shape[1])
        if dim != 3:
            raise ConfigError(f"tree.leaves.{name}: learned leaf {s!r} is {dim}-D ({potential_file}) "
                              f"but control point {s!r} is 3-D: dimension mismatch")
        warp = met.data["subtasks"][s].get("warp")
        warp = None if warp is None else dict(warp)
        parts = LearnedParts(psub["centers"], psub["biases"], psub["tilt"], float(fit["sigma"]), float(fit["eta"]),
                             arch, marr, float(leaf["damping"]) * speed, float(leaf["damping"]), goal_shift, warp)
        learned[name] = parts
        data["learned"][name] = {"centers": parts.centers, "biases": parts.biases, "tilt": parts.tilt,
                                 "goal_shift": goal_shift, **({"metric": marr} if marr is not None else {}),
                                 **({"warp": warp} if warp is not None else {})}
        meta[name] = {"subtask": s, "sigma": parts.sigma, "eta": parts.eta, "gain": parts.gain,
                      "damping": parts.damping, "metric_arch": arch, "warp": "none" if warp is None else "residual"}
    return learned, meta, certs
