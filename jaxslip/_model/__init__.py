"""The model: a chain of N blocks (its ends and its initial state), the force law it obeys
(the random potential of the paper, `_random_potential/`) and the fast exponential that force
uses (`_fastexp.py`).

Everything here is pure JAX for ONE chain; integration, batching and devices are
`jaxslip/_integration/`'s business.
"""

from ._boundary import AbstractBoundary as AbstractBoundary
from ._boundary import Free as Free
from ._boundary import FreeLiteral as FreeLiteral
from ._boundary import Periodic as Periodic
from ._carlson_langer import CARLSON_LANGER_NAMES as CARLSON_LANGER_NAMES
from ._carlson_langer import LAWS as LAWS
from ._carlson_langer import AbstractFrictionLaw as AbstractFrictionLaw
from ._carlson_langer import CarlsonLangerField as CarlsonLangerField
from ._carlson_langer import CarlsonLangerParams as CarlsonLangerParams
from ._carlson_langer import Law1989 as Law1989
from ._carlson_langer import Law1991 as Law1991
from ._carlson_langer import chain_energy as chain_energy
from ._chain import Chain as Chain
from ._initial import AbstractInitialCondition as AbstractInitialCondition
from ._initial import Given as Given
from ._initial import RandomOffsets as RandomOffsets
from ._initial import Uniform as Uniform
from ._random_potential import DEFAULT_TOLERANCE as DEFAULT_TOLERANCE
from ._random_potential import PARAMETER_NAMES as PARAMETER_NAMES
from ._random_potential import PRESETS as PRESETS
from ._random_potential import ChainField as ChainField
from ._random_potential import DepthWindow as DepthWindow
from ._random_potential import Frame as Frame
from ._random_potential import Params as Params
from ._random_potential import Potential as Potential
from ._random_potential import check_sites as check_sites
from ._random_potential import flung_below as flung_below
from ._random_potential import sites_needed as sites_needed
from ._random_potential import truncation_bound as truncation_bound
from ._random_potential import well_force as well_force
from ._random_potential import wells_per_side as wells_per_side
from ._random_potential import window_force as window_force
from ._stick_slip import AbstractStickSlipField as AbstractStickSlipField
