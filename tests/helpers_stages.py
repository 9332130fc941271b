"""Checks of a finished run folder against the stage table (rmpcli/stages/table.py)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rmpcli.config.compose import compose
from rmpcli.io import read_artifact
from rmpcli.stages.table import BY_NAME, Stage, stages_for


def recorded_inputs(stage: Stage, cfg: Any) -> list[Path]:
    """The files the output of ``stage`` in ``cfg.run_dir`` records as its inputs, in order."""
    path = stage.path(cfg)
    prov = json.loads(path.read_text())["provenance"] if stage.kind is None else \
        read_artifact(path, stage.kind).provenance
    return [Path(p) for p in prov["inputs"]]


def assert_inputs_follow_table(run: Path, overrides: list[str]) -> dict[str, list[str]]:
    """Every output of the run in ``run`` records as inputs exactly the artifacts the stage table declares
    for the run's task kind, in the declared order, each as ``<NN_stage>/<file>`` (a recorded input in a run
    folder is looked up in the artifact's own run folder, so a copied run folder keeps its wiring);
    preprocess records the demonstration files (none an artifact; none for LASA, read from its package).
    Returns {stage: the recorded inputs as ``<folder>/<file>``}."""
    cfg = compose([*overrides, f"run_dir={run}"])
    seen = {}
    for stage in stages_for(str(cfg.robot.name)):
        got = ["/".join(p.parts[-2:]) for p in recorded_inputs(stage, cfg)]
        if stage.name == "preprocess":
            folders = {f"{s.folder}/{s.file}" for s in BY_NAME.values()}
            assert not folders & set(got), got
        else:
            declared = ["/".join(BY_NAME[n].path(cfg).parts[-2:]) for n in stage.inputs(cfg)]
            assert got == declared, (stage.name, got, declared)
        seen[stage.name] = got
    return seen
