r"""The Gutenberg-Richter b of a catalog by maximum likelihood: Aki (1965) and Utsu (1965, 1966),
with the correction for binned magnitudes, and the standard error of Shi and Bolt (1982).

For the n events with $x \ge x_c$ (the completeness, on the catalog's axis, rounded with step
$\Delta$; $\Delta = 0$ for unrounded values), the exponent of $P(x) \propto e^{-\beta x}$ is

$$\hat\beta = \frac{1}{\bar x - (x_c - \Delta/2)},$$

(a rounded value $x_c$ stands for the events in $[x_c - \Delta/2, x_c + \Delta/2)$), and its
standard error (Shi and Bolt 1982, their eq. 6 in $\beta$)

$$\sigma_\beta = \hat\beta^2 \sqrt{\frac{\sum_i (x_i - \bar x)^2}{n (n - 1)}} .$$

On magnitudes $b = \beta / \ln 10 = \log_{10} e / (\bar m - (M_c - \Delta/2))$. The other
conventions follow from the kind (`_kinds.py`): $b_\mu = \beta / (d\mu/dx)$, $b = c\, b_\mu$.
"""

from __future__ import annotations

import math

import numpy as np

MIN_EVENTS = 2  # Shi and Bolt's error needs n - 1 > 0


def aki_utsu_beta(x: np.ndarray, completeness: float, step: float) -> tuple[float, float, int]:
    r"""$\hat\beta$ and its Shi-Bolt standard error from the values at or above `completeness`
    (module docstring).

    **Arguments:** `x` (the catalog's axis), `completeness` $x_c$, `step` $\Delta$ (0: unrounded).

    **Returns:** `(beta, beta_stderr, n_above)`.
    """
    x = np.asarray(x, float)
    # half a rounding step below x_c: the lattice value x_c itself is in (values on it carry
    # float noise of 1e-15); an unrounded catalog keeps x >= x_c exactly
    above = x[x >= completeness - (step / 2 if step > 0 else 0.0)]
    n = above.size
    if n < MIN_EVENTS:
        return math.nan, math.nan, n
    mean = above.mean()
    spread = mean - (completeness - step / 2)
    if not spread > 0:
        return math.nan, math.nan, n
    beta = 1.0 / spread
    stderr = beta**2 * math.sqrt(np.sum((above - mean) ** 2) / (n * (n - 1)))
    return float(beta), float(stderr), int(n)
