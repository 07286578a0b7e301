"""`BFit`, the result of either b estimator, and what both share: a fit of `ln P = a - b mu` with
its analytic and bootstrap errors (`_least_squares.py`, `_maximum_likelihood.py`)."""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Callable
from typing import Literal

import numpy as np

from ._bootstrap import _Resamples, _spread
from ._checks import _FitError
from ._warnings import StatisticsWarning, _count_warnings, _no_spread_warning

ErrorSource = Literal["bootstrap", "analytic", "unavailable"]


@dataclasses.dataclass(frozen=True)
class BFit:
    """A fit of `ln P = a - b mu` for the natural-log magnitude mu (seismic log10 b = 1.5 x this b).

    **Fields:**

    - `b`: the slope (natural-log magnitude); nan if the fit failed (see `notes`).
    - `stderr`: the error to quote (`error_source` says which): the bootstrap one when `groups`
      had >= 2 groups, else `stderr_analytic`; nan, never 0, when the bootstrap resamples all gave
      the same b (they cannot tell an error: see `warnings`).
    - `stderr_analytic`: regression standard error (least squares) or inverse observed Fisher
      information (maximum likelihood). Both treat events as independent.
    - `stderr_bootstrap`: standard deviation over bootstrap resamples (of groups, or of single
      events when no groups were given; nan when the bootstrap was off or impossible, or when
      every resample gave the same b).
    - `intercept`: a in `ln P = a - b mu`, with P normalized by all events handed in.
    - `window`: `(lo, hi)` in mu.
    - `n_used`: events inside the window (least squares: inside the bins used).
    - `n_bins`: histogram bins used (least squares), `None` for maximum likelihood.
    - `method`: `"least_squares"` or `"maximum_likelihood"`.
    - `n_groups`: bootstrap groups (`None`: no groups given).
    - `n_groups_used`: groups with at least one event in the window: the independent groups the
      error rests on (`None`: no groups given).
    - `n_bootstrap_ok`, `n_bootstrap_failed`: resamples used and dropped.
    - `error_source`: `"bootstrap"`, `"analytic"` or `"unavailable"` (`stderr` is nan).
    - `warnings`: `StatisticsWarning`s: too few events (< 100) or independent groups (< 5), no
      groups, no spread, many failed resamples.
    - `notes`: how the errors were obtained, and why a fit failed.
    """

    b: float
    stderr: float
    stderr_analytic: float
    stderr_bootstrap: float
    intercept: float
    window: tuple[float, float]
    n_used: int
    n_bins: int | None
    method: Literal["least_squares", "maximum_likelihood"]
    n_groups: int | None
    n_bootstrap_ok: int
    n_bootstrap_failed: int
    notes: str
    n_groups_used: int | None = None
    error_source: ErrorSource = "analytic"
    warnings: tuple[StatisticsWarning, ...] = ()

    def confidence_interval(self, level: float = 0.95) -> tuple[float, float]:
        """Normal-approximation interval `b -/+ z stderr` at confidence `level` in (0, 1)."""
        if not 0 < level < 1:
            raise ValueError(f"level={level!r} must lie in (0, 1), e.g. 0.95")
        half = statistics.NormalDist().inv_cdf(0.5 + 0.5 * level) * self.stderr
        return self.b - half, self.b + half


@dataclasses.dataclass(frozen=True)
class _Line:
    b: float
    intercept: float
    stderr: float
    n_used: int
    n_bins: int | None


def _failed_b_fit(
    method: Literal["least_squares", "maximum_likelihood"],
    window: tuple[float, float],
    n_groups: int | None,
    reason: str,
) -> BFit:
    return BFit(
        b=np.nan, stderr=np.nan, stderr_analytic=np.nan, stderr_bootstrap=np.nan, intercept=np.nan,
        window=window, n_used=0, n_bins=None, method=method, n_groups=n_groups,
        n_bootstrap_ok=0, n_bootstrap_failed=0, notes=f"fit failed: {reason}",
        error_source="unavailable",
    )  # fmt: skip


# Resampled b values within this (relative) distance of each other are the same value.
_SAME_B = 1e-9


def _fit_b(
    line: Callable[[np.ndarray], _Line],
    resampled: Callable[[_Resamples], np.ndarray],
    mu: np.ndarray,
    window: tuple[float, float],
    resamples: _Resamples,
    n_groups_used: int | None,
    method: Literal["least_squares", "maximum_likelihood"],
) -> BFit:
    """The fit `line(mu)` with its errors; `resampled(resamples)` gives b on every resample (nan
    where one cannot be fitted)."""
    try:
        fit = line(mu)
    except _FitError as error:
        return _failed_b_fit(method, window, resamples.n_groups, str(error))
    replicates = resampled(resamples)[:, None] if resamples.usable else np.zeros((0, 1))
    spread = _spread(replicates, resamples, np.array([_SAME_B * max(1.0, abs(fit.b))]))
    stderr_bootstrap = float(spread.stderr[0])
    grouped = resamples.n_groups is not None
    if grouped and math.isfinite(stderr_bootstrap):
        stderr, source, how = stderr_bootstrap, "bootstrap", "; stderr is the bootstrap one"
    elif grouped and spread.constant[0]:
        stderr, source = math.nan, "unavailable"
        how = "; stderr is unavailable: every resample gave the same b"
    else:
        stderr, source, how = fit.stderr, "analytic", "; stderr is the analytic one"
    statistic = "b_least_squares" if method == "least_squares" else "b_maximum_likelihood"
    # Points exactly on the line (to rounding): the analytic error is 0, i.e. none.
    exact = source == "analytic" and not stderr > _SAME_B * max(1.0, abs(fit.b))
    if exact:
        stderr, source = math.nan, "unavailable"
        how = "; stderr is unavailable: the analytic error is 0 (the points lie on the line)"
    warnings = _count_warnings(
        statistic,
        fit.n_used,
        f"the b window [{window[0]:.3g}, {window[1]:.3g}]",
        n_groups_used,
        grouped,
        spread.n_failed,
        resamples.n_bootstrap if resamples.usable else 0,
    )
    if spread.constant[0]:
        warnings.append(_no_spread_warning(statistic))
    if exact:
        warnings.append(
            StatisticsWarning(
                statistic,
                "no_spread",
                (
                    "the fitted points lie exactly on the line, so the analytic error is 0: no error "
                    "is available (too few distinct bins or events)"
                ),
            )
        )
    return BFit(
        b=fit.b,
        stderr=stderr,
        stderr_analytic=fit.stderr,
        stderr_bootstrap=stderr_bootstrap,
        intercept=fit.intercept,
        window=window,
        n_used=fit.n_used,
        n_bins=fit.n_bins,
        method=method,
        n_groups=resamples.n_groups,
        n_bootstrap_ok=spread.n_ok,
        n_bootstrap_failed=spread.n_failed,
        notes=spread.notes + how,
        n_groups_used=n_groups_used,
        error_source=source,
        warnings=tuple(warnings),
    )


def _groups_with(codes: np.ndarray | None, selected: np.ndarray) -> int | None:
    """Number of groups with at least one selected event (`None` without groups)."""
    if codes is None:
        return None
    return int(np.count_nonzero(np.bincount(codes[selected], minlength=1)))
