r"""Heavy tails of additive gradient terms: is a sum's standard error meaningful?

A pathwise gradient is a sum over windows, a smoothed or finite-difference one a combination of
per-realization statistics. If a few terms (windows holding a large slip, where the tangent
explodes) carry most of the sum, its standard error is meaningless. `tail_diagnostics` reports the
excess kurtosis, the share of the sum of squares held by the largest 1 % of terms,
`max |term| / |sum|`, and the Hill estimate of the tail index alpha of |term| (alpha < 2: infinite
variance; alpha < 1: infinite mean).
"""

from __future__ import annotations

import math

import numpy as np


def tail_diagnostics(terms) -> dict:
    """Heavy-tail measures of a sample of additive gradient terms (1-D).

    **Returns:** a dict with `n`, `kurtosis` (excess; 0 for a Gaussian), `top_share` (share of the
    sum of squares in the largest 1 % of |terms|, at least one term), `max_over_sum`
    (`max |t| / |sum t|`), `hill_alpha` (Hill estimate of the tail index from the largest 10 %,
    at least 5 terms) and `heavy` (alpha < 2 or kurtosis > 10).

    **Example:**

    ```python
    import numpy as np
    from jaxslip import tail_diagnostics
    print(tail_diagnostics(np.random.default_rng(0).standard_cauchy(1000))["hill_alpha"])  # ~1
    ```
    """
    x = np.asarray(terms, float).ravel()
    x = x[np.isfinite(x)]
    n = x.size
    if n < 5:
        return {
            "n": n,
            "kurtosis": math.nan,
            "top_share": math.nan,
            "max_over_sum": math.nan,
            "hill_alpha": math.nan,
            "heavy": False,
        }
    a = np.sort(np.abs(x))[::-1]
    top = max(1, n // 100)
    squares = np.sum(a**2)
    k = max(5, n // 10)
    k = min(k, n - 1)
    ref = a[k]
    alpha = (k / np.sum(np.log(a[:k] / ref))) if ref > 0 else math.nan
    import scipy.stats  # here: importing it costs 0.5-1 s, and few calls need it

    kurt = float(scipy.stats.kurtosis(x)) if np.std(x) > 0 else math.nan
    total = abs(float(np.sum(x)))
    return {
        "n": int(n),
        "kurtosis": kurt,
        "top_share": float(np.sum(a[:top] ** 2) / squares) if squares > 0 else math.nan,
        "max_over_sum": float(a[0] / total) if total > 0 else math.inf,
        "hill_alpha": float(alpha),
        "heavy": bool((math.isfinite(alpha) and alpha < 2) or (math.isfinite(kurt) and kurt > 10)),
    }
