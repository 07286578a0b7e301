r"""Event statistics as differentiable JAX functions of the event magnitudes and of the trajectory.

The statistics of `jaxslip/_statistics/` are exact but piecewise constant in the magnitudes (a
histogram count jumps when an event crosses a bin edge), so their derivative is zero or undefined.
Here:

- **Smoothed histogram.** Each event spreads a unit of mass over the bins with a Gaussian kernel of
  width `bandwidth`, split by differences of the normal CDF,
  $$c_j = \sum_e \left[\Phi\!\left(\frac{e_{j+1} - \mu_e}{h}\right)
                       - \Phi\!\left(\frac{e_j - \mu_e}{h}\right)\right],
    \qquad P_j = \frac{c_j}{n_{\rm total}\,\Delta}.$$
  The differences telescope, so the mass in the bins is *exactly* the kernel mass inside the range
  (`sum(P) * bin_width = mean_e [Phi((hi - mu_e)/h) - Phi((lo - mu_e)/h)]`, 1 when the range covers
  every kernel) -- no quadrature error, unlike a kernel density evaluated at the bin centres. As
  `bandwidth -> 0` it becomes `magnitude_distribution`'s histogram.
- **b by least squares**: the paper's unweighted regression of ln P on the bin centres of the
  window, on the smoothed ln P.
- **b by maximum likelihood**: the truncated-exponential MLE of
  `_statistics/_maximum_likelihood.py`. The estimate solves the score equation `h(t) = r` with
  `t = b L`, `r = mean(mu - lo) / L` over the events in the window `[lo, hi]` of length L, and
  `h(t) = 1/t - 1/(e^t - 1)`. It is found by bisection, and differentiated by the
  implicit-function theorem (`jax.custom_jvp`, never through the iterations):
  `dt/dr = 1 / h'(t) = -1 / q(t)` with `q(t) = 1/t^2 - 1/(4 sinh^2(t/2))`, so
  $$\frac{\partial b}{\partial \mu_e} = -\frac{1}{n L^2 q(t)}\quad\text{for events in the window}.$$
  Which events are in the window is held fixed (an event crossing an edge is a jump, not a slope).
- **Event moments given the labels**: `M_e = sum of dx over the points with label e`, a segment sum,
  differentiable in the displacements while the labels (from `jaxslip.label_points` on the primal
  trajectory) are held fixed.

Natural-log magnitudes throughout (seismic log10 b = 1.5 x these b).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr
from jaxtyping import Array, ArrayLike, Float, Int

# The truncated exponential's scaled mean h and variance q (see
# `_statistics/_maximum_likelihood.py`): series below this |t|, closed forms above.
_SERIES_BELOW = 1e-2
_BISECTION_STEPS = 120


def _scaled_mean(t):
    """h(t) = 1/t - 1/(e^t - 1), the mean of (mu - lo)/L; h(-t) = 1 - h(t)."""
    a = jnp.abs(t)
    small = a < _SERIES_BELOW
    safe = jnp.where(small, 1.0, a)
    h_pos = 1.0 / safe - jnp.exp(-safe) / -jnp.expm1(-safe)
    h_pos = jnp.where(small, 0.5 - a / 12 + a**3 / 720 - a**5 / 30240, h_pos)
    return jnp.where(t < 0, 1.0 - h_pos, h_pos)


def _scaled_variance(t):
    """q(t) = -h'(t) = 1/t^2 - 1/(4 sinh^2(t/2)), even in t."""
    a = jnp.abs(t)
    small = a < _SERIES_BELOW
    safe = jnp.where(small, 1.0, a)
    q = 1.0 / safe**2 - jnp.exp(-safe) / jnp.expm1(-safe) ** 2
    return jnp.where(small, 1 / 12 - a**2 / 240 + a**4 / 6048, q)


