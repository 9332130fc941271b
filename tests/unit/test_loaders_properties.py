"""Property tests: whatever a CSV file holds, the loaders return a valid RawDemo or raise DemoError.

Nothing else (ValueError, UnicodeDecodeError, IndexError, pandas/numpy errors, ...) may
escape. Files are written with :mod:`tempfile` (no function-scoped fixture under hypothesis).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rmpcli.demos.loaders import (
    FRANKA_COLUMNS,
    POINT_COLUMNS,
    POSE_COLUMNS,
    RawDemo,
    load_door_poses,
    load_franka_csv,
    load_point_csv,
)
from rmpcli.errors import DemoError

SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])

FRANKA_HEADER = ",".join(FRANKA_COLUMNS)
POINT_HEADERS = [",".join(h) for h in POINT_COLUMNS]

# cells: mostly numbers (so that structured files get past the parser), some hostile text
finite_cells = st.one_of(
    st.integers(-3, 3).map(str),
    st.floats(-1e3, 1e3).map(lambda v: f"{v:.6f}"),
    st.floats(allow_nan=False, allow_infinity=False, width=64).map(repr),
    st.sampled_from(["0", "1", "0.5", "-1e308", "1e308", ".5", "5.", "+1", "1e-400", " 2 ", '"3"']),
)
junk_cells = st.one_of(
    st.sampled_from(["", " ", "nan", "-inf", "1e999", "abc", "1_0", "0x1f", "\x00", "\ufeff1", "\u0661"]),
    st.text(max_size=6),
)


@st.composite
def structured_csv(draw, headers: list[str]) -> str:
    """A CSV that is often nearly valid: a right (or wrong) header, rows of (mostly) numbers."""
    header = draw(st.one_of(st.sampled_from(headers), st.sampled_from(headers), st.text(max_size=30)))
    ncols = header.count(",") + 1
    clean = draw(st.booleans())  # clean: all cells finite numbers, right width
    cells = finite_cells if clean else st.one_of(finite_cells, finite_cells, finite_cells, junk_cells)
    monotone = draw(st.booleans())
    rows = []
    for i in range(draw(st.integers(0, 8))):
        width = ncols if clean else draw(st.one_of(st.just(ncols), st.just(ncols), st.integers(0, ncols + 2)))
        row = [draw(cells) for _ in range(width)]
        if monotone and row:
            row[0] = repr(0.1 * i + draw(st.sampled_from([0.0, 0.0, 1e9, -5.0])))
        if header == FRANKA_HEADER and width == ncols and draw(st.integers(0, 3)):
            row[-1] = draw(st.sampled_from(["0", "1", "1"]))
        rows.append(",".join(row))
    eol = draw(st.sampled_from(["\n", "\r\n", "\n", "\r"]))
    return eol.join([header, *rows]) + draw(st.sampled_from(["", eol, eol + eol]))


def _check_demo(d: RawDemo) -> None:
    assert isinstance(d, RawDemo)
    T, dim = d.x.shape
    assert T >= 1 and d.t.shape == (T,) and len(d.columns) == dim
    assert d.t.dtype == np.float64 and d.x.dtype == np.float64
    assert np.all(np.isfinite(d.t)) and np.all(np.isfinite(d.x))
    assert d.t[0] == 0.0 and np.all(np.diff(d.t) > 0)
    for v in d.extra.values():
        assert v.shape[0] == T


def _run(content: bytes | str, loader, min_samples: int = 2) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "demo.csv"
        if isinstance(content, str):
            p.write_bytes(content.encode("utf-8", errors="surrogatepass"))
        else:
            p.write_bytes(content)
        try:
            out = loader(p, min_samples=min_samples)
        except DemoError as exc:
            msg = str(exc)
            assert "\n" not in msg and str(p) in msg
            return
        _check_demo(out)
        assert out.n_samples >= min_samples


LOADERS = st.sampled_from([load_franka_csv, load_point_csv])


@SETTINGS
@given(content=st.binary(max_size=300), loader=LOADERS)
def test_arbitrary_bytes(content, loader):
    _run(content, loader)


@SETTINGS
@given(content=st.text(max_size=300), loader=LOADERS)
def test_arbitrary_text(content, loader):
    _run(content, loader)


@SETTINGS
@given(content=structured_csv([FRANKA_HEADER]), min_samples=st.integers(1, 4))
def test_structured_franka_csv(content, min_samples):
    _run(content, load_franka_csv, min_samples)


@SETTINGS
@given(content=structured_csv(POINT_HEADERS), min_samples=st.integers(1, 4))
def test_structured_point_csv(content, min_samples):
    _run(content, load_point_csv, min_samples)


@settings(max_examples=60, deadline=None)
@given(
    rows=st.lists(st.lists(st.floats(-2, 2, width=64), min_size=len(POSE_COLUMNS) - 1,
                           max_size=len(POSE_COLUMNS) - 1), max_size=4),
    extra=st.text(max_size=20),
)
def test_door_poses_random_numbers(rows, extra):
    lines = [",".join(POSE_COLUMNS)]
    lines += [",".join([repr(0.1 * i)] + [repr(v) for v in r]) for i, r in enumerate(rows)]
    content = "\n".join(lines) + "\n" + extra
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "demo_00_poses_world.csv"
        p.write_bytes(content.encode("utf-8", errors="surrogatepass"))
        try:
            out = load_door_poses(p)
        except DemoError as exc:
            assert str(p) in str(exc)
            return
        R = out["T_world_base"][:, :3, :3]
        assert np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max() <= 1e-3
