"""The random-potential chain of the paper (Eq. 4-5): its parameters, the potential of random
well depths R_l, and the vector field of one chain pulled over it.

A second model (another force law on the same chain of blocks) gets a folder of its own beside
this one; the chain, its ends and its initial states (`jaxslip/_model/`) are shared.
"""

from ._params import PARAMETER_NAMES as PARAMETER_NAMES
from ._params import PRESETS as PRESETS
from ._params import Params as Params
from ._potential import DEFAULT_TOLERANCE as DEFAULT_TOLERANCE
from ._potential import DepthWindow as DepthWindow
from ._potential import Potential as Potential
from ._potential import check_sites as check_sites
from ._potential import flung_below as flung_below
from ._potential import sites_needed as sites_needed
from ._potential import truncation_bound as truncation_bound
from ._potential import well_force as well_force
from ._potential import wells_per_side as wells_per_side
from ._potential import window_force as window_force
from ._vector_field import ChainField as ChainField
from ._vector_field import Frame as Frame