@jax.custom_jvp
def _solve_score(r):
    """t with h(t) = r for r in (0, 1): bisection on the bracket [-1/(1-r), 1/r] (h decreasing,
    and 1 - 1/|t| < h(t) < 1/t on either side of 0)."""
    lo, hi = -1.0 / (1.0 - r), 1.0 / r

    def halve(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        above = _scaled_mean(mid) > r  # root lies right of mid
        return jnp.where(above, mid, lo), jnp.where(above, hi, mid)

    lo, hi = jax.lax.fori_loop(0, _BISECTION_STEPS, halve, (lo, hi))
    return 0.5 * (lo + hi)


@_solve_score.defjvp
def _solve_score_jvp(primals, tangents):
    (r,), (dr,) = primals, tangents
    t = _solve_score(r)
    return t, -dr / _scaled_variance(t)


def b_from_window_sums(count, total_offset, window: tuple[float, float]):
    r"""Maximum-likelihood b from the sufficient statistics of the events in the window.

    **Arguments:**

    - `count`: n, the number of events in `[lo, hi]` (>= 2 for a finite answer).
    - `total_offset`: `sum_e (mu_e - lo)` over those events.
    - `window`: `(lo, hi)`.

    **Returns:** b (nan where `count < 2` or every event sits at one edge).
    """
    lo, hi = window
    length = hi - lo
    count = jnp.asarray(count, float)
    r = total_offset / (jnp.maximum(count, 1.0) * length)
    valid = (count >= 2) & (r > 0) & (r < 1)
    t = _solve_score(jnp.where(valid, r, 0.5))
    return jnp.where(valid, t / length, jnp.nan)


def in_window(mu, window: tuple[float, float]):
    """1.0 for magnitudes in `[lo, hi]`, else 0.0, as a constant of differentiation."""
    mu = jax.lax.stop_gradient(jnp.asarray(mu))
    return ((mu >= window[0]) & (mu <= window[1])).astype(mu.dtype)


def b_maximum_likelihood(
    mu: Float[ArrayLike, " events"],
    window: tuple[float, float],
    weights: Float[ArrayLike, " events"] | None = None,
):
    r"""Maximum-likelihood b of the truncated exponential on `window`, differentiable in `mu`.

    The same estimate as `jaxslip.fit_b_maximum_likelihood(mu, window).b`, as a JAX function: the
    score equation is solved by bisection and differentiated implicitly (module docstring), giving
    `d b / d mu_e = -1 / (n L^2 q(b L))` for each event in the window and 0 outside.

    **Arguments:**

    - `mu`: magnitudes `ln M`.
    - `window`: `(lo, hi)`, finite, lo < hi (static).
    - `weights`: optional 0/1 (or fractional) weight per event, e.g. to drop padding.

    **Returns:** b, a scalar (nan with fewer than 2 events in the window).

    **Example:**

    ```python
    import jax, jax.numpy as jnp
    import jaxslip._gradients._smooth_statistics as ss
    mu = jnp.array([-5.0, -4.2, -3.9, -2.0, -1.5])
    b, db_dmu = jax.value_and_grad(ss.b_maximum_likelihood)(mu, (-5.5, -1.0))
    ```
    """
    mu = jnp.asarray(mu, float)
    inside = in_window(mu, window)
    if weights is not None:
        inside = inside * jax.lax.stop_gradient(jnp.asarray(weights, float))
    return b_from_window_sums(jnp.sum(inside), jnp.sum(inside * (mu - window[0])), window)


# ------------------------------------------------------------------------------------------------
# Smoothed histogram


def _cdf_difference(a, b):
    """Phi(b) - Phi(a) for a <= b, accurate in both tails."""
    return jnp.where(a > 0, ndtr(-a) - ndtr(-b), ndtr(b) - ndtr(a))


def bin_edges(mu_range: tuple[float, float], bin_width: float) -> np.ndarray:
    """Edges on integer multiples of `bin_width` covering `mu_range` (as `magnitude_distribution`)."""
    lo, hi = (float(x) for x in mu_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"mu_range=({lo}, {hi}) must be finite with lo < hi")
    if not (math.isfinite(bin_width) and bin_width > 0):
        raise ValueError(f"bin_width={bin_width} must be a positive number, e.g. 0.25")
    first = math.floor(lo / bin_width + 1e-9)
    stop = math.ceil(hi / bin_width - 1e-9)
    return np.arange(first, stop + 1) * bin_width


def smoothed_counts(
    mu: Float[ArrayLike, " events"],
    edges: Float[ArrayLike, " bins+1"],
    bandwidth: float,
    weights: Float[ArrayLike, " events"] | None = None,
) -> Float[Array, " bins"]:
    """Kernel mass of the events in each bin `[edges[j], edges[j+1])`, Gaussian kernel of width
    `bandwidth` (a plain histogram count when `bandwidth == 0`, not differentiable then)."""
    mu = jnp.asarray(mu, float)
    edges = jnp.asarray(edges, float)
    if bandwidth <= 0:
        mu = jax.lax.stop_gradient(mu)
        inside = (mu[:, None] >= edges[None, :-1]) & (mu[:, None] < edges[None, 1:])
        mass = inside.astype(float)
    else:
        z = (edges[None, :] - mu[:, None]) / bandwidth
        mass = _cdf_difference(z[:, :-1], z[:, 1:])
    if weights is not None:
        mass = mass * jnp.asarray(weights, float)[:, None]
    return jnp.sum(mass, axis=0)


def smoothed_log_density(
    mu: Float[ArrayLike, " events"],
    *,
    mu_range: tuple[float, float],
    bin_width: float = 0.25,
    bandwidth: float | None = None,
    n_total=None,
    weights=None,
):
    r"""Kernel-smoothed ln P(mu) on the bins covering `mu_range`, differentiable in `mu`.

    `P_j = c_j / (n_total * bin_width)` with the smoothed counts `c_j` of the module docstring;
    `sum(P) * bin_width` is exactly the kernel mass inside the bins over `n_total`.

    **Arguments:**

    - `mu`: magnitudes `ln M`.
    - `mu_range`: `(lo, hi)`; bins of `bin_width` on integer multiples of it cover it (static).
    - `bin_width`: bin width in mu.
    - `bandwidth`: kernel width (default `bin_width / 2`).
    - `n_total`: normalization (default: the number of events, or the sum of `weights`).
    - `weights`: optional weight per event (0 drops padding).

    **Returns:** `(centers, log_density)`: NumPy bin centres and the JAX array ln P (-inf where a
    bin holds no kernel mass at all).

    **Example:**

    ```python
    import numpy as np
    import jaxslip._gradients._smooth_statistics as ss
    mu = np.random.default_rng(0).exponential(1.0, 2000) - 5.0
    centers, log_p = ss.smoothed_log_density(mu, mu_range=(-5.0, -1.0))
    ```
    """
    bandwidth = 0.5 * bin_width if bandwidth is None else float(bandwidth)
    edges = bin_edges(mu_range, bin_width)
    counts = smoothed_counts(mu, edges, bandwidth, weights)
    if n_total is None:
        n_total = (
            jnp.asarray(mu).shape[0]
            if weights is None
            else jnp.sum(jax.lax.stop_gradient(jnp.asarray(weights, float)))
        )
    centers = edges[:-1] + 0.5 * bin_width
    return centers, jnp.log(counts) - jnp.log(jnp.asarray(n_total, float) * bin_width)


def least_squares_slope(x: Float[ArrayLike, " points"], y: Float[Array, " points"]):
    """Slope of the ordinary least-squares line of y on x (x fixed), differentiable in y."""
    x = jnp.asarray(x, float)
    xc = x - jnp.mean(x)
    return jnp.sum(xc * (y - jnp.mean(y))) / jnp.sum(xc * xc)


def window_centers(window: tuple[float, float], bin_width: float) -> np.ndarray:
    """Centres of the bins of width `bin_width` (edges on its multiples) inside `window`."""
    lo, hi = window
    edges = bin_edges(window, bin_width)
    centers = edges[:-1] + 0.5 * bin_width
    slack = 1e-9 * bin_width
    return centers[(centers >= lo - slack) & (centers <= hi + slack)]


def b_least_squares(
    mu: Float[ArrayLike, " events"],
    window: tuple[float, float],
    *,
    bin_width: float = 0.25,
    bandwidth: float | None = None,
    n_total=None,
    weights=None,
):
    r"""The paper's b (least squares of ln P = a - b mu over the bins of `window`), on the
    kernel-smoothed ln P, so it is differentiable in the magnitudes.

    As `bandwidth -> 0` it tends to `jaxslip.fit_b_least_squares(mu, window, bin_width=...)` (when
    no bin in the window is empty). Natural-log b.

    **Arguments:**

    - `mu`, `window`, `bin_width`: as for `fit_b_least_squares`.
    - `bandwidth`: kernel width (default `bin_width / 2`).
    - `n_total`, `weights`: as for `smoothed_log_density` (the normalization only shifts the
      intercept, not b).

    **Returns:** b, a scalar.
    """
    centers = window_centers(window, bin_width)
    if centers.size < 3:
        raise ValueError(
            f"window {window} holds {centers.size} bin centre(s) of width "
            f"{bin_width}; least squares needs >= 3 (widen it or narrow the bins)"
        )
    lo, hi = centers[0] - 0.5 * bin_width, centers[-1] + 0.5 * bin_width
    _, log_p = smoothed_log_density(
        mu,
        mu_range=(lo, hi),
        bin_width=bin_width,
        bandwidth=bandwidth,
        n_total=n_total,
        weights=weights,
    )
    return -least_squares_slope(centers, log_p)


# ------------------------------------------------------------------------------------------------
# Moments given the labels


def event_moments(
    dx: Float[ArrayLike, "steps blocks"], labels: Int[np.ndarray, "steps blocks"], n_clusters: int
) -> Float[Array, " clusters"]:
    r"""Moments `M_e = sum_{(n, i) in e} dx_i(n)` (paper Eq. 9) with the labels held fixed.

    **Arguments:**

    - `dx`: per-step displacements (a JAX array: differentiable).
    - `labels`: cluster label of each point, 0 for points that do not slip, 1..n_clusters
      otherwise (as `jaxslip.label_points` returns them for the primal trajectory). Concrete.
    - `n_clusters`: number of clusters (static).

    **Returns:** the moments in label order, shape (n_clusters,).

    **Example:**

    ```python
    import numpy as np, jax.numpy as jnp, jaxslip
    import jaxslip._gradients._smooth_statistics as ss
    dx = jnp.asarray(np.random.default_rng(0).random((100, 8)) * 1e-3)
    labels, n = jaxslip.label_points(np.asarray(dx) > 8e-4)
    mu = jnp.log(ss.event_moments(dx, labels, n))
    ```
    """
    dx = jnp.asarray(dx, float)
    segments = jnp.asarray(np.asarray(labels), jnp.int32)
    sums = jax.ops.segment_sum(dx.ravel(), segments.ravel(), num_segments=n_clusters + 1)
    return sums[1:]


def event_magnitudes(dx, labels, n_clusters: int) -> Float[Array, " clusters"]:
    """`mu_e = ln M_e` of `event_moments`."""
    return jnp.log(event_moments(dx, labels, n_clusters))
