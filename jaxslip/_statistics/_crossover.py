"""The crossover mu_0 and the large-event slope b': a continuous two-segment fit of ln P(mu), with
an honest account of its errors (a breakpoint pinned at the end of its range, or jumping between
two distant values, has no standard error)."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np

from ._b_fit import _groups_with
from ._bootstrap import _Resamples, _resamples, _spread
from ._checks import _check_bin_width, _check_count, _check_groups, _check_interval, _check_mu
from ._distribution import _bins
from ._hinge import _GRID_PER_BIN, _MIN_BINS_PER_SIDE, _hinge_fits
from ._warnings import (
    MODE_GAP_BINS,
    MODE_MIN_SHARE,
    StatisticsWarning,
    _count_warnings,
    _no_spread_warning,
)

Mu0Error = Literal["bootstrap", "at_edge", "bimodal", "no_spread", "unavailable"]


@dataclasses.dataclass(frozen=True)
class CrossoverFit:
    """Continuous two-segment fit of ln P: `a - b mu` below `mu_0`, `a' - b' mu` above it.

    Natural-log magnitudes throughout (seismic log10 slopes are 1.5 x these). `b' > 0` means P falls
    above `mu_0`, `b' < 0` that it rises.

    **Fields:**

    - `mu_0`, `b`, `b_prime`, `intercept` (the small-event a); nan if the fit failed.
    - `stderr_mu_0`, `stderr_b`, `stderr_b_prime`: bootstrap standard errors (over groups, or over
      single events when no groups were given, which underestimates them); nan, never 0, where
      there is none (`mu_0_error` says why for mu_0).
    - `mu_0_error`: what `stderr_mu_0` is: `"bootstrap"`; `"at_edge"` (mu_0 sits at an end of
      `search_range`: not determined, so no error); `"bimodal"` (see `modes`); `"no_spread"`
      (every resample gave the same mu_0, to within `grid_step`); `"unavailable"` (no bootstrap).
    - `search_range`: `(lo, hi)`, where the breakpoint may lie (3rd to 3rd-last bin used).
    - `at_edge`: mu_0 at (within 1e-4 bin widths of) an end of `search_range`.
    - `edge_share`: share of the fitted resamples whose mu_0 sits at an end of its own range.
    - `modes`: `((value, share), ...)` of the distant modes of mu_0's bootstrap distribution when
      it has two or more (median of each part, share of resamples); `()` when it has one.
    - `bimodal`: `len(modes) >= 2`.
    - `rss`: count-weighted residual sum of squares of ln P (about chi-square with
      (bins used - 4) degrees of freedom when the two-segment model holds).
    - `n_bins_small`, `n_bins_large`: bins at or below / at or above `mu_0`.
    - `n_used`: events in the bins used; `n_used_small`, `n_used_large`: those at or below / at or
      above mu_0.
    - `bin_width`, `min_count`, `fit_range`: the settings used.
    - `n_groups`, `n_bootstrap_ok`, `n_bootstrap_failed`, `notes`: as in `BFit`; `n_groups_used`:
      groups with events in the bins used.
    - `warnings`: `StatisticsWarning`s (mu_0 at the edge, bimodal, no spread; too few events on
      a side, too few groups, no groups, many failed resamples).
    """

    mu_0: float
    b: float
    b_prime: float
    intercept: float
    stderr_mu_0: float
    stderr_b: float
    stderr_b_prime: float
    rss: float
    n_bins_small: int
    n_bins_large: int
    n_used: int
    bin_width: float
    min_count: int
    fit_range: tuple[float, float]
    n_groups: int | None
    n_bootstrap_ok: int
    n_bootstrap_failed: int
    notes: str
    mu_0_error: Mu0Error = "unavailable"
    search_range: tuple[float, float] = (math.nan, math.nan)
    at_edge: bool = False
    edge_share: float = math.nan
    modes: tuple[tuple[float, float], ...] = ()
    n_used_small: int = 0
    n_used_large: int = 0
    n_groups_used: int | None = None
    warnings: tuple[StatisticsWarning, ...] = ()

    @property
    def bimodal(self) -> bool:
        return len(self.modes) >= 2

    @property
    def grid_step(self) -> float:
        """The spacing of the breakpoint grid (`bin_width / 20`), before the polish."""
        return self.bin_width / _GRID_PER_BIN


# mu_0 within this many bin widths of an end of its range sits at that end (the polish stops
# within 1e-6 bin widths); resampled mu_0 within it of each other are the same value.
_AT_EDGE = 1e-4
_SAME_SLOPE = 1e-9


def _modes(values: np.ndarray, bin_width: float) -> tuple[tuple[float, float], ...]:
    """The distant modes of a sample (see `_warnings.py`): `((median, share), ...)` of the parts
    between gaps wider than `MODE_GAP_BINS` bin widths that hold `MODE_MIN_SHARE` of it; `()`
    unless there are at least two."""
    if values.size < 2:
        return ()
    ordered = np.sort(values)
    cuts = np.flatnonzero(np.diff(ordered) > MODE_GAP_BINS * bin_width) + 1
    parts = np.split(ordered, cuts)
    modes = tuple(
        (float(np.median(part)), part.size / ordered.size)
        for part in parts
        if part.size >= MODE_MIN_SHARE * ordered.size
    )
    return modes if len(modes) >= 2 else ()


def _failed(bin_width, min_count, fit_range, n_groups, notes) -> CrossoverFit:
    return CrossoverFit(
        mu_0=np.nan, b=np.nan, b_prime=np.nan, intercept=np.nan, stderr_mu_0=np.nan,
        stderr_b=np.nan, stderr_b_prime=np.nan, rss=np.nan, n_bins_small=0, n_bins_large=0,
        n_used=0, bin_width=bin_width, min_count=min_count, fit_range=fit_range,
        n_groups=n_groups, n_bootstrap_ok=0, n_bootstrap_failed=0, notes=notes,
    )  # fmt: skip


def _fit_crossover(
    mu: np.ndarray,
    bin_width: float,
    min_count: int,
    fit_range: tuple[float, float],
    resamples: _Resamples,
    tally=None,
) -> CrossoverFit:
    """`fit_crossover` on checked input, with given resamples (and, optionally, their histograms
    on the bins of all events: `tally = (labels, centres, histograms)`)."""
    labels, centres, histograms = tally if tally is not None else (*_bins(mu, bin_width), None)
    counts = np.bincount(labels, minlength=centres.size)
    fit = _hinge_fits(counts[None, :].astype(float), centres, bin_width, min_count, fit_range)
    if not fit.ok[0]:
        return _failed(
            bin_width,
            min_count,
            fit_range,
            resamples.n_groups,
            (
                f"fit failed: {int(fit.n_bins_used[0])} bin(s) with >= {min_count} events in the fit "
                f"range; the crossover fit needs >= {2 * _MIN_BINS_PER_SIDE} (more events, wider bins "
                "or a smaller min_count)"
            ),
        )
    mu_0 = float(fit.mu_0[0])
    use = fit.use[0]
    x = centres[use]
    search = (float(fit.search_range[0, 0]), float(fit.search_range[0, 1]))
    edge = _AT_EDGE * bin_width
    at_edge = min(abs(mu_0 - search[0]), abs(mu_0 - search[1])) <= edge
    if resamples.usable:
        if histograms is None:
            histograms = resamples.tally(labels, centres.size)[0]
        refits = _hinge_fits(histograms, centres, bin_width, min_count, fit_range)
        replicates = np.stack([refits.mu_0, refits.b, refits.b_prime], axis=1)
        ends = np.abs(refits.mu_0[:, None] - refits.search_range).min(axis=1) <= edge
    else:
        replicates, ends = np.zeros((0, 3)), np.zeros(0, bool)
    tolerance = np.array(
        [
            edge,
            _SAME_SLOPE * max(1.0, abs(float(fit.b[0]))),
            _SAME_SLOPE * max(1.0, abs(float(fit.b_prime[0]))),
        ]
    )
    spread = _spread(replicates, resamples, tolerance)
    kept = replicates[spread.ok] if spread.n_ok else np.zeros((0, 3))
    modes = _modes(kept[:, 0], bin_width)
    edge_share = float(np.mean(ends[spread.ok])) if spread.n_ok else math.nan
    stderr_mu_0 = float(spread.stderr[0])
    if at_edge:
        error, stderr_mu_0 = "at_edge", math.nan
    elif modes:
        error, stderr_mu_0 = "bimodal", math.nan
    elif spread.constant[0]:
        error = "no_spread"
    else:
        error = "bootstrap" if math.isfinite(stderr_mu_0) else "unavailable"

    n_small = int(counts[use][x <= mu_0].sum())
    n_large = int(counts[use][x >= mu_0].sum())
    in_fit = use[labels]
    n_groups_used = _groups_with(resamples.codes, in_fit)
    warnings = _crossover_warnings(
        mu_0,
        search,
        at_edge,
        edge_share,
        modes,
        error,
        n_small,
        n_large,
        n_groups_used,
        resamples,
        spread,
        bin_width,
    )
    return CrossoverFit(
        mu_0=mu_0,
        b=float(fit.b[0]),
        b_prime=float(fit.b_prime[0]),
        intercept=float(fit.intercept[0]),
        stderr_mu_0=stderr_mu_0,
        stderr_b=float(spread.stderr[1]),
        stderr_b_prime=float(spread.stderr[2]),
        rss=float(fit.rss[0]),
        n_bins_small=int(np.sum(x <= mu_0)),
        n_bins_large=int(np.sum(x >= mu_0)),
        n_used=int(counts[use].sum()),
        bin_width=bin_width,
        min_count=min_count,
        fit_range=fit_range,
        n_groups=resamples.n_groups,
        n_bootstrap_ok=spread.n_ok,
        n_bootstrap_failed=spread.n_failed,
        notes=spread.notes,
        mu_0_error=error,
        search_range=search,
        at_edge=bool(at_edge),
        edge_share=edge_share,
        modes=modes,
        n_used_small=n_small,
        n_used_large=n_large,
        n_groups_used=n_groups_used,
        warnings=tuple(warnings),
    )


def _crossover_warnings(
    mu_0,
    search,
    at_edge,
    edge_share,
    modes,
    error,
    n_small,
    n_large,
    n_groups_used,
    resamples,
    spread,
    bin_width,
) -> list[StatisticsWarning]:
    out = []
    if at_edge:
        end = "upper" if abs(mu_0 - search[1]) <= abs(mu_0 - search[0]) else "lower"
        out.append(
            StatisticsWarning(
                "mu_0",
                "at_edge",
                (
                    f"{mu_0:.3f} sits at the {end} end of its search range [{search[0]:.3f}, "
                    f"{search[1]:.3f}] ({_MIN_BINS_PER_SIDE} bins kept on each side): the two-segment "
                    "fit does not locate a crossover here, so mu_0 is not determined and has no error "
                    f"bar; b' then comes from the last {_MIN_BINS_PER_SIDE} bins only"
                ),
            )
        )
    elif math.isfinite(edge_share) and edge_share >= MODE_MIN_SHARE:
        out.append(
            StatisticsWarning(
                "mu_0",
                "at_edge",
                (
                    f"in {edge_share:.0%} of the bootstrap resamples mu_0 sits at an end of its search "
                    "range: its error is partly set by that range"
                ),
            )
        )
    if modes:
        listed = " and ".join(f"{value:.2f} ({share:.0%})" for value, share in modes)
        out.append(
            StatisticsWarning(
                "mu_0",
                "bimodal",
                (
                    f"its bootstrap distribution has {len(modes)} distant modes, {listed} of the "
                    "resamples: the data do not pick one crossover (b and b' of the two-segment fit "
                    "jump with it), so no single value or error bar is given"
                ),
            )
        )
    if error == "no_spread":
        out.append(
            StatisticsWarning(
                "mu_0",
                "no_spread",
                (
                    "every bootstrap resample gave the same mu_0 (to within the breakpoint grid's step "
                    f"{bin_width / _GRID_PER_BIN:g}): the breakpoint is locked to one bin centre, so its "
                    f"error is below what the histogram resolves (bins of {bin_width:g})"
                ),
            )
        )
    smaller = min(n_small, n_large)
    out += _count_warnings(
        "mu_0",
        smaller,
        "the " + ("small" if n_small <= n_large else "large") + "-event segment "
        "of the two-segment fit",
        n_groups_used,
        resamples.n_groups is not None,
        spread.n_failed,
        resamples.n_bootstrap if resamples.usable else 0,
    )
    if spread.constant[2]:
        out.append(_no_spread_warning("b_prime"))
    return out


def fit_crossover(
    mu,
    *,
    bin_width: float = 0.25,
    groups=None,
    n_bootstrap: int = 200,
    seed: int = 0,
    min_count: int = 5,
    fit_range: tuple[float, float] | None = None,
) -> CrossoverFit:
    """Crossover magnitude mu_0 and slopes b, b' from a continuous two-segment fit of ln P(mu).

    Least squares of `ln P = a - b mu` for `mu <= mu_0` and `a - b mu_0 - b' (mu - mu_0)` above,
    over the bins with at least `min_count` events (below ~5 events ln P is noisy and, since empty
    bins cannot enter, biased upwards). Bins are weighted by their count, the inverse of the Poisson
    variance of ln(count): unweighted, the few sparse large-event bins move the breakpoint by more
    than a unit of mu in some resamples. The breakpoint is scanned on a grid of `bin_width / 20`
    between the 3rd and the 3rd-last bin centre, so each side has >= 3 bins, then polished by a
    bounded 1-D search (Brent's, as `scipy.optimize.minimize_scalar(method="bounded")`, for all
    bootstrap resamples at once: `_hinge.py`). Natural-log slopes; `b' > 0` means falling,
    `b' < 0` rising.

    Honest errors: a mu_0 at an end of its search range is *not determined* (the fit wants its
    break beyond the range; `at_edge`, `stderr_mu_0` nan); a bootstrap distribution with two
    distant modes is reported as such (`modes`, nan error); a mu_0 the resamples never move is
    reported as below the resolution (`mu_0_error="no_spread"`, nan error). `warnings` says so in
    plain words, and also when a segment holds fewer than 100 events or fewer than 5 groups hold
    the events.

    The paper calls its b' "very rough", fits it "from mu_0 to the peak in the positive mu side" and
    describes P as *increasing* in the large-event region; if that segment rises, this sign
    convention gives a negative b' (the paper's "about 1.5" would read b' ~ -1.5). Use `fit_range`
    to stop the fit at that peak when the distribution rises and falls again.

    **Arguments:**

    - `mu`: 1-D array of all event magnitudes.
    - `bin_width`: histogram bin width.
    - `groups`: optional group label per event for the bootstrap.
    - `n_bootstrap`: number of bootstrap resamples (0 switches the bootstrap off).
    - `seed`: seed of the bootstrap's `numpy.random.Generator`.
    - `min_count`: minimum count of a bin to enter the fit.
    - `fit_range`: `(lo, hi)` range of bin centres to use (may be infinite); `None` uses all bins.
      Start it at the most populated bin when the detection threshold thins the smallest events
      (`summarize` does).

    **Returns:**

    A `CrossoverFit`; nan fields and `notes` if fewer than 6 bins qualify.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    rng = np.random.default_rng(0)  # b = 1 up to mu_0 = -1, then b' = 1.5, continuous at mu_0
    small = rng.exponential(1.0, 20000) - 4.0
    mu = np.concatenate([small[small < -1.0], rng.exponential(1 / 1.5, 660) - 1.0])
    fit = st.fit_crossover(mu, groups=rng.integers(0, 20, mu.size), n_bootstrap=20)
    print(f"mu_0 = {fit.mu_0:.2f} +/- {fit.stderr_mu_0:.2f}, b' = {fit.b_prime:.2f}")
    ```
    """
    mu = _check_mu(mu)
    bin_width = _check_bin_width(bin_width)
    groups = _check_groups(groups, mu.size)
    n_bootstrap = _check_count(n_bootstrap, "n_bootstrap", 0)
    min_count = _check_count(min_count, "min_count", 1)
    fit_range = (
        (-math.inf, math.inf)
        if fit_range is None
        else _check_interval(fit_range, "fit_range", finite=False)
    )
    return _fit_crossover(
        mu, bin_width, min_count, fit_range, _resamples(groups, mu.size, n_bootstrap, seed, mu)
    )
