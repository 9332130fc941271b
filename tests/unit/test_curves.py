"""Tests for rmpcli.eval.curves against independent, hand-checkable answers."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from rmpcli.errors import RmpError
from rmpcli.eval.curves import (
    compare_paths,
    dtw_distance,
    dtw_matrix,
    frechet_distance,
    resample_arclength,
    swept_area,
)

# ---------------------------------------------------------------- independent references


def _dtw_reference(a: np.ndarray, b: np.ndarray) -> float:
    """Plain O(N M) DP, symmetric1: g[i,j] = d(i,j) + min(g[i-1,j], g[i,j-1], g[i-1,j-1])."""
    n, m = len(a), len(b)
    g = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(m):
            d = float(np.sqrt(np.sum((a[i] - b[j]) ** 2)))
            if i == 0 and j == 0:
                g[i, j] = d
                continue
            prev = min(
                g[i - 1, j] if i > 0 else np.inf,
                g[i, j - 1] if j > 0 else np.inf,
                g[i - 1, j - 1] if i > 0 and j > 0 else np.inf,
            )
            g[i, j] = d + prev
    return float(g[-1, -1])


def _frechet_recursive(a: np.ndarray, b: np.ndarray) -> float:
    """Eiter & Mannila's memoised recursion, written independently of the module."""

    @functools.cache
    def c(i: int, j: int) -> float:
        d = float(np.linalg.norm(a[i] - b[j]))
        if i == 0 and j == 0:
            return d
        if i == 0:
            return max(c(0, j - 1), d)
        if j == 0:
            return max(c(i - 1, 0), d)
        return max(min(c(i - 1, j), c(i - 1, j - 1), c(i, j - 1)), d)

    return c(len(a) - 1, len(b) - 1)


def _all_couplings(n: int, m: int):
    """Every monotone lattice path from (0, 0) to (n-1, m-1) with steps (1,0), (0,1), (1,1)."""

    def walk(i: int, j: int):
        if (i, j) == (n - 1, m - 1):
            yield [(i, j)]
            return
        for di, dj in ((1, 0), (0, 1), (1, 1)):
            if i + di < n and j + dj < m:
                for rest in walk(i + di, j + dj):
                    yield [(i, j), *rest]

    return list(walk(0, 0))


