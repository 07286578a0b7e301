"""The model: a chain of N blocks (its ends and its initial state), the force law it obeys
(the random potential of the paper, `_random_potential/`) and the fast exponential that force
uses (`_fastexp.py`).

Everything here is pure JAX for ONE chain; integration, batching and devices are
`jaxslip/_integration/`'s business.
"""

from ._boundary import (
    AbstractBoundary as AbstractBoundary,
    Free as Free,
    FreeLiteral as FreeLiteral,
    Periodic as Periodic,
)
from ._carlson_langer import (
    CARLSON_LANGER_NAMES as CARLSON_LANGER_NAMES,
    LAWS as LAWS,
    AbstractFrictionLaw as AbstractFrictionLaw,
    CarlsonLangerField as CarlsonLangerField,
    CarlsonLangerParams as CarlsonLangerParams,
    Law1989 as Law1989,
    Law1991 as Law1991,
    chain_energy as chain_energy,
)
from ._chain import Chain as Chain
from ._initial import (
    AbstractInitialCondition as AbstractInitialCondition,
    Given as Given,
    RandomOffsets as RandomOffsets,
    Uniform as Uniform,
)
from ._random_potential import (
    DEFAULT_TOLERANCE as DEFAULT_TOLERANCE,
    PARAMETER_NAMES as PARAMETER_NAMES,
    PRESETS as PRESETS,
    ChainField as ChainField,
    DepthWindow as DepthWindow,
    Frame as Frame,
    Params as Params,
    Potential as Potential,
    check_sites as check_sites,
    flung_below as flung_below,
    sites_needed as sites_needed,
    truncation_bound as truncation_bound,
    well_force as well_force,
    wells_per_side as wells_per_side,
    window_force as window_force,
)
from ._stick_slip import AbstractStickSlipField as AbstractStickSlipField
