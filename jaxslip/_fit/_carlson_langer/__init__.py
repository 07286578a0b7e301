"""Fits of the Carlson-Langer chain to curves: black-box Gauss-Newton steps on finite
differences with common random numbers (`_fit.py`)."""

from ._fit import (
    CARLSON_LANGER_BOUNDS as CARLSON_LANGER_BOUNDS,
    fit_carlson_langer as fit_carlson_langer,
)
