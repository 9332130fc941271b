"""Checks shared by the parsers of the config's free-form mappings (``task.articulated``,
``simulate.pushes``): one-line ConfigErrors naming the field and what would be valid."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rmpcli.errors import ConfigError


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
