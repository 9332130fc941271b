"""``rmp preprocess``: load demonstrations, clean them, write ``demos.h5``.

Layout (kind ``demos``; per subtask ``s``, K demos, n resampled points each, N = K·n):
``subtasks/s/x`` (N, m) positions, subtask unit, shifted to end at the origin;
``subtasks/s/v`` (N, m) velocities, unit/s; ``subtasks/s/u`` (N, m) unit directions;
``subtasks/s/t`` (N,) s; ``subtasks/s/offsets`` (K+1,); ``subtasks/s/shift`` (K, m) what was
subtracted; ``subtasks/s/raw_x`` / ``raw_t`` / ``raw_offsets``: the loaded demos (all samples,
same shift) for evaluation; ``duration`` (K,) s of the moving part; ``speed`` (K,) mean speed
unit/s; ``path_length`` (K,) unit; ``n_static_start`` / ``n_static_end`` (K,) samples removed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.demos.loaders import RawDemo, check_endpoints_agree, load_demo_folder, load_lasa
from rmpcli.demos.preprocess import preprocess_one, shift_to_origin
from rmpcli.errors import ConfigError, DemoError
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.stages.common import concat, log, new_artifact, stage_path

SUBTASK = "x"  # the single subtask of a point task: the demonstration space itself


def load_raw(cfg: Any) -> tuple[list[RawDemo], list[Path]]:
    """The task's demonstrations and the files they came from (for provenance)."""
    task = cfg.task
    min_samples = max(int(cfg.preprocess.smooth_window), 2)
    if task.demos:
        folder = Path(task.demos)
        fmt = "franka" if task.source == "franka" else "point"
        demos = load_demo_folder(folder, fmt, min_samples=min_samples)
        return demos, sorted(folder.glob("*.csv"))
    if task.source == "lasa":
        if not task.shape:
            raise ConfigError("task.shape is not set; e.g. task.shape=Sshape (rmp shapes lists them)")
        demos = load_lasa(task.shape)
        for d in demos:
            if d.n_samples < min_samples:
                raise DemoError(f"{d.source}: {d.n_samples} samples, fewer than preprocess.smooth_window")
        return demos, []
    raise ConfigError(f"task.source={task.source!r} needs task.demos=FOLDER of demonstration CSVs")


def run(cfg: Any, force: bool = False) -> Path:
    out = stage_path(cfg, "preprocess")
    ensure_outputs_free([out], force)
    p = cfg.preprocess
    raw, files = load_raw(cfg)
    if len(raw) < p.min_demos:
        raise DemoError(
            f"{len(raw)} demonstration(s) found, preprocess.min_demos={p.min_demos} needed "
            "(the metric is fitted on several demonstrations)"
        )
    dims = {d.dim for d in raw}
    if len(dims) != 1:
        raise DemoError(f"demonstrations have different dimensions {sorted(dims)}")
    if p.endpoint_tolerance is not None:
        check_endpoints_agree(raw, float(p.endpoint_tolerance), "end points")
    procs = [
        preprocess_one(d.name, d.t, d.x, static_threshold=p.static_threshold, smooth_window=p.smooth_window,
                       smooth_order=p.smooth_order, n_points=p.n_points)
        for d in raw
    ]
    shifts = shift_to_origin(procs, p.goal_shift)
    raw_x = [d.x - s for d, s in zip(raw, shifts, strict=True)]
    length = np.array([np.linalg.norm(np.diff(q.x, axis=0), axis=1).sum() for q in procs])
    duration = np.array([q.duration for q in procs])
    x, offsets = concat([q.x for q in procs])
    rx, roff = concat(raw_x)
    sub = {
        "x": x,
        "v": np.concatenate([q.v for q in procs]),
        "u": np.concatenate([q.u for q in procs]),
        "t": np.concatenate([q.t for q in procs]),
        "offsets": offsets,
        "shift": shifts,
        "raw_x": rx,
        "raw_t": np.concatenate([d.t for d in raw]),
        "raw_offsets": roff,
    }
    data = {
        "subtasks": {SUBTASK: sub},
        "demo_names": np.array([d.name for d in raw]),
        "duration": duration,
        "speed": length / duration,
        "path_length": length,
        "n_static_start": np.array([q.n_static_start for q in procs]),
        "n_static_end": np.array([q.n_static_end for q in procs]),
    }
    attrs = {"task": cfg.task.name, "units": cfg.task.units, "subtasks": [SUBTASK], "dim": int(x.shape[1]),
             "robot": cfg.robot.name, "sources": [d.source for d in raw]}
    write_artifact(out, new_artifact("demos", cfg, files, attrs, data), force=force)
    log.info("preprocess: %d demos -> %s", len(raw), out)
    return out
