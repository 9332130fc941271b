"""The potential and its bias QP against independent answers."""

import numpy as np
import pytest
import torch

from rmpcli.errors import FitError
from rmpcli.learn.potential import Potential, _affine_at, fit_biases


def _arc(n=80, radius=10.0):
    """A quarter circle ending at the origin, (n, 2), and its unit directions."""
    th = np.linspace(0, np.pi / 2, n)
    x = np.stack([radius * np.cos(th), radius * np.sin(th)], 1) - [0.0, radius]
    u = np.gradient(x, axis=0)
    return x, u / np.linalg.norm(u, axis=1, keepdims=True)


def _random_potential(rng, m=3, t=30):
    c = rng.normal(size=(t, m))
    b = np.sort(rng.uniform(0, 5, t))[::-1].copy()
    return Potential(torch.tensor(c), torch.tensor(b), 0.7, 3.0, torch.tensor(rng.normal(size=m) * 0.1))


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(0)
    pot = _random_potential(rng)
    x = torch.tensor(rng.normal(size=(20, 3)) * 2)
    g = pot.grad(x)
    h = 1e-6
    fd = torch.stack([(pot.value(x + h * e) - pot.value(x - h * e)) / (2 * h) for e in torch.eye(3, dtype=x.dtype)], 1)
    assert torch.allclose(g, fd, atol=1e-7, rtol=1e-6)
    v, g2 = pot.value_and_grad(x)
    assert torch.allclose(v, pot.value(x)) and torch.allclose(g2, g)


def test_gradient_is_affine_in_biases():
    rng = np.random.default_rng(1)
    pot = _random_potential(rng)
    x = torch.tensor(rng.normal(size=(7, 3)))
    c, a = pot.grad_affine(x)
    assert torch.allclose(c + a @ pot.biases, pot.grad(x), atol=1e-12)


def test_gradient_finite_at_a_centre_and_far_away():
    rng = np.random.default_rng(2)
    pot = _random_potential(rng)
    x = torch.cat([pot.centers[:3], 1e6 * torch.ones(1, 3, dtype=torch.float64)])
    g = pot.grad(x)
    assert torch.isfinite(g).all()
    # far away the pull has unit slope (minus the small tilt): |∇Φ| -> ~1
    assert abs(float(g[-1].norm()) - 1.0) < 0.2


def _check_constraints(fit, x, sigma, eta):
    b = fit.biases
    assert b[-1] >= -1e-9
    assert np.all(b[1:] <= b[:-1] + 1e-9)
    pot = Potential(torch.tensor(x), torch.tensor(b), sigma, eta, torch.tensor(fit.tilt))
    g_goal = pot.grad(torch.tensor(x[-1:]))
    assert float(g_goal.norm()) < 1e-9


def test_qp_satisfies_every_constraint_and_matches_an_independent_bvls_solve():
    from scipy.optimize import lsq_linear

    x, u = _arc()
    sigma, eta, ridge, wgoal = 1.0, 2.0, 1e-6, 1e3
    fit = fit_biases(x, u, sigma=sigma, eta=eta, ridge=ridge, goal_weight=wgoal)
    _check_constraints(fit, x, sigma, eta)
    # independent solve: b = L·cumsum-from-the-end(δ), δ ≥ 0 turns the penalty QP into a
    # bounded least-squares problem (scipy BVLS)
    c, a = _affine_at(x, sigma, eta)
    length = np.linalg.norm(np.diff(x, axis=0), axis=1).sum()
    a = a * length
    n = len(x)
    rows = [a.reshape(-1, n) / np.sqrt(n), np.sqrt(ridge) * np.eye(n), np.sqrt(wgoal) * a[-1]]
    rhs = [-(u + c).reshape(-1) / np.sqrt(n), np.zeros(n), -np.sqrt(wgoal) * c[-1]]
    big_a, big_b = np.concatenate(rows), np.concatenate(rhs)
    tri = np.triu(np.ones((n, n)))  # b_t = Σ_{s ≥ t} δ_s
    delta = lsq_linear(big_a @ tri, big_b, bounds=(0, np.inf), method="bvls", tol=1e-14).x
    b_ref = tri @ delta * length

    def obj(b):
        return float(np.sum((big_a @ (b / length) - big_b) ** 2))

    # same optimum (the biases themselves are weakly determined along flat directions)
    assert abs(obj(fit.biases) - obj(b_ref)) <= 1e-5 * obj(b_ref)


def test_exact_goal_constraint_on_a_straight_line_needs_no_tilt():
    x = np.stack([np.linspace(-10, 0, 60), np.zeros(60)], 1)
    u = np.tile([1.0, 0.0], (60, 1))
    fit = fit_biases(x, u, sigma=1.0, eta=2.0, ridge=1e-6, goal_constraint="exact")
    assert fit.qp_grad_goal_norm < 1e-6
    _check_constraints(fit, x, 1.0, 2.0)
    assert fit.direction_error < 0.2


def test_fitted_field_follows_the_demonstration():
    x, u = _arc()
    fit = fit_biases(x, u, sigma=1.0, eta=2.0, ridge=1e-6)
    pot = Potential(torch.tensor(x), torch.tensor(fit.biases), 1.0, 2.0, torch.tensor(fit.tilt))
    g = pot.grad(torch.tensor(x[:-10])).numpy()
    cos = -(g * u[:-10]).sum(1) / np.linalg.norm(g, axis=1)
    assert np.median(cos) > 0.9


def test_bad_parameters_raise_fit_error():
    x, u = _arc()
    with pytest.raises(FitError, match="goal_constraint"):
        fit_biases(x, u, sigma=1.0, eta=2.0, ridge=0.0, goal_constraint="nope")
    with pytest.raises(FitError, match="sigma"):
        Potential(torch.tensor(x), torch.zeros(len(x), dtype=torch.float64), -1.0, 1.0)
