"""Two ensembles of magnitudes on the same realizations, compared without treating correlated
events as independent (the helpers of `float32.py`).

The events of one realization are correlated in time (one large slip loads the next), so a
two-sample test on all events pooled would read that correlation as a difference. Everything
here therefore resamples or permutes whole realizations, which are independent:

- `sign_flip_test`: the pooled KS and Anderson-Darling statistics of ensemble A against B, and
  their p-values under the null hypothesis that within every realization A's and B's events are
  exchangeable (the two runs of one potential are two draws of the same process): A and B are
  swapped realization by realization (all 2^R swaps for R <= 12, else random ones).
- `per_realization`: the KS distance of A against B inside every realization, beside that of a
  null pair (a float64 run started 1e-7 away): a Wilcoxon signed-rank test of the difference
  over the realizations.
- `paired_statistics`: b (maximum likelihood and least squares) and mu_0 of both ensembles with
  jaxslip's bootstrap errors (over realizations), and the paired bootstrap error of each
  difference (the same resampled realizations for both ensembles).
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import scipy.stats

import jaxslip


def pooled_ks(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    return float(
        scipy.stats.ks_2samp(np.concatenate(a), np.concatenate(b), method="asymp").statistic
    )


def pooled_ad(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    with warnings.catch_warnings():  # its p-value is capped at 0.25 / 0.001: we permute instead
        warnings.simplefilter("ignore")
        return float(scipy.stats.anderson_ksamp([np.concatenate(a), np.concatenate(b)]).statistic)


def _swaps(n: int, limit: int, seed: int) -> np.ndarray:
    if n <= 12:
        return np.array(list(itertools.product((False, True), repeat=n)), bool)
    rng = np.random.default_rng(seed)
    return rng.random((limit, n)) < 0.5


def sign_flip_test(a, b, n_random: int = 2000, seed: int = 0) -> dict:
    """Pooled KS and AD statistics of `a` against `b` (lists of per-realization magnitudes) and
    their realization-level permutation p-values (see the module docstring)."""
    observed = {"ks": pooled_ks(a, b), "ad": pooled_ad(a, b)}
    swaps = _swaps(len(a), n_random, seed)
    null = {"ks": [], "ad": []}
    for swap in swaps:
        sa = [y if s else x for x, y, s in zip(a, b, swap)]
        sb = [x if s else y for x, y, s in zip(a, b, swap)]
        null["ks"].append(pooled_ks(sa, sb))
        null["ad"].append(pooled_ad(sa, sb))
    out = {"permutations": len(swaps), "exact": len(a) <= 12}
    for name, value in observed.items():
        values = np.asarray(null[name])
        # (count + 1) / (n + 1): a p-value a random permutation test can honestly give.
        out[name] = value
        out[f"{name}_p"] = float((np.sum(values >= value - 1e-12) + 1) / (len(values) + 1))
        out[f"{name}_null_median"] = float(np.median(values))
    return out


def per_realization(a, b, null) -> dict:
    """KS distance of a against b and of null against b inside each realization, and the
    Wilcoxon signed-rank test of their difference over realizations."""
    d_ab = np.array([scipy.stats.ks_2samp(x, y, method="asymp").statistic for x, y in zip(a, b)])
    d_null = np.array(
        [scipy.stats.ks_2samp(x, y, method="asymp").statistic for x, y in zip(null, b)]
    )
    diff = d_ab - d_null
    p = (
        float(scipy.stats.wilcoxon(diff).pvalue)
        if np.count_nonzero(diff) >= 5
        else math.nan  # too few non-zero differences for the test to say anything
    )
    return {
        "ks": d_ab.tolist(),
        "ks_null": d_null.tolist(),
        "median_ks": float(np.median(d_ab)),
        "median_ks_null": float(np.median(d_null)),
        "wilcoxon_p": p,
    }


def _point_statistics(mu: np.ndarray, window) -> tuple[float, float, float]:
    s = jaxslip.summarize(mu, window=window, n_bootstrap=0)
    return s.maximum_likelihood.b, s.least_squares.b, s.crossover.mu_0


def b_window(mu: np.ndarray, bin_width: float = 0.25) -> tuple[float, float]:
    """The paper's small-event window: the most populated bin to mu = -1 (as `summarize`)."""
    dist = jaxslip.magnitude_distribution(mu, bin_width=bin_width)
    return float(dist.centers[np.argmax(dist.counts)]), -1.0


