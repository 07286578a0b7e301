"""The Carlson-Langer chain (the Burridge-Knopoff model with velocity-weakening friction,
Carlson & Langer 1989; Carlson, Langer, Shaw & Tang 1991): its parameters, its friction laws and
its piecewise equations of motion for ONE chain. The chain, its ends and its initial states are
shared with the random-potential model (`jaxslip/_model/`); the stick-slip stepping is
`jaxslip/_integration/_stick_slip/`.
"""

from ._dynamics import CarlsonLangerField as CarlsonLangerField
from ._dynamics import chain_energy as chain_energy
from ._laws import LAWS as LAWS
from ._laws import AbstractFrictionLaw as AbstractFrictionLaw
from ._laws import Law1989 as Law1989
from ._laws import Law1991 as Law1991
from ._params import CARLSON_LANGER_NAMES as CARLSON_LANGER_NAMES
from ._params import CarlsonLangerParams as CarlsonLangerParams
