"""Measured event catalogs: from a file of magnitudes or moments to a curve to fit.

- `_kinds.py`: what a column holds (`Magnitudes`, `LogMoments`, `Moments`) and its map to
  mu = ln M;
- `_read.py`: `read_catalog` (CSV or whitespace, columns, filters, missing values), `Catalog`;
- `_rounding.py`: the rounding step, detected; bins of whole steps;
- `_completeness.py`: Mc by maximum curvature (+0.2) or goodness of fit, with bootstrap errors;
- `_b_value.py`: Aki-Utsu b with the binned-magnitude correction, Shi-Bolt error;
- `_statistics.py`: `catalog_statistics` (`CatalogStatistics`) and `catalog_curve`;
- `_reach_scan.py`, `_reach.py`: the model's magnitudes over a box (`ModelReach`, the scan kept
  in `data/model_reach.npz`) and the range of b a fit could see there (`ReachRange`);
- `_fit_diagnostics.py`: `describe_fit` (where the residuals lie, parameters at a bound).
"""

from ._completeness import (
    AbstractCompleteness as AbstractCompleteness,
    GoodnessOfFit as GoodnessOfFit,
    MaximumCurvature as MaximumCurvature,
)
from ._fit_diagnostics import describe_fit as describe_fit
from ._kinds import (
    KINDS as KINDS,
    AbstractCatalogKind as AbstractCatalogKind,
    LogMoments as LogMoments,
    Magnitudes as Magnitudes,
    Moments as Moments,
)
from ._reach import ModelReach as ModelReach, ReachRange as ReachRange
from ._read import Catalog as Catalog, read_catalog as read_catalog
from ._statistics import (
    CatalogStatistics as CatalogStatistics,
    catalog_curve as catalog_curve,
    catalog_statistics as catalog_statistics,
)
