r"""The equations of motion of ONE Carlson-Langer chain, piecewise: what a slipping block feels,
what loads a stuck one, and the stored energy.

With `d_j` the mode of block j (0 stuck, +1 / -1 slipping forward / backward):

$$f_j = l^2 \big((U_{j-1} - U_j) + (U_{j+1} - U_j)\big) + (P - U_j), \qquad
  U_j'' = f_j - d_j \phi(2 \alpha d_j U_j') \ \ (d_j \ne 0), \qquad U_j' = 0 \ \ (d_j = 0).$$

Free ends have no spring beyond the end block (`U_0 = U_1`); a ring joins block N to block 1.
The spring force is computed from neighbour differences (not as `U_{j-1} + U_{j+1} - 2 U_j`):
positions grow with the plate's travel, and differences of neighbours keep the force exact to
the rounding of O(1) numbers (the reference does the same, so both agree to the last bits).
Stuck blocks are never moved: their acceleration is zero, so an RK4 stage leaves them bitwise
where they are.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._stick_slip import AbstractStickSlipField
from ._laws import AbstractFrictionLaw
from ._params import CarlsonLangerParams


def _neighbour_differences(u, periodic: bool):
    """`(U_{j-1} - U_j, U_{j+1} - U_j)`, zero beyond a free end."""
    if periodic:
        return jnp.roll(u, 1) - u, jnp.roll(u, -1) - u
    zero = jnp.zeros_like(u[:1])
    right = u[1:] - u[:-1]
    return jnp.concatenate([zero, -right]), jnp.concatenate([right, zero])


class CarlsonLangerField(AbstractStickSlipField):
    """The piecewise equations of motion of one chain (see the module docstring); the ends and
    the law are static.

    **Arguments:** `periodic` (a ring instead of free ends), `law` (an `AbstractFrictionLaw`).
    """

    periodic: bool = eqx.field(static=True)
    law: AbstractFrictionLaw = eqx.field(static=True)

    def force(self, u: Float[Array, " blocks"], plate, params: CarlsonLangerParams):
        """The spring force `f_j` on every block."""
        return self.coupled_force(*_neighbour_differences(u, self.periodic), u, plate, params)

    def coupled_force(self, left, right, u, plate, params: CarlsonLangerParams):
        """`f_j` from the neighbour differences `U_{j-1} - U_j`, `U_{j+1} - U_j`."""
        return params.l * params.l * (left + right) + (plate - u)

    def friction(self, v, mode: Int[Array, " blocks"], params: CarlsonLangerParams):
        """`phi(2 alpha d U')` of every block (meaningless for stuck ones, where `d = 0`)."""
        d = mode.astype(v.dtype)
        return self.law.friction(2.0 * params.alpha * d * v, params.sigma)

    def acceleration(self, u, v, plate, mode, params: CarlsonLangerParams):
        """`(U'', friction power phi d U')`: zero for stuck blocks."""
        return self.acceleration_at(self.force(u, plate, params), v, mode, params)

    def acceleration_at(self, f, v, mode, params: CarlsonLangerParams):
        """`acceleration` given the spring force `f`."""
        d = mode.astype(v.dtype)
        phi = self.friction(v, mode, params)
        accel = jnp.where(mode != 0, f - d * phi, 0.0)
        return accel, jnp.where(mode != 0, phi * d * v, 0.0)

    def force_rate(self, v, params: CarlsonLangerParams):
        """`df_j/dt` of a stuck block (its own velocity is zero): `l^2 (U'_{j-1} + U'_{j+1}) +
        nu`, where `v` is zero on stuck blocks."""
        # With v_j = 0 the differences are the neighbours' velocities.
        return self.coupled_force_rate(*_neighbour_differences(v, self.periodic), params)

    def coupled_force_rate(self, left, right, params: CarlsonLangerParams):
        """`force_rate` from the neighbour differences of the velocities."""
        return params.l * params.l * (left + right) + params.nu


def chain_energy(u, v, plate, l, periodic: bool) -> np.ndarray:
    """Stored energy of chains (NumPy, trailing axis blocks): plate springs, chain springs and
    kinetic energy, `sum (P - U)^2 / 2 + sum_bonds l^2 (U_{j+1} - U_j)^2 / 2 + sum U'^2 / 2`."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    plate, l = np.asarray(plate, float), np.asarray(l, float)
    bonds = np.diff(u, axis=-1)
    if periodic:
        bonds = np.concatenate([bonds, u[..., :1] - u[..., -1:]], axis=-1)
    return (
        0.5 * np.sum((plate[..., None] - u) ** 2, axis=-1)
        + 0.5 * l * l * np.sum(bonds**2, axis=-1)
        + 0.5 * np.sum(v**2, axis=-1)
    )
