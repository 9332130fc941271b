"""The CSV dialect of demonstration files, read into numeric tables with one-line errors (the rules:
:func:`rmpcli.demos.loaders.load_demo_folder`): cells, header matching, row numbers as file lines, and the
time-column checks shared by every loader.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rmpcli.errors import DemoError

NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
NONFINITE_RE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


# --------------------------------------------------------------------------------------
# low-level CSV parsing
# --------------------------------------------------------------------------------------
def show_text(text: str, limit: int = 60) -> str:
    """``repr`` of a (possibly long or binary-looking) piece of file text, truncated."""
    if len(text) > limit:
        return repr(text[:limit]) + "..."
    return repr(text)


def fmt_float(value: float) -> str:
    """Exact shortest repr of a float (so two unequal values never print the same)."""
    return repr(float(value))


def clean_cell(cell: str) -> str:
    cell = cell.strip()
    if len(cell) >= 2 and cell[0] == '"' and cell[-1] == '"':
        cell = cell[1:-1].strip()
    return cell


@dataclass
class Table:
    """A parsed numeric CSV.

    ``data``: ``(N, m)`` float64 (finite), one row per non-blank data line;
    ``rows``: ``(N,)`` int64, each row's 1-based line number in the file.
    """

    path: Path
    columns: tuple[str, ...]
    data: np.ndarray
    rows: np.ndarray


def read_text(path: Path) -> str:
    if not path.exists():
        raise DemoError(f"{path}: file not found")
    if path.is_dir():
        raise DemoError(f"{path}: is a directory, expected a CSV file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DemoError(f"{path}: cannot be read ({exc.strerror or exc})") from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DemoError(f"{path}: is not a UTF-8 text CSV file (undecodable byte 0x{raw[exc.start]:02x} "
                        f"at offset {exc.start}); expected a text CSV") from exc
    if not text.strip():
        raise DemoError(f"{path}: is empty; expected a CSV file with a header line and data rows")
    return text


def read_table(path: Path, headers: Sequence[tuple[str, ...]]) -> Table:
    """Parse a numeric CSV whose header must equal one of ``headers`` (names and order)."""
    path = Path(path)
    text = read_text(path)
    lines = text.split("\n")

    header_idx = next(i for i, line in enumerate(lines) if line.strip())
    got = tuple(clean_cell(c) for c in lines[header_idx].rstrip("\r").split(","))
    columns = next((h for h in headers if h == got), None)
    if columns is None:
        expected = " or ".join(f"'{','.join(h)}' ({len(h)} columns)" for h in headers)
        want = set().union(*map(set, headers))
        missing = [c for c in headers[0] if c not in got]
        unexpected = [c for c in got if c not in want]
        detail = []
        if missing:
            detail.append(f"missing {', '.join(missing)}")
        if unexpected:
            detail.append(f"unexpected {show_text(','.join(unexpected))}")
        if not detail:
            detail.append("columns in the wrong order")
        raise DemoError(f"{path}: row {header_idx + 1}: wrong header {show_text(','.join(got), 120)} "
                        f"({len(got)} columns; {'; '.join(detail)}); expected {expected}")

    m = len(columns)
    values: list[list[float]] = []
    rows: list[int] = []
    for i in range(header_idx + 1, len(lines)):
        line = lines[i].rstrip("\r")
        if not line.strip():
            continue
        row = i + 1
        cells = line.split(",")
        if len(cells) != m:
            raise DemoError(f"{path}: row {row} has {len(cells)} cells, expected {m} "
                            f"({','.join(columns)})")
        parsed: list[float] = []
        for name, cell in zip(columns, cells, strict=True):
            cell = clean_cell(cell)
            if NUMBER_RE.fullmatch(cell):
                value = float(cell)
                if not np.isfinite(value):  # e.g. 1e999 overflows to inf
                    raise DemoError(f"{path}: row {row}, column '{name}': {show_text(cell)} is not finite "
                                    f"(overflows float64); expected a finite number")
            elif NONFINITE_RE.fullmatch(cell):
                raise DemoError(f"{path}: row {row}, column '{name}': value is {show_text(cell)} (NaN or inf); "
                                f"expected a finite number")
            else:
                raise DemoError(f"{path}: row {row}, column '{name}': {show_text(cell)} is not a number; "
                                f"expected a decimal number such as 0.25 or -1.5e-3")
            parsed.append(value)
        values.append(parsed)
        rows.append(row)

    data = np.asarray(values, dtype=np.float64).reshape(len(values), m)
    return Table(path=path, columns=columns, data=data, rows=np.asarray(rows, dtype=np.int64))


def require_samples(path: Path | str, n: int, min_samples: int, note: str = "") -> None:
    if n < min_samples:
        plural = "" if n == 1 else "s"
        raise DemoError(f"{path}: has {n} sample{plural}{note}, but at least {min_samples} are needed "
                        f"(preprocess.smooth_window: Savitzky-Golay smoothing needs a full window; record a longer "
                        f"demo or lower the window)")


def check_time(source: Path | str, t: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
    """Check ``t`` (N,) s is strictly increasing; return it re-zeroed (``t[0] == 0``)."""

    def where(i: int) -> str:
        return f"row {int(rows[i])}" if rows is not None else f"sample {i}"

    with np.errstate(over="ignore", invalid="ignore"):
        bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0])
        raise DemoError(f"{source}: {where(i + 1)}: t = {fmt_float(t[i + 1])} is not greater than t = "
                        f"{fmt_float(t[i])} at {where(i)}; t must be strictly increasing (no duplicate "
                        f"timestamps)")
    if t.size == 0:
        return t.copy()
    with np.errstate(over="ignore", invalid="ignore"):
        tz = t - t[0]
        bad = np.flatnonzero(~np.isfinite(tz[1:]) | (np.diff(tz) <= 0)) if tz.size > 1 else np.empty(0, int)
    if bad.size:
        i = int(bad[0]) + 1
        raise DemoError(f"{source}: {where(i)}: t = {fmt_float(t[i])} cannot be represented relative to the "
                        f"first sample's t = {fmt_float(t[0])} (range too large or steps too small for float64); "
                        f"use seconds since the first sample")
    tz[0] = 0.0
    return tz


# --------------------------------------------------------------------------------------
# public loaders
# --------------------------------------------------------------------------------------
