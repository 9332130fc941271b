"""RMP algebra: pullback, combine, resolve (Cholesky fast path and pseudo-inverse fallback)."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from rmpcli.rmp.core import CanonicalRMP, NaturalRMP, combine, pullback, pushforward, resolve
from rmpcli.rmp.taskmaps import RigidTransform


def _spd(rng, b, n, cond=10.0):
    a = rng.normal(size=(b, n, n))
    return a @ a.transpose(0, 2, 1) / n + np.eye(n) / cond


def test_pullback_matches_per_element_numpy():
    rng = np.random.default_rng(0)
    b, m, n = 4, 3, 7
    f, M = rng.normal(size=(b, m)), _spd(rng, b, m)
    J, jd = rng.normal(size=(b, m, n)), rng.normal(size=(b, m))
    fp, mp = pullback(*(torch.as_tensor(v) for v in (f, M, J, jd)))
    for i in range(b):
        np.testing.assert_allclose(fp[i].numpy(), J[i].T @ (f[i] - M[i] @ jd[i]), atol=1e-12)
        np.testing.assert_allclose(mp[i].numpy(), J[i].T @ M[i] @ J[i], atol=1e-12)
    fp32, mp32 = pullback(*(torch.as_tensor(v).float() for v in (f, M, J, jd)))
    assert fp32.dtype == torch.float32
    torch.testing.assert_close(fp32.double(), fp, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(mp32.double(), mp, atol=1e-4, rtol=1e-4)


def test_combine_and_forms():
    rng = np.random.default_rng(1)
    rmps = [(torch.as_tensor(rng.normal(size=(2, 4))), torch.as_tensor(_spd(rng, 2, 4))) for _ in range(3)]
    f, M = combine(rmps)
    torch.testing.assert_close(f, rmps[0][0] + rmps[1][0] + rmps[2][0])
    torch.testing.assert_close(M, rmps[0][1] + rmps[1][1] + rmps[2][1])
    with pytest.raises(ValueError):
        combine([])
    can = NaturalRMP(f, M).to_canonical()
    assert isinstance(can, CanonicalRMP)
    torch.testing.assert_close(can.to_natural().f, f, atol=1e-10, rtol=1e-10)
    x = torch.as_tensor(rng.normal(size=(2, 3)))
    y, yd = pushforward(RigidTransform(shift=[1.0, 0, 0]), x, x)
    torch.testing.assert_close(y, x - torch.tensor([1.0, 0, 0], dtype=x.dtype))


def test_resolve_positive_definite_is_a_solve():
    rng = np.random.default_rng(2)
    M, f = _spd(rng, 8, 7), rng.normal(size=(8, 7))
    a = resolve(torch.as_tensor(f), torch.as_tensor(M))
    np.testing.assert_allclose(a.numpy(), np.linalg.solve(M, f[..., None])[..., 0], rtol=1e-10, atol=1e-10)
    a32 = resolve(torch.as_tensor(f).float(), torch.as_tensor(M).float())
    assert a32.dtype == torch.float32
    np.testing.assert_allclose(a32.double().numpy(), a.numpy(), rtol=1e-3, atol=1e-3)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_resolve_singular_is_minimum_norm_least_squares(dtype):
    rng = np.random.default_rng(3)
    b, n = 6, 7
    M = _spd(rng, b, n)
    # elements 1, 3: exactly singular (a joint no leaf constrains)
    for i in (1, 3):
        M[i, 4, :] = M[i, :, 4] = 0.0
    # element 5: rank 4 through a random basis: round-off eigenvalues, Cholesky may "succeed"
    A = rng.normal(size=(n, 4))
    M[5] = A @ A.T
    f = rng.normal(size=(b, n))
    a = resolve(torch.as_tensor(f, dtype=dtype), torch.as_tensor(M, dtype=dtype))
    tol = 1e-9 if dtype == torch.float64 else 2e-3
    for i in range(b):
        ref = np.linalg.lstsq(M[i], f[i], rcond=1e-10)[0]  # minimum-norm least-squares solution
        np.testing.assert_allclose(a[i].double().numpy(), ref, rtol=tol, atol=tol * (1 + np.abs(ref).max()))
        np.testing.assert_allclose(a[i].double().numpy(), np.linalg.pinv(M[i], rcond=1e-10) @ f[i],
                                   rtol=tol, atol=tol * (1 + np.abs(ref).max()))


def test_resolve_all_singular_batch():
    M = torch.zeros(3, 2, 2, dtype=torch.float64)
    M[:, 0, 0] = 2.0
    f = torch.tensor([[2.0, 5.0]] * 3, dtype=torch.float64)
    a = resolve(f, M)
    torch.testing.assert_close(a, torch.tensor([[1.0, 0.0]] * 3, dtype=torch.float64))


def test_resolve_non_finite_rows_are_nan_and_others_solved():
    M = torch.eye(3, dtype=torch.float64).repeat(3, 1, 1)
    M[0, 1, 1] = float("nan")
    M[2, 2, 2] = 0.0  # singular, finite: pinv row
    f = torch.ones(3, 3, dtype=torch.float64)
    a = resolve(f, M)
    assert torch.isnan(a[0]).all()
    torch.testing.assert_close(a[1:], torch.tensor([[1.0, 1, 1], [1, 1, 0]], dtype=torch.float64))


@settings(max_examples=30, deadline=None)
@given(rank=st.integers(0, 5), seed=st.integers(0, 2**31 - 1))
def test_resolve_matches_lstsq_for_any_rank(rank, seed):
    rng = np.random.default_rng(seed)
    n = 5
    A = rng.normal(size=(n, rank))
    M = A @ A.T
    f = rng.normal(size=n)
    a = resolve(torch.as_tensor(f)[None], torch.as_tensor(M)[None])[0].numpy()
    ref = np.linalg.lstsq(M, f, rcond=1e-10)[0]
    np.testing.assert_allclose(a, ref, rtol=1e-7, atol=1e-7 * (1 + np.abs(ref).max()))
