"""The nominal demonstration: one shared by every subtask of the hand (``select_nominal.nominal=auto``),
each subtask's own (``per_subtask``) or a given index; checked against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from rmpcli.config.compose import compose
from rmpcli.demos.nominal import shared_nominal
from rmpcli.errors import ConfigError


def test_shared_nominal_follows_its_contract_on_random_tables():
    """Properties any "least summed relative mean DTW" must have, each checked without the formula:
    a demo least in every subtask is chosen; rescaling one subtask (its length unit) changes nothing;
    relabelling the demos relabels the choice."""
    rng = np.random.default_rng(3)
    for k, n_sub in itertools.product((3, 6, 10), (1, 2, 3)):
        for _ in range(20):
            means = {f"s{j}": rng.uniform(0.5, 2.0, k) * 10.0 ** rng.integers(-2, 3) for j in range(n_sub)}
            best = int(rng.integers(k))
            dominated = {s: np.where(np.arange(k) == best, m.min() * 0.5, m) for s, m in means.items()}
            assert shared_nominal(dominated) == best
            pick = shared_nominal(means)
            scaled = {s: m * (1000.0 if j == 0 else 1.0) for j, (s, m) in enumerate(means.items())}
            assert shared_nominal(scaled) == pick
            perm = rng.permutation(k)
            assert perm[shared_nominal({s: m[perm] for s, m in means.items()})] == pick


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

