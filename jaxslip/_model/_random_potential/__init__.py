"""The random-potential chain of the paper (Eq. 4-5): its parameters, the potential of random
well depths R_l, and the vector field of one chain pulled over it.

A second model (another force law on the same chain of blocks) gets a folder of its own beside
this one; the chain, its ends and its initial states (`jaxslip/_model/`) are shared.
"""

from ._params import PARAMETER_NAMES as PARAMETER_NAMES, PRESETS as PRESETS, Params as Params
from ._potential import (
    DEFAULT_TOLERANCE as DEFAULT_TOLERANCE,
    DepthWindow as DepthWindow,
    Potential as Potential,
    check_sites as check_sites,
    flung_below as flung_below,
    sites_needed as sites_needed,
    truncation_bound as truncation_bound,
    well_force as well_force,
    wells_per_side as wells_per_side,
    window_force as window_force,
)
from ._vector_field import ChainField as ChainField, Frame as Frame
