"""The one stage runner: check the outputs, read the declared inputs, compute, write with provenance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rmpcli.config.compose import to_yaml
from rmpcli.io import ensure_outputs_free, make_provenance, write_artifact, write_json_atomic, write_text_atomic
from rmpcli.stages.common import log, new_artifact, read_input, stage_path
from rmpcli.stages.table import BY_NAME, Stage


@dataclass
class Output:
    """What a stage's ``compute`` returns; the runner writes it."""

    attrs: dict = field(default_factory=dict)  # the artifact's root attributes
    data: dict = field(default_factory=dict)  # its datasets (nested dicts of arrays)
    sources: list[Path] = field(default_factory=list)  # files read besides the declared artifacts (the demos)
    texts: dict[str, str] = field(default_factory=dict)  # text files beside the output, by file name
    result: dict | None = None  # a stage without an artifact kind (evaluate): its JSON, provenance added
    notes: list[str] = field(default_factory=list)  # log lines for after the write
    error: Exception | None = None  # raised once everything is written (deploy: a stop short of the goal)


def run_stage(stage: Stage | str, cfg: Any, force: bool = False) -> Path:
    """Run ``stage`` on ``cfg``'s run folder; its output path. Refuses (one line) before any work where an output
    exists without ``force``, and before computing where a declared input is missing, stale or another run's.

    A stage module (``rmpcli.stages.<name>``) defines ``compute(cfg, inputs) -> Output`` (``inputs``: the
    artifacts the stage table declares for the run's task kind, by stage name) and optionally ``check(cfg)``
    (refusals before any file is read), ``output(cfg)`` (its file, where not the table's) and ``ALSO_WRITES``
    (the names of text files it writes beside its output)."""
    stage = BY_NAME[stage] if isinstance(stage, str) else stage
    module = stage.module
    out = module.output(cfg) if hasattr(module, "output") else stage.path(cfg)
    texts = [out.with_name(n) for n in getattr(module, "ALSO_WRITES", ())]
    ensure_outputs_free([out, *texts], force)
    if hasattr(module, "check"):
        module.check(cfg)
    names = stage.inputs(cfg)
    inputs = {n: read_input(cfg, n) for n in names}
    res: Output = module.compute(cfg, inputs)
    paths = [*res.sources, *(stage_path(cfg, n) for n in names)]
    if stage.kind is None:  # a JSON result: its text files first, the JSON (what marks the stage done) last
        for name, text in res.texts.items():
            write_text_atomic(out.with_name(name), text, force=force)
        result = {**(res.result or {}), "provenance": make_provenance(to_yaml(cfg), paths, int(cfg.seed))}
        write_json_atomic(out, result, force=force)
    else:
        write_artifact(out, new_artifact(stage.kind, cfg, paths, res.attrs, res.data), force=force)
        for name, text in res.texts.items():
            write_text_atomic(out.with_name(name), text, force=force)
    for line in res.notes:
        log.info("%s", line)
    if res.error is not None:
        raise res.error
    return out
