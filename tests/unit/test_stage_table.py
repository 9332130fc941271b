"""The stage table (rmpcli/stages/table.py) is the one list of stages: the CLI, the run folder
layout, the staleness checks and the error hints agree with it, and no stage imports another."""

from __future__ import annotations

import ast
from pathlib import Path

from typer.main import get_command

from rmpcli.cli import app
from rmpcli.io import KIND_PRODUCER, SCHEMA_VERSION
from rmpcli.stages.keys import STAGE_SECTIONS
from rmpcli.stages.table import STAGES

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
        assert all(r in {t.name for t in STAGES[: STAGES.index(s)]} for r in s.reads)  # reads only earlier stages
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
