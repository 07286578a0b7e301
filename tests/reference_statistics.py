"""b and its window computed without the library (numpy, scipy): the references of tests that
check the statistics a command or a results file reports."""

import math

import numpy as np
import scipy.optimize


def minus_log_likelihood(b, x, length):
    """-sum ln f, f(x) = b e^{-b x} / (1 - e^{-b L}) on [0, L] (either sign of b)."""
    return -np.sum(np.log(abs(b)) - b * x - np.log(abs(-np.expm1(-b * length))))


def maximum_likelihood_b(mu, lo, hi) -> tuple[float, float, int]:
    """(b, analytic standard error, events used) of the exponential truncated to [lo, hi],
    by scipy's bounded minimization and a finite-difference curvature of the likelihood."""
    x = np.asarray(mu)[(mu >= lo) & (mu <= hi)] - lo
    found = scipy.optimize.minimize_scalar(
        minus_log_likelihood,
        bounds=(-20.0, 20.0),
        args=(x, hi - lo),
        method="bounded",
        options={"xatol": 1e-10},
    )
    h = 1e-4
    curvature = (
        minus_log_likelihood(found.x + h, x, hi - lo)
        - 2 * minus_log_likelihood(found.x, x, hi - lo)
        + minus_log_likelihood(found.x - h, x, hi - lo)
    ) / h**2
    return float(found.x), 1 / math.sqrt(curvature), int(x.size)


def histogram(mu, width=0.25):
    """Counts and bin centres of mu in bins of `width` on multiples of it."""
    edges = np.arange(np.floor(np.min(mu) / width), np.floor(np.max(mu) / width) + 2) * width
    counts, _ = np.histogram(mu, bins=edges)
    return counts, edges[:-1] + width / 2


def least_squares_b(mu, lo, hi, width=0.25) -> tuple[float, int]:
    """(b, bins used) of the paper's fit: a line through ln P (counts per unit mu over all
    events) of the non-empty bins whose centres lie in [lo, hi]."""
    counts, centres = histogram(mu, width)
    used = (counts > 0) & (centres >= lo - 1e-9) & (centres <= hi + 1e-9)
    slope = np.polyfit(centres[used], np.log(counts[used] / (np.size(mu) * width)), 1)[0]
    return float(-slope), int(used.sum())


def automatic_window(mu, width=0.25) -> tuple[float, float]:
    """The automatic b window: the most populated bin's centre to -1."""
    counts, centres = histogram(mu, width)
    return float(centres[np.argmax(counts)]), -1.0
