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
    for the run's task kind, in the declared order; preprocess records the demonstration files (none in the
    run folder). Returns {stage: the recorded inputs as ``<folder>/<file>``}."""
    cfg = compose([*overrides, f"run_dir={run}"])
    seen = {}
    for stage in stages_for(str(cfg.robot.name)):
        got = recorded_inputs(stage, cfg)
        if stage.name == "preprocess":
            assert got and not any(p.resolve().is_relative_to(run.resolve()) for p in got), got
        else:
            declared = [BY_NAME[n].path(cfg).resolve() for n in stage.inputs(cfg)]
            assert [p.resolve() for p in got] == declared, (stage.name, got, declared)
        seen[stage.name] = ["/".join(p.parts[-2:]) for p in got]
    return seen
