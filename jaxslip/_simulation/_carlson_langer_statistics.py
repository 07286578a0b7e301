"""Statistics of a Carlson-Langer run: its default b window and its bootstrap groups.

P(mu) of this chain has a spike of single-block events (85% of the events at alpha = 3, 1991 law)
at one magnitude mu_1, and a comb of few-block magnitudes above it; a b window that includes them
does not measure b. The default window is the reference's (benchmarks/carlson_langer/carlson_langer_reference.py):
from mu_1 + 1.5 to mu_1 + 6.5 for the 1991 law, mu_1 + 4.5 to mu_1 + 9.5 for the 1989 law
(`AbstractFrictionLaw.window_offsets`), mu_1 being the centre of the most populated bin. Moving an
edge by 0.5 moves b by about 0.05: give `window=` where it matters.
"""

from __future__ import annotations

import numpy as np

from .._statistics import bootstrap_groups_from_time, summarize


def single_block_magnitude(mu: np.ndarray, bin_width: float = 0.25) -> float:
    """mu_1: the centre of the most populated bin of width `bin_width` (the single-block spike)."""
    mu = np.asarray(mu, float)
    if mu.size == 0:
        return float("nan")
    edges = np.arange(np.floor(mu.min() / bin_width), np.ceil(mu.max() / bin_width) + 2)
    counts, edges = np.histogram(mu, bins=edges * bin_width)
    k = int(np.argmax(counts))
    return float(0.5 * (edges[k] + edges[k + 1]))


def default_window(mu: np.ndarray, law, bin_width: float = 0.25) -> tuple[float, float]:
    """The default b window of a Carlson-Langer run (see the module docstring)."""
    mu_1 = single_block_magnitude(mu, bin_width)
    lo, hi = law.window_offsets
    return (mu_1 + lo, mu_1 + hi)


def summarize_carlson_langer(
    run, *, param_index: int | None = None, window=None, bin_width: float = 0.25, **kwargs
):
    """`jaxslip.summarize` of a Carlson-Langer run's events (of one parameter set), in the
    default window unless one is given, bootstrapped over realizations (or, for one
    realization, over 10 blocks of its rows)."""
    plan = run.plan
    if plan.n_param_sets > 1 and param_index is None:
        raise ValueError(
            f"the run has {plan.n_param_sets} parameter sets; pass param_index=0.."
            f"{plan.n_param_sets - 1} to summarize one of them"
        )
    select = (
        np.ones(len(run.events), bool) if param_index is None else (run.param_index == param_index)
    )
    mu = run.events.mu[select]
    if plan.realizations >= 2:
        groups = run.member[select]
    else:
        start = run.events.step_start[select]
        span = int(start.max()) + 1 if start.size else 1
        groups = bootstrap_groups_from_time(start, max(1, -(-span // 10)))
    if window is None:
        window = default_window(mu, plan.params.law, bin_width)
    return summarize(mu, groups=groups, window=window, bin_width=bin_width, **kwargs)
