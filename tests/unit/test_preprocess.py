"""Static-segment removal, smoothing, resampling and directions on synthetic data."""

import re

import numpy as np
import pytest
from helpers import assert_names

from rmpcli.demos.preprocess import (
    AUTO_END,
    AUTO_NOISE,
    AUTO_START,
    Cleaning,
    noise_level,
    preprocess_one,
    remove_static,
    resample,
    shift_to_origin,
    smooth,
    static_thresholds,
    unit_directions,
)
from rmpcli.errors import DemoError


def _with_static(n0=20, n1=30, n=100):
    t = np.linspace(0, 5, n0 + n + n1)
    s = np.r_[np.zeros(n0), np.linspace(0, 1, n), np.ones(n1)]
    return t, np.stack([10 * s, -5 * s], 1)


def test_static_segments_are_removed_at_both_ends():
    t, x = _with_static()
    t1, x1, n0, n1 = remove_static(t, x, threshold=1e-9)
    # 21 leading zeros (linspace starts at 0) and 31 trailing ones: the last static sample on
    # each side is kept
    assert (n0, n1) == (20, 30)
    assert t1[0] == 0.0 and len(x1) == len(x) - 50
    assert np.allclose(x1[0], 0) and np.allclose(x1[-1], [10, -5])


def test_auto_thresholds_follow_each_demo_s_excursion_and_cut_a_creeping_start():
    # 1 s creeping 0.006 rad at 30 Hz, then 2 rad in 3 s, then a 1 s final approach of 0.003 rad
    t = np.arange(0, 5, 1 / 30)
    s = np.interp(t, [0, 1, 4, 5], [0, 0.006, 2.0, 2.003])
    x = np.stack([s, np.zeros_like(s)], 1)
    th0, th1 = static_thresholds(x, "auto")
    ex0, ex1 = np.abs(s - s[0]).max(), np.abs(s - s[-1]).max()  # the excursions, by hand
    # the documented rule (docs/own-demos.md): 0.4 % of the excursion at the start, 0.04 % at the end
    assert ex0 > 1.99 and th0 == pytest.approx(0.004 * ex0) and th1 == pytest.approx(0.0004 * ex1)
    assert static_thresholds(x, 0.002) == (0.002, 0.002)
    _, _, n0, n1 = remove_static(t, x, "auto")
    assert n0 >= 29  # the creep (0.006 < 0.4 % of 2 rad) is cut: motion starts after t = 1 s
    assert n1 <= 9  # of the final approach only its last 0.8 mrad (0.04 % of 2 rad) is cut: ~0.27 s
    _, _, n0_fixed, _ = remove_static(t, x, 1e-3)
    assert n0_fixed < 10  # a fixed 1 mrad keeps most of the creep
    _, _, _, n1_fixed = remove_static(t, x, 1e-2)
    assert n1_fixed >= 29  # a fixed 1 cm-scale 0.01 rad cuts the whole final approach
    with pytest.raises(DemoError) as exc:
        remove_static(t, x, "fast")
    assert_names(exc.value, "preprocess.static_threshold", "fast", "auto")


