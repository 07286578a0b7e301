"""The Carlson-Langer chain (the Burridge-Knopoff model with velocity-weakening friction,
Carlson & Langer 1989; Carlson, Langer, Shaw & Tang 1991): its parameters, its friction laws and
its piecewise equations of motion for ONE chain. The chain, its ends and its initial states are
shared with the random-potential model (`jaxslip/_model/`); the stick-slip stepping is
`jaxslip/_integration/_stick_slip/`.
"""

from ._dynamics import CarlsonLangerField as CarlsonLangerField, chain_energy as chain_energy
from ._laws import (
    LAWS as LAWS,
    AbstractFrictionLaw as AbstractFrictionLaw,
    Law1989 as Law1989,
    Law1991 as Law1991,
)
from ._params import (
    CARLSON_LANGER_NAMES as CARLSON_LANGER_NAMES,
    CarlsonLangerParams as CarlsonLangerParams,
)
