"""The nominal demonstration: one shared by every subtask of the hand (``select_nominal.nominal=auto``),
each subtask's own (``per_subtask``) or a given index; checked against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from rmpcli.config.compose import compose
from rmpcli.errors import ConfigError
from rmpcli.stages.select_nominal import shared_nominal


def _brute_force(means: dict[str, np.ndarray]) -> int:
    """The index with the least sum over subtasks of mean / median, by listing every candidate."""
    k = len(next(iter(means.values())))
    best, best_score = -1, float("inf")
    for i in range(k):
        score = 0.0
        for m in means.values():
            srt = sorted(float(v) for v in m)
            med = srt[k // 2] if k % 2 else 0.5 * (srt[k // 2 - 1] + srt[k // 2])
            score += float(m[i]) / med
        if score < best_score:
            best, best_score = i, score
    return best


def test_shared_nominal_is_the_least_summed_relative_mean_dtw():
    rng = np.random.default_rng(3)
    for k, n_sub in itertools.product((3, 6, 10), (1, 2, 3)):
        for _ in range(20):
            means = {f"s{j}": rng.uniform(0.5, 2.0, k) * 10.0 ** rng.integers(-2, 3) for j in range(n_sub)}
            assert shared_nominal(means) == _brute_force(means)


def test_shared_nominal_weighs_subtasks_alike_whatever_their_length_scale():
    """Subtask b's DTW is 1000x larger (mm against m); a raw sum would follow b alone (demo 2), the
    relative sum picks demo 0, which is best in a and second in b."""
    means = {"a": np.array([1.0, 3.0, 2.9]), "b": np.array([1100.0, 1200.0, 1000.0])}
    assert int(np.argmin(means["a"] + means["b"])) == 2
    assert shared_nominal(means) == 0


def test_with_one_subtask_the_shared_nominal_is_its_own_least_mean_dtw():
    m = np.array([4.0, 1.5, 2.0, 7.0])
    assert shared_nominal({"only": m}) == 1


@pytest.mark.parametrize("value", ["first", -1, True])
def test_a_bad_nominal_choice_fails_when_the_config_is_composed(value):
    with pytest.raises(ConfigError, match="select_nominal.nominal"):
        compose(["task=drawer_closing", f"select_nominal.nominal={str(value).lower()}"])


def test_per_subtask_is_accepted():
    cfg = compose(["task=drawer_closing", "select_nominal.nominal=per_subtask"])
    assert cfg.select_nominal.nominal == "per_subtask"

