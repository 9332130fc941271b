"""Curve-comparison metrics between a reproduced path and a demonstrated path (paths: :func:`_as_path`).

Pure numpy (plus the maintained ``dtw-python`` package for DTW); no file I/O, no plotting.
"""

from __future__ import annotations

import numpy as np

from rmpcli.engine._jit import njit as _njit
from rmpcli.errors import RmpError

__all__ = [
    "compare_paths",
    "dtw_distance",
    "dtw_matrix",
    "frechet_distance",
    "resample_arclength",
    "swept_area",
]


def _as_path(path: object, name: str = "path", min_points: int = 1) -> np.ndarray:
    """Validate ``path`` and return it as a float64 array of shape (N, d), d in {2, 3}.

    The conventions of every metric here: a *path* is a float array of shape ``(N, d)`` with ``N >= 1``
    points and ``d`` in ``{2, 3}``, in some length unit (e.g. mm); both paths compared must share ``d`` and
    unit. Distances (DTW, Fréchet) are in that length unit; :func:`swept_area` is in length². Time is
    ignored: only the sequence of points matters.

    Raises :class:`RmpError` when it is not numeric, not 2-D, has a bad ``d``, fewer than
    ``min_points`` rows, or non-finite values.
    """
    try:
        arr = np.asarray(path, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RmpError(f"{name}: cannot be read as a numeric array ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise RmpError(f"{name}: shape {arr.shape} is not valid; expected (N, d) with d = 2 or 3")
    if arr.shape[0] < min_points:
        raise RmpError(f"{name}: has {arr.shape[0]} points; at least {min_points} are needed")
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise RmpError(f"{name}: contains {bad} NaN/inf value(s); all coordinates must be finite")
    return arr


def _same_dim(a: np.ndarray, b: np.ndarray, names: str = "a, b") -> None:
    """Raise :class:`RmpError` unless paths ``a`` (N, d) and ``b`` (M, d) share ``d``."""
    if a.shape[1] != b.shape[1]:
        raise RmpError(f"{names}: dimensions differ (d = {a.shape[1]} vs {b.shape[1]}); they must match")


def _check_n(n: object) -> int:
    """Validate the number of resampled points (an int >= 2)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise RmpError(f"n = {n!r} is not valid; expected an integer >= 2")
    return int(n)


def resample_arclength(path: np.ndarray, n: int = 250) -> np.ndarray:
    """Resample a polyline to ``n`` points evenly spaced in arc length.

    Args:
        path: (N, d) points, d in {2, 3}, any length unit.
        n: number of output points, >= 2.

    Returns:
        (n, d) float64 points in the unit of ``path``. Point ``k`` lies at arc length
        ``k * L / (n - 1)`` along the polyline (``L`` its total length), found by linear
        interpolation on the cumulative arc length; the first and last points are exactly
        ``path[0]`` and ``path[-1]``. Consecutive duplicate points are dropped first. A path of
        zero length (one point, or all points equal) returns ``n`` copies of its point.

    Raises:
        RmpError: bad shape, non-finite values, or ``n`` < 2.
    """
    p = _as_path(path, "path")
    n = _check_n(n)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)  # (N-1,) segment lengths
    keep = np.concatenate(([True], seg > 0.0))  # drop consecutive duplicates
    p, seg = p[keep], seg[seg > 0.0]
    if p.shape[0] == 1:
        return np.repeat(p, n, axis=0)
    s = np.concatenate(([0.0], np.cumsum(seg)))  # (M,) cumulative arc length, strictly increasing
    s_new = np.linspace(0.0, s[-1], n)
    out = np.empty((n, p.shape[1]))
    for k in range(p.shape[1]):
        out[:, k] = np.interp(s_new, s, p[:, k])
    out[-1] = p[-1]  # exact endpoint despite rounding in cumsum
    return out


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Classic dynamic-time-warping distance between two paths.

    The accumulated Euclidean point-to-point cost along the optimal warping path with the
    ``symmetric1`` step pattern (steps (1,0), (0,1), (1,1), each of weight 1)::

        g[i, j] = |a_i - b_j| + min(g[i-1, j], g[i, j-1], g[i-1, j-1]),   result g[N-1, M-1]

    Not normalised by path length, not a root of summed squares. Computed by ``dtw-python``.

    Args:
        a: (N, d) points; b: (M, d) points; same d in {2, 3} and length unit.

    Returns:
        The distance, in the paths' length unit (sums over at least ``max(N, M)`` pairs, so it
        grows with the number of points).

    Raises:
        RmpError: bad shapes, mismatched ``d`` or non-finite values.
    """
    a = _as_path(a, "a")
    b = _as_path(b, "b")
    _same_dim(a, b)
    import dtw  # dtw-python; imported lazily (~0.3 s)

    res = dtw.dtw(a, b, dist_method="euclidean", step_pattern=dtw.symmetric1, distance_only=True)
    return float(res.distance)


def dtw_matrix(paths: list[np.ndarray]) -> np.ndarray:
    """Pairwise :func:`dtw_distance` matrix.

    Args:
        paths: K >= 1 paths, each (N_k, d) with a common d in {2, 3}.

    Returns:
        (K, K) float64 symmetric matrix, zero diagonal, entry (i, j) = DTW(paths[i], paths[j])
        in the paths' length unit.

    Raises:
        RmpError: empty list, or a bad / mismatched path.
    """
    if len(paths) == 0:
        raise RmpError("paths: the list is empty; give at least one (N, d) path")
    ps = [_as_path(p, f"paths[{i}]") for i, p in enumerate(paths)]
    for i, p in enumerate(ps[1:], start=1):
        _same_dim(ps[0], p, f"paths[0], paths[{i}]")
    k = len(ps)
    out = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1, k):
            out[i, j] = out[j, i] = dtw_distance(ps[i], ps[j])
    return out


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Discrete Fréchet distance (Eiter & Mannila 1994) between two paths.

    The minimum, over monotone couplings of the two point sequences (both starting at index
    0 and ending at the last index, each step advancing one or both), of the largest
    Euclidean distance between coupled points::

        c[i, j] = max(|a_i - b_j|, min(c[i-1, j], c[i, j-1], c[i-1, j-1])),   result c[N-1, M-1]

    Computed row by row in a compiled loop (numba, :func:`_frechet_table`): about 0.3 ms for
    250 x 250 (the numpy sweep over anti-diagonals it replaced took about 9 ms; ``rmp evaluate``
    computes 216 of them for the drawer task).

    Args:
        a: (N, d) points; b: (M, d) points; same d in {2, 3} and length unit.

    Returns:
        The distance, in the paths' length unit.

    Raises:
        RmpError: bad shapes, mismatched ``d`` or non-finite values.
    """
    a = _as_path(a, "a")
    b = _as_path(b, "b")
    _same_dim(a, b)
    return float(_frechet_table(a, b))


@_njit
def _frechet_table(a: np.ndarray, b: np.ndarray) -> float:
    """c[N-1, M-1] of :func:`frechet_distance`'s recursion, one row of c kept at a time."""
    n, m = a.shape[0], b.shape[0]
    d = a.shape[1]
    row = np.empty(m)
    for i in range(n):
        diag = np.inf  # c[i-1, j-1]
        for j in range(m):
            s = 0.0
            for k in range(d):
                e = a[i, k] - b[j, k]
                s += e * e
            dij = np.sqrt(s)
            if i == 0 and j == 0:
                best = -np.inf
            elif i == 0:
                best = row[j - 1]
            elif j == 0:
                best = row[0]
            else:
                best = min(row[j], row[j - 1], diag)
            up = row[j]  # c[i-1, j], the next cell's diagonal
            row[j] = max(dij, best)
            diag = up
    return row[m - 1]


def swept_area(a: np.ndarray, b: np.ndarray) -> float:
    """Swept error area between two paths matched by index (Khansari-Zadeh & Billard).

    Sum over ``i = 0 .. N-2`` of the area of the quadrilateral
    ``(a_i, a_{i+1}, b_{i+1}, b_i)``:

    - d = 2: shoelace formula, absolute value per quadrilateral (for a self-intersecting
      "bow-tie" quadrilateral, where the paths cross, this is the difference of its two lobes,
      as the shoelace formula gives).
    - d = 3: sum of the two triangle areas ``(a_i, a_{i+1}, b_{i+1})`` and
      ``(a_i, b_{i+1}, b_i)`` from cross products. For a planar convex quadrilateral this equals
      the d = 2 value.

    Args:
        a: (N, d) points; b: (N, d) points, same N >= 2 and d in {2, 3}, same length unit.
            Typically both resampled with :func:`resample_arclength` first.

    Returns:
        The area, in length² (e.g. mm²).

    Raises:
        RmpError: bad or mismatched shapes, or non-finite values.
    """
    a = _as_path(a, "a", min_points=2)
    b = _as_path(b, "b", min_points=2)
    if a.shape != b.shape:
        raise RmpError(f"a, b: shapes {a.shape} and {b.shape} differ; swept_area needs equal (N, d)")
    p0, p1, p2, p3 = a[:-1], a[1:], b[1:], b[:-1]  # each (N-1, d)
    if a.shape[1] == 2:
        quad = np.stack([p0, p1, p2, p3], axis=1)  # (N-1, 4, 2)
        x, y = quad[..., 0], quad[..., 1]
        xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
        areas = 0.5 * np.abs(np.sum(x * yn - xn * y, axis=1))
    else:
        t1 = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
        t2 = 0.5 * np.linalg.norm(np.cross(p2 - p0, p3 - p0), axis=1)
        areas = t1 + t2
    return float(np.sum(areas))


def compare_paths(repro: np.ndarray, demo: np.ndarray, n: int = 250) -> dict[str, float]:
    """Compare a reproduced path with a demonstration after arc-length resampling.

    Both paths are resampled to ``n`` points with :func:`resample_arclength` (so time
    parametrisation and stationary tails do not matter), then compared.

    Args:
        repro: (N, d) reproduced path; demo: (M, d) demonstrated path; same d in {2, 3} and
            length unit (e.g. mm).
        n: number of resampled points, >= 2. DTW scales roughly with ``n``.

    Returns:
        ``{"dtw": ..., "frechet": ..., "swept_area": ...}``: DTW (symmetric1 accumulated
        cost) and discrete Fréchet in the length unit, swept area in length².

    Raises:
        RmpError: bad or mismatched paths, or bad ``n``.
    """
    r = _as_path(repro, "repro")
    d = _as_path(demo, "demo")
    _same_dim(r, d, "repro, demo")
    r = resample_arclength(r, n)
    d = resample_arclength(d, n)
    return {
        "dtw": dtw_distance(r, d),
        "frechet": frechet_distance(r, d),
        "swept_area": swept_area(r, d),
    }


def dtw_stats(paths: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairwise DTW (K, K) (accumulated cost, path unit), each demo's mean DTW to the others (K,),
    and the outlier mask (K,): mean DTW above median + 3·1.4826·MAD (3 robust standard deviations);
    with fewer than ``MIN_DEMOS_FOR_OUTLIERS`` demos none is flagged (their median and MAD are too
    few numbers to tell an outlier: with 3 demos the MAD is the smaller of two gaps)."""
    k = len(paths)
    dmat = dtw_matrix(paths)
    mean = dmat.sum(1) / max(k - 1, 1)
    if k < MIN_DEMOS_FOR_OUTLIERS:
        return dmat, mean, np.zeros(k, dtype=bool)
    med = float(np.median(mean))
    mad = float(np.median(np.abs(mean - med))) or 1e-12
    return dmat, mean, mean > med + 3 * 1.4826 * mad


MIN_DEMOS_FOR_OUTLIERS = 5
