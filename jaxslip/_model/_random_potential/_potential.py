r"""The random potential (paper Eq. 4) and its truncation to the wells near each block.

$$G(x) = -\frac{k}{2d} \sum_l R_l e^{-d (x - l)^2}, \qquad
  F(x) = -G'(x) = -k \sum_l R_l (x - l) e^{-d (x - l)^2}$$

A realization is an array `R[l]` of depths for the integer sites l = 0 .. L-1; there are no wells
outside that range (R = 0 there), which matters only for the first block at small d (several
wells per side), whose lower wells can lie below site 0.

**Truncation.** A block at `x` with `r = x - floor(x)` in [0, 1) feels the wells
`l = floor(x) + j` for `j = -(m-1) .. m` (2m wells, m "wells per side"). Every neglected well is
at distance at least `m` from `x`, the n-th one on each side at least `m + n`, and `z e^{-d z^2}`
decreases for `z > 1/sqrt(2d)`, so for `m >= 1/sqrt(2d)` the neglected force obeys

$$|F - F_m| \le 2 k \max|R| \sum_{n \ge 0} (m + n) e^{-d (m + n)^2}.$$

`wells_per_side` picks the smallest such m whose bound is below a tolerance. At the paper's d = 50
one well per side (the two nearest) leaves an error below `2 k e^{-50}` (about 1e-19 for k = 250).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int, PRNGKeyArray

from .._fastexp import exp

DEFAULT_TOLERANCE = 1e-12


def truncation_bound(k: float, d: float, max_depth: float, wells_per_side: int) -> float:
    """Upper bound of the force neglected when keeping `wells_per_side` wells on each side.

    **Arguments:**

    - `k`, `d`: depth and width parameters; `max_depth`: max |R_l| (1 for a drawn realization).
    - `wells_per_side`: m >= 1; must satisfy m >= 1/sqrt(2d) (else the bound does not apply).

    **Returns:** the bound, in force units.
    """
    m = wells_per_side
    if m < 1 / math.sqrt(2 * d):
        return math.inf
    total, n = 0.0, 0
    while True:
        term = (m + n) * math.exp(-d * (m + n) ** 2)
        total += term
        if term < 1e-30 * max(total, 1e-300) or term == 0.0:
            break
        n += 1
    return 2.0 * k * max_depth * total


def wells_per_side(
    k: float, d: float, max_depth: float = 1.0, tolerance: float = DEFAULT_TOLERANCE
) -> int:
    """Smallest number of wells per side whose truncation bound is at most `tolerance`.

    **Example:** `wells_per_side(250.0, 50.0)` is 1 (the two nearest wells).
    """
    if not tolerance > 0:
        raise ValueError(f"potential tolerance={tolerance} must be positive, e.g. 1e-12")
    m = max(1, math.ceil(1 / math.sqrt(2 * d)))
    while truncation_bound(k, d, max_depth, m) > tolerance:
        m += 1
        if m > 10_000:
            raise ValueError(
                f"d={d} is so small that more than 10000 wells per side are needed for a "
                f"truncation tolerance of {tolerance}; use a larger d or tolerance"
            )
    return m


def well_force(
    q: Float[Array, " blocks"],
    base: Int[Array, " blocks"],
    depths: Float[Array, " sites"],
    k,
    d,
    m: int,
    exp: Callable[[Array], Array] = exp,
) -> Float[Array, " blocks"]:
    """Force of the 2m wells nearest to each block.

    The block sits at `x = base + q` with integer `base` (exact) and O(1) float `q`, so the
    distance to a well is computed from floats that never grow with the run length. `exp`: the
    exponential to use (default the arithmetic one of `_fastexp.py`).

    Written as a sum of 2m elementwise terms with the arithmetic exponential of `_fastexp.py`, so
    that XLA fuses the whole force (site lookup included) into the kernel of one Runge-Kutta
    stage: with `jnp.exp`, or with the wells stacked into one (2m, N) array and reduced, the stage
    split into several kernels and ran 1.5x slower at batch 64 (benchmarks/HISTORY.md).
    Sites outside 0..L-1 carry no well (R = 0, as in the reference loop of `benchmarks/`): the
    realization starts at site 0, so the first block's lower wells may fall below it when d is
    small (several wells per side). A block that runs past the last site is detected after the
    chunk from the recorded extremes and stops the run ("left_potential": the realization was too
    short).
    """
    floor_q = jnp.floor(q)
    r = q - floor_q
    site = base + floor_q.astype(base.dtype)
    total = jnp.zeros_like(q)
    for j in range(-(m - 1), m + 1):
        z = r - j
        depth = depths.at[site + j].get(mode="fill", fill_value=0.0, wrap_negative_indices=False)
        total = total + depth * z * exp(-d * z * z)
    return -k * total


class DepthWindow(eqx.Module):
    """The depths of a few consecutive sites around every block, for one chunk of a run.

    `depths[w, i]` is `R` at site `base_i + offset_i + w`, `w = 0 .. W-1` (any trailing axes are
    chains of a blocks-major batch, `_integration/_blocks_major.py`). Looking a depth up in it is
    W-1 `select`s instead of a gather: XLA:CPU runs gathers as scalar code (measured ~2 ns per
    element, and a gather inside a stage's fused kernel keeps the whole kernel from vectorizing),
    while selects vectorize with the rest of the force. The window is built once per chunk; the
    integrator checks afterwards that no block left it (`window_force` clamps otherwise).
    """

    depths: Float[Array, "window blocks *batch"]
    offset: Int[Array, " blocks *batch"]


def _select_rows(lists, index, low: int, high: int):
    """`[rows[index] for rows in lists]` elementwise, for `low <= index < high`: a binary search
    of selects whose comparisons of `index` (a float holding an integer) with the split points
    are shared by every list (the rows of each well; an index outside the range gives some
    row, see `DepthWindow`)."""
    if high - low == 1:
        return [rows[low] for rows in lists]
    middle = (low + high) // 2
    upper = index >= middle
    above = _select_rows(lists, index, middle, high)
    below = _select_rows(lists, index, low, middle)
    return [jnp.where(upper, a, b) for a, b in zip(above, below)]


def window_force(
    q: Float[Array, " blocks *batch"],
    window: DepthWindow,
    k,
    d,
    m: int,
    exp: Callable[[Array], Array] = exp,
) -> Float[Array, " blocks *batch"]:
    """`well_force` with the depths taken from a `DepthWindow`: the same depths (a selection,
    exact) and the same arithmetic, term by term (two compiled programs may differ in the last
    bit where XLA fuses a multiply with an add: measured up to 2.5 ulp of the force).

    The 2m depths of a block are looked up together: the window row of site `floor(x)` is kept
    as a float (exact: a small integer), and one binary search of compares against it selects
    the row of every well at once (well j reads the window shifted by j). XLA:CPU vectorizes
    compares of doubles with the selects they feed, where an int32 row index needed a
    float-to-int conversion with saturation checks and masks widened from 32 to 64 bits, and
    2m searches of their own (issue 31: 7 compares and 14 selects per block and stage for the
    two wells of d = 50, against 2 x (7 selects + 9 integer operations) before)."""
    floor_q = jnp.floor(q)
    r = q - floor_q
    index = floor_q - window.offset.astype(q.dtype)  # window row of site floor(x)
    n_rows = window.depths.shape[0]
    wells = range(-(m - 1), m + 1)
    rows = [window.depths[i] for i in range(n_rows)]
    shifted = [[rows[min(max(i + j, 0), n_rows - 1)] for i in range(n_rows)] for j in wells]
    depths = _select_rows(shifted, index, 0, n_rows)
    total = jnp.zeros_like(q)
    for j, depth in zip(wells, depths):
        z = r - j
        total = total + depth * z * exp(-d * z * z)
    return -k * total


class Potential(eqx.Module):
    """One realization of the random potential, or a batch of them.

    **Arguments:**

    - `depths`: `R[l]` for sites l = 0..L-1, shape (L,) or (batch, L); finite.

    Use `Potential.draw(key, n_sites)` for R uniform in (0, 1), as in the paper.
    """

    depths: Float[Array, "*batch sites"] = eqx.field(converter=lambda x: jnp.asarray(x, float))

    def __check_init__(self):
        if self.depths.ndim not in (1, 2):
            raise ValueError(
                f"potential depths have shape {self.depths.shape}; pass R[l] as a 1-D array of "
                "L sites (or 2-D: one row per realization)"
            )
        if self.depths.shape[-1] < 4:
            raise ValueError(f"a potential of {self.depths.shape[-1]} sites is too short")
        # NumPy, not jnp: a check compiled per shape would compile for every run length.
        if (
            not isinstance(self.depths, jax.core.Tracer)
            and not np.isfinite(np.asarray(self.depths)).all()
        ):
            raise ValueError(
                "potential depths contain NaN or inf; every R[l] must be a finite number"
            )

    @property
    def n_sites(self) -> int:
        return self.depths.shape[-1]

    @property
    def batch_size(self) -> int | None:
        return self.depths.shape[0] if self.depths.ndim == 2 else None

    def max_depth(self) -> float:
        return float(np.max(np.abs(np.asarray(self.depths))))

    @classmethod
    def draw(cls, key: PRNGKeyArray, n_sites: int, realizations: int | None = None) -> "Potential":
        """R[l] uniform in (0, 1) for l = 0..n_sites-1 (`realizations` rows if given).

        The values are those of `jax.random.uniform(key, (realizations, n_sites))`, drawn as
        one flat array of a power-of-two length and cut to shape: JAX's counter-based
        ("partitionable") threefry gives element j of a flat draw whatever its length, so the
        compiled draw is shared by every run length and realization count (tested).
        """
        flat = cls.draw_flat(key, cls.flat_size(n_sites, realizations))
        return cls.from_flat(np.asarray(flat), n_sites, realizations)

    @staticmethod
    def flat_size(n_sites: int, realizations: int | None = None) -> int:
        """Length of the flat draw of `draw`: a power of two, at least 256."""
        size = n_sites * (1 if realizations is None else realizations)
        return max(256, 1 << (size - 1).bit_length())

    @staticmethod
    def draw_flat(key: PRNGKeyArray, size: int) -> Float[Array, " size"]:
        """The flat draw of `draw` (`size` from `flat_size`)."""
        return jax.random.uniform(key, (size,), minval=0.0, maxval=1.0)

    @classmethod
    def from_flat(cls, flat: np.ndarray, n_sites: int, realizations: int | None = None):
        """The potential `draw` cuts from its flat draw."""
        shape = (n_sites,) if realizations is None else (realizations, n_sites)
        return cls(flat[: math.prod(shape)].reshape(shape))


def sites_needed(n_blocks: int, total_drive: float, wells: int) -> int:
    """Number of sites a run needs: the chain (N sites past site 0), the distance the driver
    travels (`v * total_time`), the wells on each side, and a margin of 8 sites for the blocks'
    excursions from the driver (checked during the run)."""
    return int(n_blocks + 1 + math.ceil(total_drive) + 2 * wells + 8)


def required_site_range(n_blocks: int, total_drive: float, wells: int) -> tuple[int, int]:
    """Lowest and highest site index a run may touch if excursions stay below 4 sites (sites
    below 0 have no wells and are allowed: only the highest one needs the realization)."""
    return 0, n_blocks + 1 + math.ceil(total_drive) + wells + 4


def flung_below(lowest_site, wells: int):
    """Whether a block went so far below site 0 (more than its wells' reach and 8 sites) that
    only a numerical blow-up can explain it (a driven chain moves forward)."""
    return lowest_site < -(wells + 8)


def check_sites(depths: ArrayLike, n_blocks: int, total_drive: float, wells: int) -> None:
    """Refuse an explicit realization too short for the run, before it starts."""
    n_sites = np.shape(depths)[-1]
    need = sites_needed(n_blocks, total_drive, wells)
    if n_sites < need:
        raise ValueError(
            f"the potential has L={n_sites} sites but this run needs about {need} (N={n_blocks} "
            f"blocks driven {total_drive:.1f} sites, {wells} well(s) per side, and a margin); "
            f"pass at least {need} depths or run fewer steps"
        )