def paired_statistics(a, b, window, n_bootstrap: int = 200, seed: int = 0) -> dict:
    """b (ML, LS) and mu_0 of ensembles a and b, their bootstrap errors over realizations, and
    the paired bootstrap error of each difference a - b."""
    names = ("b_ml", "b_ls", "mu_0")
    out = {}
    for label, ens in (("a", a), ("b", b)):
        mu = np.concatenate(ens)
        groups = np.concatenate([np.full(len(x), r) for r, x in enumerate(ens)])
        s = jaxslip.summarize(mu, groups=groups, window=window, n_bootstrap=n_bootstrap, seed=seed)
        fits = {
            "b_ml": (s.maximum_likelihood.b, s.maximum_likelihood.stderr),
            "b_ls": (s.least_squares.b, s.least_squares.stderr),
            "mu_0": (s.crossover.mu_0, s.crossover.stderr_mu_0),
        }
        out[label] = {
            "n_events": int(mu.size),
            **{n: v for n, (v, _) in fits.items()},
            **{f"{n}_stderr": e for n, (_, e) in fits.items()},
            "mu_0_error": s.crossover.mu_0_error,
        }
    rng = np.random.default_rng(seed)
    deltas = []
    for _ in range(n_bootstrap):
        pick = rng.integers(0, len(a), len(a))
        pa = _point_statistics(np.concatenate([a[i] for i in pick]), window)
        pb = _point_statistics(np.concatenate([b[i] for i in pick]), window)
        deltas.append(np.subtract(pa, pb))
    deltas = np.asarray(deltas)
    for i, n in enumerate(names):
        delta = out["a"][n] - out["b"][n]
        spread = float(np.nanstd(deltas[:, i], ddof=1))
        error = math.hypot(out["a"][f"{n}_stderr"], out["b"][f"{n}_stderr"])
        out[f"delta_{n}"] = delta
        out[f"delta_{n}_paired_stderr"] = spread
        # The issue's criterion: the difference against the statistics' own errors.
        out[f"delta_{n}_over_stderr"] = delta / error if error > 0 else math.nan
        out[f"delta_{n}_over_paired_stderr"] = delta / spread if spread > 0 else math.nan
    return out


def by_realization(run) -> list[np.ndarray]:
    """The magnitudes of every member of a jaxslip `Run`, one array each."""
    return [run.mu[run.member == r] for r in range(run.plan.batch)]


def compare(a, b, null, window=None, n_bootstrap: int = 200) -> dict:
    """Everything above for `a` (float32) against `b` (float64), lists of per-realization
    magnitudes on the same realizations, with `null` (float64, started 1e-7 away) as the noise
    floor."""
    window = b_window(np.concatenate(b)) if window is None else window
    return {
        "window": list(window),
        "events": {"a": sum(map(len, a)), "b": sum(map(len, b)), "null": sum(map(len, null))},
        "sign_flip": sign_flip_test(a, b),
        "sign_flip_null": sign_flip_test(null, b),
        "per_realization": per_realization(a, b, null),
        "statistics": paired_statistics(a, b, window, n_bootstrap),
        "statistics_null": paired_statistics(null, b, window, n_bootstrap),
    }


def event_keys(starts, first, last, duration) -> np.ndarray:
    """One row per event: (start step, first block, last block, duration), to match events."""
    return np.stack([np.asarray(x, np.int64) for x in (starts, first, last, duration)], axis=1)


def matching(keys_a, mu_a, keys_b, mu_b) -> dict:
    """How many events of two runs of one realization are the same event (same start, blocks and
    duration), and how far apart their magnitudes are: whether the two trajectories are still
    one trajectory, or have become two draws of one process."""
    matched, deltas = 0, []
    for ka, ma, kb, mb in zip(keys_a, mu_a, keys_b, mu_b):
        index_b = {tuple(k): i for i, k in enumerate(kb)}
        pairs = [(i, index_b[tuple(k)]) for i, k in enumerate(ka) if tuple(k) in index_b]
        matched += len(pairs)
        deltas += [abs(ma[i] - mb[j]) for i, j in pairs]
    total = max(sum(map(len, mu_a)), sum(map(len, mu_b)), 1)
    return {
        "matched_fraction": matched / total,
        "max_abs_delta_mu_matched": float(max(deltas)) if deltas else math.nan,
        "median_abs_delta_mu_matched": float(np.median(deltas)) if deltas else math.nan,
    }
