"""The summary of a run's magnitudes: b by both estimators, mu_0 and b', with their errors and
the text the CLI prints (`EventSummary`, `summarize`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._b_fit import BFit, _failed_b_fit
from ._bootstrap import _resamples
from ._checks import _check_bin_width, _check_count, _check_groups, _check_interval, _check_mu
from ._crossover import CrossoverFit, _fit_crossover
from ._distribution import _bins, magnitude_distribution
from ._least_squares import _fit_b_least_squares
from ._maximum_likelihood import _fit_b_maximum_likelihood, _window_columns
from ._warnings import LABELS, StatisticsWarning, format_error


@dataclasses.dataclass(frozen=True)
class EventSummary:
    """The magnitude statistics of one run or ensemble; `str(summary)` is the CLI's text.

    **Fields:**

    - `n_events`, `mu_max`, `fraction_positive` (events with mu > 0).
    - `window`: the b window `(lo, hi)` used (nan, nan if none could be chosen).
    - `window_is_automatic`: whether `window` was chosen as lo = centre of the most populated bin,
      hi = -1 (the paper's mu_0; see `summarize`).
    - `least_squares`, `maximum_likelihood`: `BFit`s of the natural-log b.
    - `crossover`: the `CrossoverFit` (mu_0, b').
    - `bin_width`, `n_groups` (`None`: no groups given).
    - `notes`: why fields are nan, if any are.
    - `warnings`: the `StatisticsWarning`s of the three fits (too few events or independent groups,
      no groups, no bootstrap spread, mu_0 at the edge of its range or bimodal), each with the
      `statistic` it concerns and a `kind`; `str(summary)` prints them in plain words.
    """

    n_events: int
    mu_max: float
    fraction_positive: float
    window: tuple[float, float]
    window_is_automatic: bool
    least_squares: BFit
    maximum_likelihood: BFit
    crossover: CrossoverFit
    bin_width: float
    n_groups: int | None
    notes: str
    warnings: tuple[StatisticsWarning, ...] = ()

    def format(self) -> str:
        """A short multi-line, human-readable text; no error is ever printed as 0 (an error the
        bootstrap cannot give reads "n/a", with the reason among the warnings)."""
        ls, ml, cross = self.least_squares, self.maximum_likelihood, self.crossover
        if self.n_groups is not None and self.n_groups >= 2:
            errors = f"errors: bootstrap over {self.n_groups} groups"
        else:
            errors = (
                "errors: no independent groups, so analytic for b and bootstrap over single events "
                "for mu_0, b' (too small for correlated events)"
            )
        how = "automatic: most populated bin to -1" if self.window_is_automatic else "given"
        lines = [
            (
                f"{self.n_events} events; mu_max = {self.mu_max:.3g}; "
                f"fraction with mu > 0 = {self.fraction_positive:.3g}"
            ),
            (
                "b (natural-log magnitude; seismic log10 b = 1.5 x this) for mu in "
                f"[{self.window[0]:.3g}, {self.window[1]:.3g}] ({how}):"
            ),
            (
                f"  maximum likelihood  b = {ml.b:.3f} +/- {format_error(ml.stderr)}  "
                f"({ml.n_used} events)"
            ),
            (
                f"  least squares       b = {ls.b:.3f} +/- {format_error(ls.stderr)}  "
                f"({ls.n_bins or 0} bins of {self.bin_width:g})"
            ),
            (
                f"crossover {_format_mu_0(cross)}; large-event slope b' = {cross.b_prime:.3f} "
                f"+/- {format_error(cross.stderr_b_prime)} (ln P = a' - b' mu)"
            ),
            errors,
        ]
        if self.warnings:
            lines.append("warnings:")
            lines += [f"  {line}" for line in _warning_lines(self.warnings)]
        if self.notes:
            lines.append(f"notes: {self.notes}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.format()


def _format_mu_0(cross: CrossoverFit) -> str:
    """mu_0 with its error, or why it has none: at the edge of its range, bimodal, locked."""
    if cross.mu_0_error == "at_edge":
        return (
            f"mu_0 = {cross.mu_0:.3f}: not determined (at the edge of its search range "
            f"[{cross.search_range[0]:.3f}, {cross.search_range[1]:.3f}])"
        )
    if cross.mu_0_error == "bimodal":
        listed = " or ".join(
            f"{value:.2f} ({share:.0%} of resamples)" for value, share in cross.modes
        )
        return (
            f"mu_0: {len(cross.modes)} distant values, {listed}; the fit of all events gives "
            f"{cross.mu_0:.2f}"
        )
    if cross.mu_0_error == "no_spread":
        return (
            f"mu_0 = {cross.mu_0:.3f} +/- < {cross.grid_step:g} (every resample gave the same "
            "breakpoint)"
        )
    return f"mu_0 = {cross.mu_0:.3f} +/- {format_error(cross.stderr_mu_0)}"


def _warning_lines(warnings: tuple[StatisticsWarning, ...]) -> list[str]:
    """One line per distinct message, naming every statistic it concerns; of the two b
    estimators' warnings of one kind, the maximum-likelihood one (they say the same)."""
    ml_kinds = {w.kind for w in warnings if w.statistic == "b_maximum_likelihood"}
    shown = [w for w in warnings if not (w.statistic == "b_least_squares" and w.kind in ml_kinds)]
    lines: dict[str, list[str]] = {}
    for warning in shown:
        lines.setdefault(warning.message, []).append(LABELS[warning.statistic])
    return [f"{', '.join(labels)}: {message}" for message, labels in lines.items()]


AUTOMATIC_WINDOW_END = -1.0


def summarize(
    mu,
    *,
    groups=None,
    window: tuple[float, float] | None = None,
    bin_width: float = 0.25,
    n_bootstrap: int = 200,
    seed: int = 0,
) -> EventSummary:
    """All magnitude statistics of a run: b by both estimators, mu_0 and b', with errors.

    The crossover fit runs from the most populated bin (below it the detection threshold thins the
    smallest events, so P(mu) is incomplete there) to the large-event peak (the most populated bin
    with mu > 0, when there is one): the paper fits b' "from mu_0 to the peak in the positive mu
    side". With `window=None` the b window is the paper's small-event range, from the most
    populated bin to `AUTOMATIC_WINDOW_END` = -1 (the paper's mu_0); it is fixed rather than taken
    from the fitted mu_0 because the two-segment fit is unstable where P(mu) is not two exponentials
    (measured at the standard set: the fitted mu_0 jumped between -3.9 and 1.9 across runs). The
    window is held fixed in the bootstrap, so its own uncertainty is not in the b errors. Data that
    cannot support a fit give nan fields and a `notes` string; only malformed input raises.

    The three fits share one set of bootstrap resamples, tallied once from per-group histograms
    and window sums (a resample is a weighted sum of its groups' rows), so the summary costs a
    few fits rather than 3 x `n_bootstrap`. Where a value or its error cannot mean much, a
    `StatisticsWarning` says why (`warnings`, printed in plain words): fewer than 100 events in a
    fitted slope, fewer than 5 independent groups, no groups, a bootstrap that never moves the
    value (its error is then nan, never 0), mu_0 at an end of its search range (not determined)
    or with two distant modes (both are reported). See `_statistics/_warnings.py` for why these
    thresholds.

    **Arguments:**

    - `mu`: 1-D array of all event magnitudes.
    - `groups`: optional group label per event (realization or time block) for the bootstrap.
    - `window`: `(lo, hi)` for b, or `None` for the automatic window.
    - `bin_width`: histogram bin width.
    - `n_bootstrap`: number of bootstrap resamples per statistic (0 switches it off).
    - `seed`: seed of the bootstrap's `numpy.random.Generator`.

    **Returns:**

    An `EventSummary`; `print(summary)` gives a short text.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    rng = np.random.default_rng(0)  # b = 1 up to mu_0 = -1, then b' = 1.5, continuous at mu_0
    small = rng.exponential(1.0, 20000) - 4.0
    mu = np.concatenate([small[small < -1.0], rng.exponential(1 / 1.5, 660) - 1.0])
    print(st.summarize(mu, groups=rng.integers(0, 20, mu.size), n_bootstrap=20))
    ```
    """
    mu = _check_mu(mu)
    groups = _check_groups(groups, mu.size)
    bin_width = _check_bin_width(bin_width)
    n_bootstrap = _check_count(n_bootstrap, "n_bootstrap", 0)
    if window is not None:
        window = _check_interval(window, "window")
    resamples = _resamples(groups, mu.size, n_bootstrap, seed, mu)
    n_groups = resamples.n_groups
    notes = []

    if mu.size:
        dist = magnitude_distribution(mu, bin_width=bin_width)
        mode_center = float(dist.centers[np.argmax(dist.counts)])
        mu_max, fraction_positive = float(mu.max()), float(np.mean(mu > 0))
    else:
        mode_center, mu_max, fraction_positive = math.nan, math.nan, math.nan
        notes.append("no events")
    upper = math.inf
    if mu.size:
        positive = dist.centers > 0
        if positive.any() and dist.counts[positive].max() > 0:
            peak = float(dist.centers[positive][np.argmax(dist.counts[positive])])
            # A peak at (or below) the mode leaves nothing to fit between them: fit to the end.
            upper = peak if peak > mode_center else math.inf

    if window is None and math.isfinite(mode_center) and mode_center < AUTOMATIC_WINDOW_END - 1:
        b_window = (mode_center, AUTOMATIC_WINDOW_END)
    elif window is None:
        b_window = None
        notes.append(
            f"the automatic b window runs from the most populated bin ({mode_center:.3g}) to "
            f"{AUTOMATIC_WINDOW_END}, which leaves less than one unit of mu; pass window=(lo, hi)"
        )
    else:
        b_window = window
    # Every resample's histogram (on the bins of all events) and window sums, tallied once for
    # the three fits: one matrix product over the groups (`_bootstrap.py`).
    labels, centres = _bins(mu, bin_width)
    columns = None if b_window is None else _window_columns(mu, b_window)
    histograms, sums = (
        resamples.tally(labels, centres.size, columns) if resamples.usable else (None, None)
    )
    tally = (labels, centres, histograms)
    fit_range = (mode_center, upper) if mu.size else (-math.inf, math.inf)
    crossover = _fit_crossover(mu, bin_width, 5, fit_range, resamples, tally)
    if not math.isfinite(crossover.mu_0):
        notes.append(f"crossover: {crossover.notes}")
    if b_window is None:
        no_window = ((math.nan, math.nan), n_groups, "no b window")
        least_squares = _failed_b_fit("least_squares", *no_window)
        maximum_likelihood = _failed_b_fit("maximum_likelihood", *no_window)
    else:
        least_squares = _fit_b_least_squares(mu, b_window, bin_width, resamples, tally)
        maximum_likelihood = _fit_b_maximum_likelihood(mu, b_window, resamples, sums)
    results = {
        "b (least squares)": least_squares,
        "b (maximum likelihood)": maximum_likelihood,
        "crossover": crossover,
    }
    if b_window is not None:
        notes += [
            f"{label}: {fit.notes}"
            for label, fit in (("b (least squares)", least_squares),
                               ("b (maximum likelihood)", maximum_likelihood))
            if math.isnan(fit.b)
        ]  # fmt: skip
    dropped = [
        f"{label} {result.n_bootstrap_failed}/{n_bootstrap}"
        for label, result in results.items()
        if result.n_bootstrap_failed
    ]
    if dropped:
        notes.append("failed bootstrap resamples dropped: " + ", ".join(dropped))
    return EventSummary(
        n_events=int(mu.size),
        mu_max=mu_max,
        fraction_positive=fraction_positive,
        window=b_window if b_window is not None else (math.nan, math.nan),
        window_is_automatic=window is None,
        least_squares=least_squares,
        maximum_likelihood=maximum_likelihood,
        crossover=crossover,
        bin_width=bin_width,
        n_groups=n_groups,
        notes="; ".join(notes),
        warnings=maximum_likelihood.warnings + least_squares.warnings + crossover.warnings,
    )
