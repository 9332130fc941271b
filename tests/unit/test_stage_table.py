"""The stage table (rmpcli/stages/table.py) is the one list of stages: the CLI, the run folder
layout, the staleness checks and the error hints agree with it, and no stage imports another."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from typer.main import get_command

from rmpcli.cli import app
from rmpcli.io import KIND_PRODUCER, SCHEMA_VERSION
from rmpcli.stages.keys import STAGE_SECTIONS
from rmpcli.stages.table import ARMS, BY_NAME, SOURCE, STAGES, TASK_KINDS, task_kind

STAGE_DIR = Path(__file__).resolve().parents[2] / "rmpcli" / "stages"


def test_every_stage_has_its_command_in_table_order():
    names = list(get_command(app).commands)  # type: ignore[attr-defined]
    stage_cmds = [n for n in names if n in {s.command for s in STAGES}]
    assert stage_cmds == [s.command for s in STAGES]


def test_artifact_kinds_and_producers_follow_the_table():
    kinds = {s.kind: s for s in STAGES if s.kind is not None}
    assert set(kinds) == set(SCHEMA_VERSION) == set(KIND_PRODUCER)
    for kind, stage in kinds.items():
        assert KIND_PRODUCER[kind] == f"rmp {stage.command}"
    for s in STAGES:
        assert STAGE_SECTIONS[s.name] == s.sections
        for kind, reads in s.reads.items():  # per task kind, reads only earlier stages
            assert kind in TASK_KINDS and all(r == SOURCE or r in {t.name for t in STAGES[: STAGES.index(s)]}
                                              for r in reads), (s.name, kind)
        assert set(s.reads) == set(ARMS if s.robot_only else TASK_KINDS), s.name  # every kind it runs for
        assert s.folder == f"{STAGES.index(s) + 1:02d}_{s.name}"


def test_no_stage_module_imports_another():
    stage_modules = {s.name for s in STAGES}
    for s in stage_modules:
        tree = ast.parse((STAGE_DIR / f"{s}.py").read_text())
        imported = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module)
            elif isinstance(node, ast.Import):
                imported |= {a.name for a in node.names}
        others = {m for m in imported if m.startswith("rmpcli.stages.") and m.split(".")[2] in stage_modules}
        assert not others, f"rmpcli/stages/{s}.py imports {sorted(others)}"


def test_a_runs_reads_follow_its_task_kind():
    from rmpcli.config.compose import compose

    point = compose(["task=lasa"])
    robot = compose(["task=drawer_closing"])
    hand = compose(["task=drawer_closing", "tree=hand_designed"])
    deployed = compose(["task=drawer_closing", "evaluate.source=deploy"])
    assert [task_kind(c) for c in (point, robot, hand)] == ["point", "robot", "robot_hand"]
    assert BY_NAME["simulate"].inputs(point) == ("preprocess", "fit_potential", "fit_metric")
    assert BY_NAME["simulate"].inputs(robot) == BY_NAME["simulate"].inputs(hand) == ("build_tree",)
    assert BY_NAME["build_tree"].inputs(hand) == ("preprocess",)
    assert BY_NAME["evaluate"].inputs(robot) == ("preprocess", "simulate")
    assert BY_NAME["evaluate"].inputs(deployed) == ("preprocess", "deploy")
    with pytest.raises(KeyError, match="build_tree"):
        BY_NAME["build_tree"].inputs(point)


def test_what_the_fine_tunes_check_reads_is_build_trees_config_only_with_the_fine_tune_on():
    """simulate.stop_speed is simulate's key; the fine-tune's acceptance check reads it too, so with the fine-tune
    on build-tree's recorded config differs (the derived key build_tree.fit.check), with it off it does not, and
    fit-metric's never does (the run that exercises it end to end is tests/integration/test_cli_tree_fit.py)."""
    from rmpcli.config.compose import compose, to_yaml
    from rmpcli.stages.staleness import _diff, _sections

    def diff(stage: str, *extra: str) -> list[str]:
        names = BY_NAME[stage].depends
        base, other = (to_yaml(compose(["task=drawer_closing", *extra, *more]))
                       for more in ([], ["simulate.stop_speed=0.02"]))
        return _diff(_sections(base, names), _sections(other, names))

    want = ["build_tree.fit.check.simulate.stop_speed 0.01 -> 0.02"]
    assert diff("build_tree", "build_tree.fit.enabled=true") == want
    assert diff("build_tree") == [] and diff("fit_metric", "build_tree.fit.enabled=true") == []
