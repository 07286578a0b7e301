"""Fits of the Carlson-Langer chain to curves: black-box Gauss-Newton steps on central
differences with common random numbers within each step, new initial states at every step
(`_fit.py`)."""

from ._fit import (
    CARLSON_LANGER_BOUNDS as CARLSON_LANGER_BOUNDS,
    CARLSON_LANGER_OPTIMIZER as CARLSON_LANGER_OPTIMIZER,
    fit_carlson_langer as fit_carlson_langer,
)
