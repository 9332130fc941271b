"""The config keys of each stage with their defaults and units, for ``rmp <stage> --help``: generated from
the schema's dataclasses and their comments (:mod:`rmpcli.config.schema`).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from typing import Any

from rmpcli.stages.table import DEPLOY, STAGES

#: the config sections each command reads (``run`` reads every section)
STAGE_SECTIONS = {**{s.name: s.sections for s in (*STAGES, DEPLOY)}, "run": ("",)}  # from the stage table

_COMMENT = re.compile(r"^\s+(\w+)\s*:[^#]*?#\s*(.+?)\s*$")


def field_docs(cls: type) -> dict[str, str]:
    """``{field name: the comment on its line}`` of a schema dataclass (fields without one are absent)."""
    docs = {}
    for line in inspect.getsource(cls).splitlines():
        m = _COMMENT.match(line)
        if m:
            docs[m.group(1)] = m.group(2)
    return docs


def _section_class(section: str) -> type:
    from rmpcli.config.schema import RootCfg

    if not section:
        return RootCfg
    return type(getattr(RootCfg(), section))


def _short(value: Any, width: int = 28) -> str:
    text = "null" if value is None else str(value)
    return text if len(text) <= width else text[: width - 1] + "…"


def stage_keys(stage: str, cfg: Any | None = None) -> list[tuple[str, str, str]]:
    """``(key, default, unit and meaning)`` for every scalar or list key ``stage`` reads; nested
    dictionaries (the scene, the tree, control points) are left to ``--cfg job``."""
    from omegaconf import OmegaConf

    if cfg is None:
        from rmpcli.config.compose import compose

        cfg = compose([])
    values: dict[str, Any] = OmegaConf.to_container(cfg, resolve=True)  # type: ignore[assignment]
    rows: list[tuple[str, str, str]] = []

    def add(prefix: str, cls: type, vals: dict) -> None:
        docs = field_docs(cls)
        for f in dataclasses.fields(cls):
            v = vals.get(f.name)
            key = f"{prefix}.{f.name}" if prefix else f.name
            if isinstance(v, dict):  # a sub-section (metric.path) is listed key by key; other mappings are not
                sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
                if prefix and dataclasses.is_dataclass(sub):
                    add(key, type(sub), v)
                continue
            rows.append((key, _short(v), docs.get(f.name, "")))

    for section in STAGE_SECTIONS[stage]:
        add(section, _section_class(section), values[section] if section else values)
    return rows
