"""Ragged arrays as stored in artifacts: K rows of different lengths concatenated along the first
axis, with ``offsets`` (K+1,) int64 (row k is ``concat[offsets[k]:offsets[k + 1]]``)."""

from __future__ import annotations

import numpy as np


def split(concat: np.ndarray, offsets: np.ndarray) -> list[np.ndarray]:
    """Ragged rows from one concatenated array + offsets (K+1,)."""
    return [concat[offsets[i] : offsets[i + 1]] for i in range(len(offsets) - 1)]


def concat(parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    offsets = np.cumsum([0] + [len(p) for p in parts]).astype(np.int64)
    return np.concatenate(parts, axis=0), offsets
