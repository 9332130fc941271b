"""The run summary prints no float noise: a distance far below the tolerance reads as a bound."""

from rmpcli.stages.pipeline import _small


def test_tiny_distances_read_as_a_bound_and_others_keep_three_digits():
    assert _small(3.4e-15, 1.0, "mm") == "< 0.001 mm"  # LASA: converged to rounding
    assert _small(0.0, 0.01, "m") == "< 1e-05 m"
    assert _small(0.0123, 1.0, "mm") == "0.0123 mm"
    assert _small(2.5, 1.0, "mm") == "2.5 mm"
