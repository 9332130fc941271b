"""The engine's resolve q̈ = M^† f (rmpcli.engine.linalg) against direct solves and least squares."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rmpcli.engine.linalg import resolve


def _spd(rng, b, n):
    a = rng.normal(size=(b, n, n))
    return a @ a.transpose(0, 2, 1) + 0.1 * np.eye(n)


def test_resolve_positive_definite_is_a_solve():
    rng = np.random.default_rng(2)
    M, f = _spd(rng, 8, 7), rng.normal(size=(8, 7))
    np.testing.assert_allclose(resolve(f, M), np.linalg.solve(M, f[..., None])[..., 0], rtol=1e-10, atol=1e-10)


def test_resolve_singular_is_minimum_norm_least_squares():
    rng = np.random.default_rng(3)
    b, n = 6, 7
    M = _spd(rng, b, n)
    for i in (1, 3):  # exactly singular (a joint no leaf constrains)
        M[i, 4, :] = M[i, :, 4] = 0.0
    A = rng.normal(size=(n, 4))  # rank 4 through a random basis: round-off eigenvalues, Cholesky may "succeed"
    M[5] = A @ A.T
    f = rng.normal(size=(b, n))
    a = resolve(f, M)
    for i in range(b):
        ref = np.linalg.lstsq(M[i], f[i], rcond=1e-10)[0]  # minimum-norm least-squares solution
        np.testing.assert_allclose(a[i], ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(ref).max()))


def test_resolve_non_finite_rows_are_nan_and_others_solved():
    M = np.repeat(np.eye(3)[None], 3, axis=0)
    M[0, 1, 1] = np.nan
    M[2, 2, 2] = 0.0  # singular, finite: pinv row
    a = resolve(np.ones((3, 3)), M)
    assert np.isnan(a[0]).all()
    np.testing.assert_allclose(a[1:], [[1.0, 1, 1], [1, 1, 0]], atol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 7])
def test_resolve_all_singular_batch(n):
    M = np.zeros((3, n, n))
    M[:, 0, 0] = 2.0
    f = np.full((3, n), 5.0)
    f[:, 0] = 2.0
    ref = np.zeros((3, n))
    ref[:, 0] = 1.0
    np.testing.assert_allclose(resolve(f, M), ref, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(rank=st.integers(0, 5), seed=st.integers(0, 2**31 - 1))
def test_resolve_matches_lstsq_for_any_rank(rank, seed):
    rng = np.random.default_rng(seed)
    n = 5
    A = rng.normal(size=(n, rank))
    M = A @ A.T
    f = rng.normal(size=n)
    ref = np.linalg.lstsq(M, f, rcond=1e-10)[0]
    np.testing.assert_allclose(resolve(f[None], M[None])[0], ref, rtol=1e-7, atol=1e-7 * (1 + np.abs(ref).max()))
