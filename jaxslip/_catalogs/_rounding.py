"""The rounding step of a catalog's sizes, detected from the data.

Catalogs round magnitudes to 0.1 (sometimes 0.01, 0.2 or 0.5). The step is the largest of the
usual steps (1, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001) of which at least 99.9 % of
the values are whole multiples (to 1e-6 of the step: float text); 0 if none is (unrounded values,
as the SED catalog's). A step only matters for values on a lattice: moments (x = ln M) are
never rounded on it.
"""

from __future__ import annotations

import numpy as np

STEPS = (1.0, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001)
SHARE = 0.999  # of the values on the lattice: a few typed-in values off it do not hide the step
TOLERANCE = 1e-6  # of the step: values read from text carry float noise of about 1e-15


def rounding_step(x: np.ndarray) -> float:
    """The rounding step of the values (module docstring), or 0.0 where they are unrounded.

    **Arguments:** `x`: the values on the axis they were rounded on.

    **Returns:** the step (one of `STEPS`), or 0.0.
    """
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return 0.0
    for step in STEPS:
        ratio = x / step
        if np.mean(np.abs(ratio - np.round(ratio)) < TOLERANCE) >= SHARE:
            distinct = np.unique(np.round(ratio))
            if distinct.size >= 2:  # a single repeated value says nothing about the step
                return step
    return 0.0


def check_bin_width(width: float, step: float, unit: str = "") -> int:
    """The number of rounding steps in a bin of `width`; a width that is not a whole number of
    steps is refused (its bins would hold unequal numbers of the lattice's values)."""
    if not (np.isfinite(width) and width > 0):
        raise ValueError(f"bin width {width:g} must be positive")
    if step <= 0:
        return 0
    ratio = width / step
    if not np.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ValueError(
            f"bin width {width:g}{unit} is not a whole number of the catalog's rounding step "
            f"{step:g}: its bins would hold unequal numbers of rounded values; use "
            f"{step:g}, {2 * step:g}, {3 * step:g}, ..."
        )
    return int(round(ratio))
