"""The potential (rmpcli.engine.potential) and its bias QP against independent answers."""

import numpy as np
import pytest
from helpers import assert_names
from scipy.special import logsumexp, softmax

from rmpcli.errors import FitError
from rmpcli.learn.potential import QP, Potential, _affine_at, fit_biases, resolve_sigma


def _arc(n=80, radius=10.0):
    """A quarter circle ending at the origin, (n, 2), and its unit directions."""
    th = np.linspace(0, np.pi / 2, n)
    x = np.stack([radius * np.cos(th), radius * np.sin(th)], 1) - [0.0, radius]
    u = np.gradient(x, axis=0)
    return x, u / np.linalg.norm(u, axis=1, keepdims=True)


def _random_potential(rng, m=3, t=30):
    c = rng.normal(size=(t, m))
    b = np.sort(rng.uniform(0, 5, t))[::-1].copy()
    return Potential(c, b, 0.7, 3.0, rng.normal(size=m) * 0.1)


def _direct_value(pot, x):
    """Φ(x) straight from docs/method.md §3 with numpy/scipy (every centre, no window)."""
    d = x[:, None, :] - pot.centers[None]
    r = np.linalg.norm(d, axis=-1)
    w = softmax(-(r**2) / (2 * pot.sigma**2), axis=1)
    perp = logsumexp(np.stack([pot.eta * r, -pot.eta * r]), axis=0) / pot.eta
    return (w * (perp + pot.biases)).sum(1) - (x - pot.centers[-1]) @ pot.tilt


def test_value_matches_the_formula_evaluated_directly():
    rng = np.random.default_rng(3)
    pot = _random_potential(rng)
    x = rng.normal(size=(50, 3)) * 2
    np.testing.assert_allclose(pot.value(x), _direct_value(pot, x), rtol=1e-12, atol=1e-12)
    # a realistic potential (200 centres 3 mm apart, σ = 1 cm): the skipped far centres change nothing
    t = np.linspace(0, 1, 200)[:, None]
    c = np.hstack([0.6 * (1 - t), 0.1 * np.sin(3 * t), 0.05 * t])
    real = Potential(c, np.linspace(0.7, 0, 200), 0.01, 100.0)
    y = c[rng.integers(0, 200, 40)] + rng.normal(0, 0.01, (40, 3))
    np.testing.assert_allclose(real.value(y), _direct_value(real, y), rtol=1e-13)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(0)
    pot = _random_potential(rng)
    x = rng.normal(size=(20, 3)) * 2
    g = pot.grad(x)
    h = 1e-6
    fd = np.stack([(_direct_value(pot, x + h * e) - _direct_value(pot, x - h * e)) / (2 * h) for e in np.eye(3)], 1)
    np.testing.assert_allclose(g, fd, atol=1e-7, rtol=1e-6)
    v, g2 = pot.value_and_grad(x)
    np.testing.assert_array_equal(v, pot.value(x))
    np.testing.assert_array_equal(g2, g)


def test_gradient_is_affine_in_biases():
    rng = np.random.default_rng(1)
    pot = _random_potential(rng)
    x = rng.normal(size=(7, 3))
    c, a = pot.grad_affine(x)
    np.testing.assert_allclose(c + a @ pot.biases, pot.grad(x), atol=1e-12)


def test_gradient_finite_at_a_centre_and_far_away():
    rng = np.random.default_rng(2)
    pot = _random_potential(rng)
    x = np.concatenate([pot.centers[:3], 1e6 * np.ones((1, 3))])
    g = pot.grad(x)
    assert np.isfinite(g).all()
    # far away the pull has unit slope (minus the small tilt): |∇Φ| -> ~1
    assert abs(float(np.linalg.norm(g[-1])) - 1.0) < 0.2


def _check_constraints(fit, x, sigma, eta):
    b = fit.biases
    assert b[-1] >= -1e-9
    assert np.all(b[1:] <= b[:-1] + 1e-9)
    pot = Potential(x, b, sigma, eta, fit.tilt)
    g_goal = pot.grad(x[-1:])
    assert float(np.linalg.norm(g_goal)) < 1e-9


def test_qp_satisfies_every_constraint_and_matches_an_independent_bvls_solve():
    from scipy.optimize import lsq_linear

    x, u = _arc()
    sigma, eta, ridge, wgoal = 1.0, 2.0, 1e-6, 1e3
    fit = fit_biases(x, u, QP(sigma=sigma, eta=eta, ridge=ridge, goal_weight=wgoal))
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
    fit = fit_biases(x, u, QP(sigma=1.0, eta=2.0, ridge=1e-6, goal_constraint="exact"))
    assert fit.qp_grad_goal_norm < 1e-6
    _check_constraints(fit, x, 1.0, 2.0)
    assert fit.direction_error < 0.2


def test_fitted_field_follows_the_demonstration():
    x, u = _arc()
    fit = fit_biases(x, u, QP(sigma=1.0, eta=2.0, ridge=1e-6))
    pot = Potential(x, fit.biases, 1.0, 2.0, fit.tilt)
    g = pot.grad(x[:-10])
    cos = -(g * u[:-10]).sum(1) / np.linalg.norm(g, axis=1)
    assert np.median(cos) > 0.9


def test_bad_parameters_raise_fit_error():
    x, u = _arc()
    with pytest.raises(FitError, match="goal_constraint"):
        fit_biases(x, u, QP(sigma=1.0, eta=2.0, ridge=0.0, goal_constraint="nope"))
    with pytest.raises(FitError, match="sigma"):
        Potential(x, np.zeros(len(x)), -1.0, 1.0)


def test_sigma_auto_scales_with_the_mean_path_length_and_a_number_is_kept():
    # the quarter circle's length is pi/2 x radius; two demos of it at two sizes
    lengths = [np.linalg.norm(np.diff(_arc(radius=r)[0], axis=0), axis=1).sum() for r in (10.0, 20.0)]
    assert lengths[0] == pytest.approx(5 * np.pi, rel=1e-3) and lengths[1] == pytest.approx(10 * np.pi, rel=1e-3)
    sigma, rule = resolve_sigma("auto", 0.02, lengths)
    assert sigma == pytest.approx(0.02 * 7.5 * np.pi, rel=1e-3)
    assert rule == {"rule": "auto", "per_length": 0.02, "mean_path_length": pytest.approx(7.5 * np.pi, rel=1e-3)}
    assert resolve_sigma(0.5, 0.02, lengths) == (0.5, {"rule": "fixed"})
    with pytest.raises(FitError) as exc:
        resolve_sigma("auto", 0.02, [0.0, 0.0])
    assert_names(exc.value, "potential.sigma", "auto")
