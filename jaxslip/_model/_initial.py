"""Initial configurations of the chain (paper Eq. 6-7). The chain always starts at rest."""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, PRNGKeyArray


class AbstractInitialCondition(eqx.Module):
    """Initial displacements `x_i - i` of the N blocks (velocities are zero)."""

    @abc.abstractmethod
    def offsets(self, n_blocks: int, key: PRNGKeyArray) -> Float[Array, " blocks"]:
        """`x_i(0) - i` for i = 1..N."""


class Uniform(AbstractInitialCondition):
    """Every block at its equilibrium site, `x_i = i` (paper Eq. 6)."""

    def offsets(self, n_blocks, key):
        del key
        return jnp.zeros(n_blocks)


class RandomOffsets(AbstractInitialCondition):
    """`x_i = i + (R'_i - 0.5) delta` with R'_i uniform in (0, 1) (paper Eq. 7).

    **Arguments:**

    - `delta`: width of the offsets (paper: 0.1); finite and non-negative.
    """

    delta: float = 0.1

    def __check_init__(self):
        if not (np.isfinite(self.delta) and self.delta >= 0):
            raise ValueError(f"delta={self.delta} must be finite and non-negative (paper: 0.1)")

    def offsets(self, n_blocks, key):
        return (jax.random.uniform(key, (n_blocks,)) - 0.5) * self.delta


class Given(AbstractInitialCondition):
    """Explicit initial positions `x_i` (i = 1..N), e.g. a saved state.

    **Arguments:**

    - `positions`: array of N finite positions (absolute, the i-th block near site i).
    """

    positions: Float[np.ndarray, " blocks"] = eqx.field(converter=lambda x: np.asarray(x, float))

    def __check_init__(self):
        if self.positions.ndim != 1:
            raise ValueError(
                f"initial positions must be a 1-D array of N values, got shape "
                f"{self.positions.shape}"
            )
        if not np.all(np.isfinite(self.positions)):
            raise ValueError("initial positions contain non-finite values (NaN or inf)")

    def offsets(self, n_blocks, key):
        del key
        if self.positions.shape[0] != n_blocks:
            raise ValueError(
                f"{self.positions.shape[0]} initial positions given for a chain of N={n_blocks} "
                "blocks; pass exactly N positions"
            )
        return jnp.asarray(self.positions - np.arange(1, n_blocks + 1))