def _brute_force(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(DTW, Fréchet) by enumerating all couplings: min of the sum / of the max of costs."""
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    best_sum, best_max = np.inf, np.inf
    for path in _all_couplings(len(a), len(b)):
        costs = [d[i, j] for i, j in path]
        best_sum = min(best_sum, sum(costs))
        best_max = min(best_max, max(costs))
    return best_sum, best_max


# ---------------------------------------------------------------- resample_arclength


def test_resample_l_shape_exact_points() -> None:
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])  # length 4
    out = resample_arclength(path, 5)
    expected = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]], dtype=float)
    np.testing.assert_allclose(out, expected, atol=1e-12)
    out4 = resample_arclength(path, 4)  # arc lengths 0, 4/3, 8/3, 4
    np.testing.assert_allclose(out4, [[0, 0], [4 / 3, 0], [2, 2 / 3], [2, 2]], atol=1e-12)


def test_resample_drops_consecutive_duplicates() -> None:
    path = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0], [2.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    np.testing.assert_allclose(
        resample_arclength(path, 5), [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]], atol=1e-12
    )


def test_resample_equal_spacing_on_irregularly_sampled_line() -> None:
    rng = np.random.default_rng(1)
    s = np.sort(np.concatenate(([0.0, 1.0], rng.random(30))))
    direction = np.array([3.0, -4.0, 12.0]) / 13.0
    path = 5.0 + s[:, None] * 26.0 * direction  # a 26-unit straight segment, uneven samples
    out = resample_arclength(path, 14)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    np.testing.assert_allclose(steps, 2.0, rtol=1e-12)  # 26 / 13
    np.testing.assert_allclose(out[0], path[0])
    np.testing.assert_allclose(out[-1], path[-1])


def test_resample_equal_arclength_positions_on_corner_path() -> None:
    # the arc-length coordinate of each output point on the L path, measured independently
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]])
    out = resample_arclength(path, 9)
    s = np.where(out[:, 1] == 0.0, out[:, 0], 3.0 + out[:, 1])
    np.testing.assert_allclose(np.diff(s), 0.5, atol=1e-12)
    assert np.all((out[:, 1] == 0.0) | (out[:, 0] == 3.0))  # all on the polyline


def test_resample_zero_length() -> None:
    np.testing.assert_array_equal(resample_arclength(np.array([[1.0, 2.0]]), 7), np.tile([1.0, 2.0], (7, 1)))
    same = np.tile([1.0, -2.0, 3.0], (4, 1))
    out = resample_arclength(same, 3)
    assert out.shape == (3, 3)
    np.testing.assert_array_equal(out, same[:3])


def test_resample_default_n() -> None:
    assert resample_arclength(np.array([[0.0, 0.0], [1.0, 1.0]])).shape == (250, 2)


@pytest.mark.parametrize(
    "bad",
    [
        np.array([[0.0, np.nan], [1.0, 1.0]]),
        np.array([[0.0, np.inf], [1.0, 1.0]]),
        np.zeros(5),
        np.zeros((3, 4)),
        np.zeros((3, 1)),
        np.zeros((0, 2)),
        np.zeros((2, 2, 2)),
        [["a", "b"]],
    ],
)
def test_resample_rejects_bad_paths(bad: object) -> None:
    with pytest.raises(RmpError):
        resample_arclength(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("n", [1, 0, -3, 2.5, True, "10"])
def test_resample_rejects_bad_n(n: object) -> None:
    with pytest.raises(RmpError):
        resample_arclength(np.zeros((3, 2)), n)  # type: ignore[arg-type]


# ---------------------------------------------------------------- DTW


def test_dtw_identical_is_zero() -> None:
    a = np.random.default_rng(2).random((40, 2))
    assert dtw_distance(a, a) == 0.0


def test_dtw_translate_out_of_plane_is_n_times_offset() -> None:
    # every pair of points is >= |c| apart and the diagonal path (n cells) costs exactly |c|
    # per cell, so DTW = n |c| exactly.
    rng = np.random.default_rng(3)
    a = np.column_stack([rng.random((30, 2)) * 10.0, np.zeros(30)])
    b = a + np.array([0.0, 0.0, 0.7])
    assert dtw_distance(a, b) == pytest.approx(30 * 0.7, rel=1e-12)


def test_dtw_in_plane_translate_can_be_less_than_n_times_offset() -> None:
    # a straight, evenly sampled line shifted by one sample step h along itself: only the
    # first and last cells cost h, every other cell can be matched at zero cost: DTW = 2h.
    h, n = 0.5, 20
    a = np.column_stack([np.arange(n) * h, np.zeros(n)])
    b = a + np.array([h, 0.0])
    assert dtw_distance(a, b) == pytest.approx(2 * h, rel=1e-12)
    # and the diagonal path is always feasible: DTW(a, a + c) <= n |c| for any c
    c = np.array([0.3, -0.2])
    rng = np.random.default_rng(4)
    p = rng.random((25, 2))
    assert dtw_distance(p, p + c) <= 25 * np.linalg.norm(c) + 1e-12


def test_dtw_single_point_is_sum_of_distances() -> None:
    b = np.random.default_rng(5).random((12, 3))
    p = np.array([[0.5, 0.5, 0.5]])
    assert dtw_distance(p, b) == pytest.approx(np.linalg.norm(b - p, axis=1).sum(), rel=1e-12)


def test_dtw_matches_reference_dp_and_is_symmetric() -> None:
    rng = np.random.default_rng(6)
    for _ in range(6):
        d = int(rng.integers(2, 4))
        a = rng.normal(size=(int(rng.integers(1, 30)), d))
        b = rng.normal(size=(int(rng.integers(1, 30)), d))
        ref = _dtw_reference(a, b)
        assert dtw_distance(a, b) == pytest.approx(ref, rel=1e-10)
        assert dtw_distance(b, a) == pytest.approx(ref, rel=1e-10)


def test_dtw_and_frechet_match_brute_force_enumeration() -> None:
    rng = np.random.default_rng(7)
    for n, m in [(1, 4), (3, 3), (4, 5), (5, 4), (5, 5)]:
        a, b = rng.normal(size=(n, 2)), rng.normal(size=(m, 2))
        dtw_bf, frechet_bf = _brute_force(a, b)
        assert dtw_distance(a, b) == pytest.approx(dtw_bf, rel=1e-10)
        assert frechet_distance(a, b) == pytest.approx(frechet_bf, rel=1e-12)


def test_dtw_matrix() -> None:
    rng = np.random.default_rng(8)
    paths = [rng.random((k, 2)) for k in (5, 9, 7)]
    mat = dtw_matrix(paths)
    assert mat.shape == (3, 3)
    np.testing.assert_array_equal(np.diag(mat), 0.0)
    np.testing.assert_array_equal(mat, mat.T)
    assert mat[0, 2] == pytest.approx(_dtw_reference(paths[0], paths[2]), rel=1e-10)
    assert dtw_matrix([paths[0]]).shape == (1, 1)


def test_dtw_errors() -> None:
    with pytest.raises(RmpError):
        dtw_distance(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(RmpError):
        dtw_distance(np.array([[np.nan, 0.0]]), np.zeros((3, 2)))
    with pytest.raises(RmpError):
        dtw_matrix([])
    with pytest.raises(RmpError):
        dtw_matrix([np.zeros((3, 2)), np.zeros((3, 3))])


# ---------------------------------------------------------------- Fréchet


def test_frechet_matches_recursive_reference() -> None:
    rng = np.random.default_rng(9)
    for _ in range(15):
        d = int(rng.integers(2, 4))
        a = rng.normal(size=(int(rng.integers(1, 12)), d))
        b = rng.normal(size=(int(rng.integers(1, 12)), d))
        ref = _frechet_recursive(a, b)
        assert frechet_distance(a, b) == pytest.approx(ref, rel=1e-12)
        assert frechet_distance(b, a) == pytest.approx(ref, rel=1e-12)


def test_frechet_known_values() -> None:
    rng = np.random.default_rng(10)
    a = rng.random((20, 2))
    assert frechet_distance(a, a) == 0.0
    a3 = np.column_stack([a, np.zeros(20)])
    assert frechet_distance(a3, a3 + [0.0, 0.0, 1.5]) == pytest.approx(1.5, rel=1e-12)
    # two points vs one: the larger of the two distances
    assert frechet_distance(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([[0.0, 0.0]])) == pytest.approx(5.0)
    # the classic example where Fréchet >> Hausdorff: a path and its reverse
    line = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    assert frechet_distance(line, line[::-1]) == pytest.approx(1.0)


def test_frechet_errors() -> None:
    with pytest.raises(RmpError):
        frechet_distance(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(RmpError):
        frechet_distance(np.zeros((3, 2)), np.array([[0.0, np.inf]]))


# ---------------------------------------------------------------- swept area


def test_swept_area_parallel_segments() -> None:
    length, gap, n = 7.0, 0.4, 15
    x = np.linspace(0.0, length, n)
    a = np.column_stack([x, np.zeros(n)])
    b = np.column_stack([x, np.full(n, gap)])
    assert swept_area(a, b) == pytest.approx(length * gap, rel=1e-12)
    assert swept_area(b, a) == pytest.approx(length * gap, rel=1e-12)
    assert swept_area(a, a) == 0.0


def test_swept_area_3d_matches_2d_for_rotated_planar_paths() -> None:
    length, gap, n = 5.0, 1.25, 11
    x = np.linspace(0.0, length, n)
    a = np.column_stack([x, np.zeros(n), np.zeros(n)])
    b = np.column_stack([x, np.full(n, gap), np.zeros(n)])
    q, _ = np.linalg.qr(np.random.default_rng(11).normal(size=(3, 3)))  # a random rotation
    assert swept_area(a @ q.T + 2.0, b @ q.T + 2.0) == pytest.approx(length * gap, rel=1e-12)


def test_swept_area_single_square() -> None:
    a = np.array([[0.0, 0.0], [2.0, 0.0]])
    b = np.array([[0.0, 3.0], [2.0, 3.0]])
    assert swept_area(a, b) == pytest.approx(6.0)  # one 2 x 3 rectangle


def test_swept_area_errors() -> None:
    with pytest.raises(RmpError):
        swept_area(np.zeros((4, 2)), np.zeros((5, 2)))
    with pytest.raises(RmpError):
        swept_area(np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(RmpError):
        swept_area(np.zeros((4, 2)), np.full((4, 2), np.nan))


# ---------------------------------------------------------------- compare_paths


def test_compare_paths_ignores_sampling_and_stationary_tail() -> None:
    demo = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    repro = np.concatenate(
        [
            np.column_stack([np.linspace(0, 2, 301), np.zeros(301)]),
            np.column_stack([np.full(77, 2.0), np.linspace(0, 2, 77)]),
            np.tile([2.0, 2.0], (500, 1)),  # stationary tail
        ]
    )
    out = compare_paths(repro, demo, n=101)
    assert set(out) == {"dtw", "frechet", "swept_area"}
    for value in out.values():
        assert isinstance(value, float)
        assert value == pytest.approx(0.0, abs=1e-9)


def test_compare_paths_offset_line() -> None:
    demo = np.array([[0.0, 0.0], [10.0, 0.0]])
    repro = np.array([[0.0, 1.0], [4.0, 1.0], [10.0, 1.0]])
    out = compare_paths(repro, demo, n=50)
    assert out["frechet"] == pytest.approx(1.0)
    assert out["swept_area"] == pytest.approx(10.0)
    ref = _dtw_reference(resample_arclength(repro, 50), resample_arclength(demo, 50))
    assert out["dtw"] == pytest.approx(ref)


def test_compare_paths_errors() -> None:
    with pytest.raises(RmpError):
        compare_paths(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(RmpError):
        compare_paths(np.zeros((3, 2)), np.zeros((3, 2)), n=1)


def test_all_couplings_count() -> None:
    # sanity check of the brute-force helper: Delannoy numbers D(2,2)=13, D(3,4)=129
    assert len(_all_couplings(3, 3)) == 13
    assert len(_all_couplings(4, 5)) == 129
    assert _all_couplings(1, 1) == [[(0, 0)]]


def test_an_outlier_needs_enough_demos_to_be_told():
    """Six demos, one 4x further from the rest: flagged. Three demos with the same odd one: none
    flagged (the median and MAD of three numbers cannot tell an outlier)."""
    from rmpcli.eval.curves import dtw_stats

    s = np.linspace(0, 1, 40)[:, None]
    base = [np.hstack([s, 0.01 * k * s]) for k in range(5)]
    odd = np.hstack([s, 0.2 + 0 * s])
    _, _, flags6 = dtw_stats([*base, odd])
    assert flags6.tolist() == [False] * 5 + [True]
    _, mean3, flags3 = dtw_stats([base[0], base[1], odd])
    assert not flags3.any() and mean3.argmax() == 2  # still the furthest by mean DTW
