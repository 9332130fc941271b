"""Helpers for the values a user gives, shared by the config layer (:mod:`rmpcli.config`) and the modules that parse
their own free-form sections (``task.articulated``, ``simulate.pushes``) without importing it: one-line ConfigErrors
naming the field and what would be valid, OmegaConf nodes as plain Python, data paths, whether a display is there."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError

#: the project checkout (conf/, data/) when rmpcli runs from one
REPO_ROOT = Path(__file__).resolve().parents[1]


def mapping_with(spec: Any, where: str, fields: Sequence[str]) -> Mapping:
    """``spec`` as a mapping whose keys are all among ``fields``."""
    if not isinstance(spec, Mapping):
        raise ConfigError(f"{where} = {spec!r} must be a mapping with fields {', '.join(fields)}")
    unknown = sorted(set(spec) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown field {unknown[0]!r}; valid: {', '.join(fields)}")
    return spec


def number(spec: Mapping, key: str, where: str, unit: str, minimum: float = 0.0, strict: bool = False) -> float:
    """``spec[key]`` as a finite float >= ``minimum`` (> with ``strict``)."""
    try:
        v = float(spec[key])
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"{where}.{key} = {spec.get(key)!r} must be a number ({unit})") from None
    if not np.isfinite(v) or v < minimum or (strict and v <= minimum):
        raise ConfigError(f"{where}.{key} = {v!r} must be {'>' if strict else '>='} {minimum:g} ({unit})")
    return v


def plain(x: Any) -> Any:
    """An OmegaConf node as plain Python dicts and lists (resolved); anything else as it is."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    return OmegaConf.to_container(x, resolve=True) if isinstance(x, (DictConfig, ListConfig)) else x


def resolve_data_path(path: str) -> Path:
    """A path as given, else relative to the project checkout (``data/...`` works anywhere)."""
    p = Path(path)
    return p if p.exists() or p.is_absolute() else (REPO_ROOT / p if (REPO_ROOT / p).exists() else p)


def has_display() -> bool:
    """Whether a GUI window can open: an X11 or Wayland display is set (PyBullet's GUI waits forever
    for an X server otherwise)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def config_dir() -> Path:
    """The project's config folder (``conf/``): ``$RMP_CONFIG_DIR``, else the checkout's, else the
    working directory's; the first that holds ``config.yaml``."""
    env = os.environ.get("RMP_CONFIG_DIR")
    candidates = [Path(env)] if env else []
    candidates += [REPO_ROOT / "conf", Path.cwd() / "conf"]
    for c in candidates:
        if (c / "config.yaml").is_file():
            return c.resolve()
    raise ConfigError(
        "no config folder found (looked for config.yaml in: " + ", ".join(str(c) for c in candidates)
        + "); set RMP_CONFIG_DIR to the project's conf/ folder"
    )
