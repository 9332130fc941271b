"""Stale inputs: an artifact made from files that have changed since, and why ``rmp run`` remakes a stage.

:func:`check_fresh` refuses a stale input in one line naming the stage to rerun; :func:`rerun_reason` says
whether a stage's output must be made again (missing, stale, made by other code, or with other settings).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rmpcli.errors import ArtifactError, RmpError
from rmpcli.stages.table import BY_NAME, FIT_CHECK_KEY, STAGE_FILES, fit_check, stage_path
from rmpcli.tree_spec import LEARNED_SUBTASKS_KEY, tree_learned_subtasks

_BY_FILE = {f"{sub}/{name}": stage for stage, (sub, name) in STAGE_FILES.items()}


class StaleInputError(RmpError):
    """An input artifact was made from files that changed after it was written."""


def _resolve(recorded: str, artifact: Path) -> tuple[Path, str | None]:
    """Where a recorded input is now, and the stage that produces it (None: not a run artifact)."""
    p = Path(recorded)
    key = "/".join(p.parts[-2:])
    stage = _BY_FILE.get(key)
    if stage is not None:
        return artifact.parent.parent / key, stage
    return p, None


def changed_inputs(artifact: Path, memo: dict[Path, str] | None = None,
                   provenance: dict | None = None) -> list[tuple[Path, str | None]]:
    """The recorded inputs of ``artifact`` whose file on disk has another hash now:
    ``[(path, producing stage or None)]``. ``provenance``: its record, if already read.

    An input recorded in a run folder (``NN_stage/file``) is looked up in the artifact's own run folder,
    so a run folder can be moved or copied; an input that no longer exists cannot be checked and is
    skipped (a ``policy.h5`` copied alone still loads and simulates)."""
    from rmpcli.io import read_provenance, sha256_file, sha256_tree

    memo = {} if memo is None else memo
    out = []
    prov = read_provenance(artifact) if provenance is None else provenance
    for recorded, digest in (prov.get("inputs") or {}).items():
        path, stage = _resolve(recorded, artifact)
        if not path.exists():
            continue
        key = path.resolve()
        if key not in memo:
            try:
                memo[key] = sha256_tree(path) if path.is_dir() else sha256_file(path)
            except ArtifactError:
                continue
        if memo[key] != digest:
            out.append((path, stage))
    return out


def check_fresh(cfg: Any, stage: str, provenance: dict | None = None) -> None:
    """Refuse the artifact of ``stage`` in this run folder, as an input, if it is stale
    (unless ``allow_stale``); ``provenance``: its record, if already read."""
    if bool(getattr(cfg, "allow_stale", False)):
        return
    path = stage_path(cfg, stage)
    changed = changed_inputs(path, provenance=provenance)
    if changed:
        src, _ = changed[0]
        cmd = stage.replace("_", "-")
        raise StaleInputError(f"{path} is stale: {src} changed after it was made; rerun `rmp {cmd} --force` "
                              "(or `rmp run`, which reruns what is stale), or pass --allow-stale to use it anyway")


def _sections(yaml_text: str, names: tuple[str, ...]) -> dict:
    from omegaconf import OmegaConf

    recorded = OmegaConf.to_container(OmegaConf.create(yaml_text), resolve=True)
    if not isinstance(recorded, dict):
        return {}
    out: dict[str, Any] = {}
    for n in names:  # a section, or one key inside one (simulate.dt)
        if n == LEARNED_SUBTASKS_KEY:  # derived: which subtasks the tree learns
            out[n] = tree_learned_subtasks(recorded.get("tree"))
            continue
        if n == FIT_CHECK_KEY:  # derived: what the fine-tune's acceptance check reads, when it is on
            out[n] = fit_check(recorded)
            continue
        node: Any = recorded
        for part in n.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        out[n] = node
    return out


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in list(a) + [k for k in b if k not in a]:
            out += _diff(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if a == b else [f"{prefix} {a!r} -> {b!r}"]


def rerun_reason(cfg: Any, stage: str, memo: dict[Path, str] | None = None) -> str | None:
    """Why ``rmp run`` must make this stage's output again, or None when it is up to date: its
    output exists, none of its inputs changed since, and its own config sections equal this run's."""
    from rmpcli.config.compose import to_yaml
    from rmpcli.io import read_provenance
    from rmpcli.io.provenance import code_sha256

    path = stage_path(cfg, stage)
    if not path.exists():
        return "no output yet"
    try:
        prov = read_provenance(path)
    except ArtifactError as exc:
        return f"unreadable output ({exc})"
    if "config_yaml" not in prov:
        return "its output records no provenance"
    changed = changed_inputs(path, memo, prov)
    if changed:
        return f"{changed[0][0]} changed since"
    if prov.get("code_sha256") != code_sha256():
        return ("made by other rmpcli code" if prov.get("code_sha256") else
                "made by an older rmpcli (no code digest recorded)")
    names = BY_NAME[stage].depends
    diffs = _diff(_sections(prov["config_yaml"], names), _sections(to_yaml(cfg), names))
    if diffs:
        more = f" (+{len(diffs) - 1} more)" if len(diffs) > 1 else ""
        return f"config changed: {diffs[0]}{more}"
    return None


def recorded_task(path: Path) -> str | None:
    """The task name an existing artifact was made for (None: no such file or no record)."""
    return recorded_task_section(path).get("name")


def recorded_task_section(path: Path) -> dict:
    """The ``task`` section of the config an existing artifact was made with ({} where none)."""
    from rmpcli.io import read_provenance

    if not Path(path).is_file():
        return {}
    try:
        text = read_provenance(path).get("config_yaml")
    except ArtifactError:
        return {}
    task = _sections(text, ("task",)).get("task") if isinstance(text, str) else None
    return task if isinstance(task, dict) else {}
