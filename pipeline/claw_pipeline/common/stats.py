"""Statistics the reports share: summaries of trial scores and success flags, and the two tests of a
difference of means (Welch's t-test and a permutation test), both through SciPy."""

import math
import warnings
from typing import Any

import numpy as np
from scipy import stats

WELCH = "Welch's t-test (unequal variances), two-sided"
PERMUTATION_RESAMPLES = 10_000
PERMUTATION_EXACT_LIMIT = 20_000
PERMUTATION_SEED = 0
PERMUTATION = (f"permutation test of the difference of means, two-sided (exact when there are at most "
               f"{PERMUTATION_EXACT_LIMIT:,} relabellings, else {PERMUTATION_RESAMPLES:,} random ones, seed {PERMUTATION_SEED})")


def score_summary(scores: list[float]) -> dict[str, Any]:
    """Mean, sample std and SEM of a list of trial scores."""
    n = len(scores)
    mean = sum(scores) / n
    std = math.sqrt(sum((s - mean) ** 2 for s in scores) / (n - 1)) if n > 1 else 0.0
    return {"mean": mean, "std": std, "sem": std / math.sqrt(n), "n": n, "scores": scores}


def success_summary(flags: list[bool]) -> dict:
    """Success rate and its standard error over problems (SEM = sample std / sqrt(n); None for n < 2)."""
    n = len(flags)
    x = np.asarray(flags, dtype=np.float64)
    rate = float(x.mean()) if n else None
    sem = float(x.std(ddof=1) / np.sqrt(n)) if n > 1 else None
    return {"success_rate": rate, "sem": sem, "successes": int(x.sum()), "n": n}


def welch_t_test(a: list[float], b: list[float]) -> dict[str, float | None]:
    """Welch's two-sided t-test of mean(a) != mean(b): t, Welch-Satterthwaite df and p.

    Both samples need n >= 2 (else everything is None). When both are constant the test has no
    spread to work with: p = 1 if the means are equal, else 0 (t = ±inf, df None); SciPy would
    give NaN there, which a report cannot compare."""
    na, nb = len(a), len(b)
    if na < 2 or nb < 2:
        return {"t": None, "df": None, "p": None}
    ma, mb = sum(a) / na, sum(b) / nb
    if np.var(a) + np.var(b) == 0.0:
        if ma == mb:
            return {"t": 0.0, "df": None, "p": 1.0}
        return {"t": math.copysign(math.inf, ma - mb), "df": None, "p": 0.0}
    with warnings.catch_warnings():
        # SciPy warns of "precision loss" when one sample is constant (a row that always succeeds);
        # its variance is exactly 0 there, so the test is exact.
        warnings.filterwarnings("ignore", "Precision loss occurred", RuntimeWarning)
        res = stats.ttest_ind(a, b, equal_var=False)
    return {"t": float(res.statistic), "df": float(res.df), "p": float(res.pvalue)}


def _abs_mean_difference(x: np.ndarray, y: np.ndarray, axis: int) -> np.ndarray:
    return np.abs(np.mean(x, axis=axis) - np.mean(y, axis=axis))


def permutation_test(a: list[float], b: list[float], resamples: int = PERMUTATION_RESAMPLES,
                     seed: int = PERMUTATION_SEED, exact_limit: int = PERMUTATION_EXACT_LIMIT) -> dict[str, Any]:
    """Two-sided permutation test of the difference of means: the share of relabellings of the pooled
    scores into groups of len(a) and len(b) whose |mean difference| is at least the observed one.

    Exact (every relabelling) when there are at most `exact_limit`; else `resamples` random ones from
    a generator seeded with `seed`, with p = (1 + hits) / (1 + resamples) so that it is never 0."""
    na, nb = len(a), len(b)
    if na == 0 or nb == 0:
        return {"p": None, "method": None, "resamples": 0}
    n_relabel = math.comb(na + nb, na)
    exact = n_relabel <= exact_limit
    # The statistic is |difference|, so "greater" is the two-sided test of the difference.
    res = stats.permutation_test((np.asarray(a, float), np.asarray(b, float)), _abs_mean_difference,
                                 permutation_type="independent", vectorized=True, alternative="greater",
                                 n_resamples=np.inf if exact else resamples, rng=np.random.default_rng(seed))
    return {"p": float(res.pvalue), "method": "exact" if exact else "monte_carlo",
            "resamples": n_relabel if exact else resamples}


PAIRED_POOLED = ("paired sign-flip permutation test, stratified by task: the statistic is the mean over tasks of "
                 "each task's mean paired difference (rows evaluated on the same seeds), two-sided (exact when there "
                 f"are at most {PERMUTATION_EXACT_LIMIT:,} sign patterns, else {PERMUTATION_RESAMPLES:,} random ones, "
                 f"seed {PERMUTATION_SEED})")


def paired_pooled_test(pairs: dict[str, tuple[list[float], list[float]]], resamples: int = PERMUTATION_RESAMPLES,
                       seed: int = PERMUTATION_SEED, exact_limit: int = PERMUTATION_EXACT_LIMIT) -> dict[str, Any]:
    """Is row a better than row b pooled over tasks? `pairs[task] = (a, b)`: the two rows' scores on
    the same trials (the same evaluation seed and training seed at each index).

    Under the null each pair's difference is as likely to have either sign, and the pairs are
    independent, so the null distribution flips every difference's sign independently; the task
    strata enter through the statistic, which weighs every task equally whatever its trial count:
    sum_s mean(d_s) / S. p = share of sign patterns with |statistic| at least the observed one
    (Monte Carlo: (1 + hits) / (1 + resamples)). Returns the pooled difference, each task's, and p."""
    if not pairs:
        raise ValueError("paired_pooled_test: no tasks given")
    diffs, weights, per_task = [], [], {}
    for task, (a, b) in pairs.items():
        if len(a) != len(b) or not a:
            raise ValueError(f"paired_pooled_test: task {task!r} has {len(a)} and {len(b)} scores; paired rows need "
                             "the same non-zero number of trials, in the same order")
        d = np.asarray(a, float) - np.asarray(b, float)
        diffs.append(d)
        weights.append(np.full(len(d), 1.0 / (len(pairs) * len(d))))
        per_task[task] = float(d.mean())
    d, w = np.concatenate(diffs), np.concatenate(weights)
    observed = float(np.sum(w * d))
    if not np.any(d):
        return {"difference": 0.0, "per_task": per_task, "p": 1.0, "method": "exact", "resamples": 1}
    exact = 2 ** len(d) <= exact_limit

    def statistic(x: np.ndarray, axis: int) -> np.ndarray:
        return np.abs(np.sum(w * x, axis=axis))

    # With one sample and permutation_type="samples", SciPy flips the sign of each observation.
    res = stats.permutation_test((d,), statistic, permutation_type="samples", vectorized=True, alternative="greater",
                                 n_resamples=np.inf if exact else resamples, rng=np.random.default_rng(seed))
    return {"difference": observed, "per_task": per_task, "p": float(res.pvalue),
            "method": "exact" if exact else "monte_carlo", "resamples": 2 ** len(d) if exact else resamples}
