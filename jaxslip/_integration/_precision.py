r"""Whether float32 resolves a run of the random-potential chain, decided before it starts.

The state is co-moving, `u_i = x_i - i - v t` (`_model/_random_potential/_vector_field.py`), and
the driver's offset `v t` is kept on the host in float64 as an exact integer shift plus an O(1)
fraction, so nothing in a float32 run grows with its length: not the integer part (int32 sites),
not the driver's offset (float64, recomputed for every chunk from the step index), not the
threshold (`dx_min = c v dt`, float64; the displacements are differences of float32 samples,
taken in float64). What float32 must resolve is the slip threshold against the spacing of
float32 numbers where the state lives:

$$\rho = \frac{\operatorname{spacing}_{32}(U)}{dx_{min}}, \qquad
  U = \max_i |u_i(0)| + \frac{k \max R}{s_2 \sqrt{2 e d}} + 1,$$

where the middle term is the lag behind the driver at which the driver spring s2 balances the
strongest well force (`k max(R) / sqrt(2 e d)`, at `x - l = 1/sqrt(2d)`), and the last is a site of
margin for a slip's overshoot. At the paper's sets U is about 2 and rho about 6e-4.
`benchmarks/accuracy/float32.py` (section `breakdown`) measured float32 against float64 as U grows
(a weaker driver spring, larger initial offsets); `check_float32` refuses a run whose rho is above
`FLOAT32_MAX_RESOLUTION`, with a line that says why and what to do.
"""

from __future__ import annotations

import math

import numpy as np

# Measured (benchmarks/accuracy/float32.py, docs/precision.md): see the module docstring.
FLOAT32_MAX_RESOLUTION = 1e-2


def co_moving_scale(max_offset: float, k: float, d: float, s2: float, max_depth: float) -> float:
    r"""The size `U` the co-moving state `u = x - i - v t` can reach (module docstring):
    `max |u(0)| + k max(R) / (s2 sqrt(2 e d)) + 1`.

    **Arguments:** `max_offset`: the largest initial `|x_i - i|`; `k`, `d`: the largest `k` and
    smallest `d` of the run; `s2`: the smallest driver spring; `max_depth`: the deepest well.

    **Returns:** `U` (`inf` when `s2 = 0`: nothing holds the chain near the driver).
    """
    if s2 <= 0:
        return math.inf
    return float(max_offset) + k * max_depth / (s2 * math.sqrt(2.0 * math.e * d)) + 1.0


def float32_resolution(scale: float, threshold: float) -> float:
    """`rho`: the spacing of float32 numbers at `scale` over the slip threshold `dx_min`."""
    if not math.isfinite(scale):
        return math.inf
    return float(np.spacing(np.float32(scale))) / threshold


def check_float32(scale: float, threshold: float) -> None:
    """Refuse a float32 run whose co-moving state float32 cannot resolve (module docstring):
    raise `ValueError` when `rho > FLOAT32_MAX_RESOLUTION`."""
    rho = float32_resolution(scale, threshold)
    if rho <= FLOAT32_MAX_RESOLUTION:
        return
    raise ValueError(
        f"float32 cannot resolve this run: its co-moving positions reach about {scale:.3g} "
        f"(initial offsets + k max(R) / (s2 sqrt(2 e d)) + 1), where float32's spacing is "
        f"{rho:.2g} of the slip threshold dx_min={threshold:.3g} (validated up to "
        f"{FLOAT32_MAX_RESOLUTION:g}); use the default dtype=jnp.float64 (--precision float64)"
    )
