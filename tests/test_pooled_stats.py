"""The pooled paired test Table 3 names (issue 37), against a brute-force enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from claw_pipeline.common.stats import paired_pooled_test


def brute_force_p(pairs: dict[str, tuple[list[float], list[float]]]) -> float:
    """Every sign pattern of every paired difference, written out in plain Python."""
    diffs = [(task, ai - bi) for task, (a, b) in pairs.items() for ai, bi in zip(a, b)]
    n_task = {task: len(a) for task, (a, _) in pairs.items()}

    def stat(signs):
        return abs(sum(s * d / (len(pairs) * n_task[t]) for s, (t, d) in zip(signs, diffs)))

    observed = stat([1] * len(diffs))
    patterns = list(itertools.product((1, -1), repeat=len(diffs)))
    return sum(stat(s) >= observed - 1e-12 for s in patterns) / len(patterns)


CASES = [
    {"push": ([1, 1, 0, 1], [0, 0, 0, 1]), "cover": ([1, 0, 1], [0, 0, 1])},
    {"push": ([0.5, 1.0, 0.0], [0.0, 1.0, 0.5]), "cover": ([2, 3, 0, 1, 1], [1, 0, 0, 1, 0]), "pc": ([0], [1])},
    {"push": ([0, 0, 1, 0, 1, 1], [1, 1, 1, 0, 0, 1])},
]


@pytest.mark.parametrize("pairs", CASES)
def test_exact_p_matches_the_brute_force_enumeration(pairs):
    got = paired_pooled_test(pairs)
    assert got["method"] == "exact"
    assert got["p"] == pytest.approx(brute_force_p(pairs), abs=1e-12)


def test_tasks_weigh_equally_whatever_their_trial_count():
    pairs = {"a": ([1.0] * 8, [0.0] * 8), "b": ([0.0, 0.0], [1.0, 0.0])}
    got = paired_pooled_test(pairs)
    assert got["per_task"] == {"a": 1.0, "b": -0.5}
    assert got["difference"] == pytest.approx((1.0 - 0.5) / 2)


def test_monte_carlo_is_close_to_exact_and_reproducible():
    rng = np.random.default_rng(3)
    pairs = {t: (list(rng.integers(0, 2, 9).astype(float)), list(rng.integers(0, 2, 9).astype(float))) for t in "xy"}
    exact = paired_pooled_test(pairs, exact_limit=2**18)
    mc = paired_pooled_test(pairs, exact_limit=100, resamples=20_000)
    assert mc["method"] == "monte_carlo" and exact["method"] == "exact"
    assert mc["p"] == pytest.approx(exact["p"], abs=0.02)
    assert paired_pooled_test(pairs, exact_limit=100, resamples=20_000)["p"] == mc["p"]


def test_a_clear_pooled_gain_is_significant_and_no_difference_is_not():
    pairs = {t: ([1.0] * 40, [0.0] * 30 + [1.0] * 10) for t in ("push", "cover", "pc")}
    assert paired_pooled_test(pairs)["p"] < 1e-3
    assert paired_pooled_test({"push": ([1, 0, 1], [1, 0, 1])})["p"] == 1.0


def test_unpaired_rows_are_refused_with_the_task_named():
    with pytest.raises(ValueError, match="'cover'"):
        paired_pooled_test({"push": ([1], [0]), "cover": ([1, 0], [1])})