def test_noise_level_recovers_the_std_of_white_noise_on_a_moving_signal():
    """The estimate against the std the noise was drawn with (7 joints, each 0.5 mrad), on a smooth
    2 rad motion sampled at 250 Hz; and 0 on noise-free piecewise-linear data."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 8.0, 1 / 250)
    s = np.clip((t - 2.0) / 4.0, 0.0, 1.0)
    clean = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, np.linspace(0.5, 2.0, 7))
    noisy = clean + rng.normal(0.0, 5e-4, clean.shape)
    assert noise_level(noisy) == pytest.approx(5e-4 * np.sqrt(7), rel=0.05)
    assert noise_level(np.stack([np.interp(t, [0, 4, 8], [0, 1, 1])] * 2, 1)) == 0.0


def test_auto_thresholds_rise_above_the_noise_so_a_noisy_rest_at_the_goal_is_cut():
    """A 2.5 rad reach with 2 s at rest before and after, 0.5 mrad encoder noise per joint: 0.04 % of the
    excursion (1 mrad) lies below the noise between two still samples (~2 mrad), and without the noise
    floor nothing at the end would count as static; with it the rest at the goal goes, the motion stays."""
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 7.0, 1 / 250)
    s = np.clip((t - 2.0) / 3.0, 0.0, 1.0)
    x = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, np.full(7, 2.5 / np.sqrt(7))) + rng.normal(0.0, 5e-4, (t.size, 7))
    th0, th1 = static_thresholds(x, "auto")
    floor = AUTO_NOISE * np.sqrt(2) * noise_level(x)
    assert AUTO_END * np.linalg.norm(x - x[-1], axis=1).max() < floor
    assert th1 == pytest.approx(floor) and th0 == pytest.approx(AUTO_START * np.linalg.norm(x - x[0], axis=1).max())
    t1, _, n0, n1 = remove_static(t, x, "auto")
    at_rest_end = int((t > 5.0).sum())
    assert n1 >= 0.9 * at_rest_end  # the 2 s at the goal are cut ...
    # ... and the 3 s of motion are kept but for its slowest ends (the first 10 mrad take ~0.2 s)
    assert 2.5 < t1[-1] <= 3.0
    _, _, _, n1_plain = remove_static(t, x, float(AUTO_END * np.linalg.norm(x - x[-1], axis=1).max()))
    assert n1_plain < 0.1 * at_rest_end  # the excursion rule alone keeps the noisy rest


def test_a_demo_that_never_moves_is_refused():
    t = np.linspace(0, 1, 50)
    with pytest.raises(DemoError) as exc:
        remove_static(t, np.zeros((50, 2)), threshold=1e-3, name="demo_07")
    assert_names(exc.value, "demo_07", "preprocess.static_threshold", "0.001")


def test_savgol_keeps_a_cubic_and_refuses_short_input():
    t = np.linspace(-1, 1, 41)
    x = np.stack([t**3 - t, 2 * t**2], 1)
    assert np.allclose(smooth(x, 15, 3), x, atol=1e-12)
    with pytest.raises(DemoError) as exc:
        smooth(x[:10], 15, 3, name="demo_03")
    assert_names(exc.value, "demo_03", re.compile(r"\b10\b"), "preprocess.smooth_window", "15")


def test_cubic_resampling_is_exact_on_a_cubic_and_evenly_spaced_in_time():
    t = np.sort(np.random.default_rng(0).uniform(0, 2, 40))
    x = np.stack([t**3, 1 - t], 1)
    tr, xr = resample(t, x, 200)
    assert np.allclose(np.diff(tr), np.diff(tr)[0])
    assert np.allclose(xr, np.stack([tr**3, 1 - tr], 1), atol=1e-10)


def test_directions_are_unit_and_follow_the_motion():
    t, x = _with_static()
    p = preprocess_one("d", t, x, Cleaning(static_threshold=1e-9, smooth_window=1, smooth_order=0, n_points=50))
    assert np.allclose(np.linalg.norm(p.u, axis=1), 1.0)
    assert np.allclose(p.u[5:-5], np.array([10, -5]) / np.hypot(10, 5), atol=1e-6)
    with pytest.raises(DemoError):
        unit_directions(np.zeros((5, 2)))


def test_shift_to_origin_per_demo_and_mean():
    t, x = _with_static()
    a = preprocess_one("a", t, x, Cleaning(static_threshold=1e-9, smooth_window=1, smooth_order=0, n_points=20))
    b = preprocess_one("b", t, x + 1.0, Cleaning(static_threshold=1e-9, smooth_window=1, smooth_order=0, n_points=20))
    shift_to_origin([a, b], "per_demo")
    assert np.allclose(a.x[-1], 0) and np.allclose(b.x[-1], 0)
    c = preprocess_one("c", t, x, Cleaning(static_threshold=1e-9, smooth_window=1, smooth_order=0, n_points=20))
    d = preprocess_one("d", t, x + 1.0, Cleaning(static_threshold=1e-9, smooth_window=1, smooth_order=0, n_points=20))
    shifts = shift_to_origin([c, d], "mean")
    assert np.allclose(shifts[0], shifts[1]) and np.allclose(c.x[-1] + d.x[-1], 0)
