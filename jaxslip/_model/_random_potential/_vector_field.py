r"""The equations of motion (paper Eq. 5) as a pure JAX vector field for ONE chain.

The state is `y = [u, w]` (one (2, N) array) in co-moving coordinates

$$u_i = x_i - i - v t, \qquad w_i = u_i' = x_i' - v,$$

so floats stay O(1) however far the chain has been pulled (docs/conventions.md: absolute float32 positions
cannot resolve creep after a few hundred cycles). Time inside a chunk is `tau = t - t_0`, and the
frame carries the driver's offset at the chunk start, `v t_0 = shift + frac` with integer `shift`.
A block then sits at `x_i = (i + shift) + (u_i + frac + v tau)`: an exact integer plus an O(1)
float. In these coordinates Eq. 5 reads

$$u_i'' = s_1 (\Delta u_i + c_i) - s_2 u_i + F(x_i) - \gamma (w_i + v),$$

with the Laplacian and its constant part `c` from the boundary (`_model/_boundary.py`; `c` is zero
except for `FreeLiteral`, whose end blocks feel a constant inward pull).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from .._boundary import AbstractBoundary
from .._fastexp import exp as fast_exp
from ._params import Params
from ._potential import DepthWindow, well_force, window_force


class Frame(eqx.Module):
    """Everything the vector field needs besides time and state (a pytree: vmappable).

    With `window` set (the blocks-major kernel, `_integration/_blocks_major.py`) the depths come
    from it and `depths` is not read; the leaves then carry trailing batch axes (`base` (N, B),
    `frac` and the parameters (B,)).
    """

    params: Params
    depths: Float[Array, " sites"]
    base: Int[Array, " blocks"]  # i + shift, the integer part of each block's position
    frac: Float[Array, ""]  # fractional part of v t_0
    window: DepthWindow | None = None
    # The slip threshold dx_min (float64), read only when a chunk records its slip summary
    # (`collect="runs"`, see `_integration.slip_summary`).
    threshold: Float[Array, ""] | None = None


class ChainField(eqx.Module):
    """`f(tau, (u, w), frame)` for one chain; boundary and number of wells are static."""

    boundary: AbstractBoundary
    wells_per_side: int = eqx.field(static=True)
    # The Laplacian as a product with its (N, N) matrix instead of shifted slices: a separate
    # matrix-vector kernel, which lets XLA vectorize the rest of a single chain's stage (used by
    # the blocks-major kernel for one chain per device, `_integration/_blocks_major.py`).
    matrix_laplacian: bool = eqx.field(static=True, default=False)
    # The arithmetic exponential of `_fastexp.py` (default) or `jnp.exp`. Forward-mode passes
    # (`jax.jacfwd` in `_gradients/_window.py`) ran 1.8x slower with the arithmetic one (measured by
    # benchmarks/fits/gradient_cost.py), so the pathwise tangent passes use `jnp.exp`.
    arithmetic_exp: bool = eqx.field(static=True, default=True)

    def acceleration(self, tau, u, w, frame: Frame):
        if self.matrix_laplacian:
            matrix = jnp.asarray(self.boundary.laplacian_matrix(u.shape[0]), u.dtype)
            coupling = matrix @ u
        else:
            coupling = self.boundary.laplacian(u)
        return self._acceleration(tau, u, w, coupling, frame)

    def acceleration_with_ghost_rows(self, tau, ghosts, w, frame: Frame):
        """`acceleration` from u with its ghost rows (`AbstractBoundary.with_ghost_rows`: the
        same Laplacian, term by term, where `boundary.ghost_rows_apply(N)`)."""
        u = ghosts[1:-1]
        coupling = ghosts[:-2] + ghosts[2:] - 2 * u
        return self._acceleration(tau, u, w, coupling, frame)

    def _acceleration(self, tau, u, w, coupling, frame: Frame):
        p = frame.params
        q = u + frame.frac + p.v * tau
        exp = fast_exp if self.arithmetic_exp else jnp.exp
        if frame.window is None:
            force = well_force(q, frame.base, frame.depths, p.k, p.d, self.wells_per_side, exp)
        else:
            force = window_force(q, frame.window, p.k, p.d, self.wells_per_side, exp)
        offset = self.boundary.laplacian_offset(u)  # None but for literal free ends
        if offset is not None:
            coupling = coupling + offset
        return p.s1 * coupling - p.s2 * u + force - p.gamma * (w + p.v)

    def __call__(self, tau, y: Float[Array, "2 blocks *batch"], frame: Frame):
        # One stacked (2, N) state rather than a (u, w) tuple: XLA fuses the RK stages of a
        # single array into far fewer kernels (measured 2x faster at batch 1).
        u, w = y[0], y[1]
        return jnp.stack([w, self.acceleration(tau, u, w, frame)])
