"""What a scan stores of each point's `EventSummary`: the statistics, why each error is what it is
(never 0: nan with a flag that says why), and the warnings, as plain arrays for the dataset."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# Statistics per point, in the order of the dataset; all float64.
STATISTICS = (
    "fraction_positive",
    "mu_max",
    "b_least_squares",
    "b_least_squares_stderr",
    "b_maximum_likelihood",
    "b_maximum_likelihood_stderr",
    "mu_0",
    "mu_0_stderr",
    "b_prime",
    "b_prime_stderr",
    "window_lo",
    "window_hi",
)
PAPER_MU_0 = -1.0  # the paper's crossover, used to count small events where no mu_0 is fitted

# Why each error is what it is: one int8 per point, CF `flag_values` 0.. with these meanings.
STDERR_FLAG_MEANINGS = (
    "bootstrap",  # a bootstrap standard error over >= 2 independent groups
    "analytic",  # no bootstrap possible (one group, or n_bootstrap=0): the analytic error of
    # b, which treats the events as independent (too small)
    "no_spread",  # every bootstrap resample gave the same value: no error (nan)
    "at_edge",  # mu_0 at an end of its search range: not determined (nan)
    "bimodal",  # mu_0's bootstrap distribution has distant modes (nan; see mu_0_modes)
    "no_bootstrap",  # no bootstrap error: switched off, or fewer than 2 resamples fitted (nan)
    "not_fitted",  # the fit (or the point's run) failed: value and error nan
)
STDERR_FLAGS = (
    "b_least_squares_stderr_flag",
    "b_maximum_likelihood_stderr_flag",
    "mu_0_stderr_flag",
    "b_prime_stderr_flag",
)
# Per-point warnings, True where the statistic should not be trusted as stored.
WARNING_FLAGS = (
    "b_too_few_events",
    "b_too_few_groups",
    "mu_0_too_few_events",
    "mu_0_too_few_groups",
    "mu_0_at_edge",
    "mu_0_bimodal",
)
N_MODES = 2  # mu_0_modes keeps the two most populated modes


def _flag(meaning: str) -> int:
    return STDERR_FLAG_MEANINGS.index(meaning)


def _b_flag(fit) -> int:
    if not math.isfinite(fit.b):
        return _flag("not_fitted")
    if fit.error_source == "bootstrap":
        return _flag("bootstrap")
    if fit.error_source == "analytic":
        return _flag("analytic")
    return _flag(
        "no_spread" if any(w.kind == "no_spread" for w in fit.warnings) else "no_bootstrap"
    )


def _crossover_flags(cross) -> tuple[int, int]:
    if not math.isfinite(cross.mu_0):
        return _flag("not_fitted"), _flag("not_fitted")
    mu_0 = _flag("no_bootstrap" if cross.mu_0_error == "unavailable" else cross.mu_0_error)
    if math.isfinite(cross.stderr_b_prime):
        b_prime = _flag("bootstrap")
    else:
        b_prime = _flag(
            "no_spread"
            if any(w.statistic == "b_prime" and w.kind == "no_spread" for w in cross.warnings)
            else "no_bootstrap"
        )
    return mu_0, b_prime


def _has(warnings, statistics: tuple[str, ...], kinds: tuple[str, ...]) -> bool:
    return any(w.statistic in statistics and w.kind in kinds for w in warnings)


def point_statistics(summary, mu: np.ndarray) -> dict:
    """The dataset's per-point values of one `EventSummary` of the events `mu`."""
    ls, ml, cross = summary.least_squares, summary.maximum_likelihood, summary.crossover
    determined = math.isfinite(cross.mu_0) and cross.mu_0_error not in ("at_edge", "bimodal")
    out: dict[str, Any] = dict(
        n_small=int(np.sum(mu < (cross.mu_0 if determined else PAPER_MU_0))),
        n_groups=-1 if summary.n_groups is None else int(summary.n_groups),
        fraction_positive=summary.fraction_positive,
        mu_max=summary.mu_max,
        b_least_squares=ls.b,
        b_least_squares_stderr=ls.stderr,
        b_maximum_likelihood=ml.b,
        b_maximum_likelihood_stderr=ml.stderr,
        mu_0=cross.mu_0,
        mu_0_stderr=cross.stderr_mu_0,
        b_prime=cross.b_prime,
        b_prime_stderr=cross.stderr_b_prime,
        window_lo=summary.window[0],
        window_hi=summary.window[1],
    )
    mu_0_flag, b_prime_flag = _crossover_flags(cross)
    out.update(
        b_least_squares_stderr_flag=_b_flag(ls),
        b_maximum_likelihood_stderr_flag=_b_flag(ml),
        mu_0_stderr_flag=mu_0_flag,
        b_prime_stderr_flag=b_prime_flag,
    )
    b = ("b_maximum_likelihood",)
    warnings = summary.warnings
    out.update(
        b_too_few_events=math.isfinite(ml.b) and _has(warnings, b, ("few_events",)),
        b_too_few_groups=math.isfinite(ml.b) and _has(warnings, b, ("few_groups", "no_groups")),
        mu_0_too_few_events=_has(warnings, ("mu_0",), ("few_events",)),
        mu_0_too_few_groups=_has(warnings, ("mu_0",), ("few_groups", "no_groups")),
        mu_0_at_edge=bool(cross.at_edge),
        mu_0_bimodal=bool(cross.bimodal),
    )
    modes = sorted(cross.modes, key=lambda mode: -mode[1])[:N_MODES]
    out["mu_0_modes"] = np.array([m[0] for m in modes] + [math.nan] * (N_MODES - len(modes)))
    out["mu_0_mode_shares"] = np.array([m[1] for m in modes] + [math.nan] * (N_MODES - len(modes)))
    out["warnings"] = "; ".join(str(w) for w in warnings)
    return out


def unavailable_statistics() -> dict:
    """The per-point values where no statistics could be computed (nan, flagged not fitted)."""
    out: dict[str, Any] = {name: math.nan for name in STATISTICS}
    out.update({name: _flag("not_fitted") for name in STDERR_FLAGS})
    out.update({name: False for name in WARNING_FLAGS})
    out.update(
        n_groups=-1,
        mu_0_modes=np.full(N_MODES, math.nan),
        mu_0_mode_shares=np.full(N_MODES, math.nan),
        warnings="",
    )
    return out
