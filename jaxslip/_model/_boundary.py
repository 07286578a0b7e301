"""Boundary conditions of the chain: free or periodic ends."""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


class AbstractBoundary(eqx.Module):
    """How the end blocks see their missing neighbours.

    Works in co-moving coordinates `u_i = x_i - i - v t`, in which the neighbour coupling
    `x_{i+1} - 2 x_i + x_{i-1}` equals `u_{i+1} - 2 u_i + u_{i-1}` for both kinds of ends.
    """

    periodic: eqx.AbstractClassVar[bool]

    @abc.abstractmethod
    def laplacian(self, u: Float[Array, "blocks *batch"]) -> Float[Array, "blocks *batch"]:
        """`u_{i+1} - 2 u_i + u_{i-1}` with this boundary's end rule, along the leading axis (any
        trailing axes are chains of a blocks-major batch, see `_integration/_blocks_major.py`)."""

    def laplacian_matrix(self, n_blocks: int) -> np.ndarray:
        """The (N, N) matrix of `laplacian` (`laplacian(u) == matrix @ u`)."""
        with jax.ensure_compile_time_eval():  # a constant, also when called under a trace
            return np.asarray(self.laplacian(jnp.eye(n_blocks)))


class Free(AbstractBoundary):
    """Free ends (the paper's default): an end block's missing neighbour is itself, so the end
    spring exerts no force."""

    periodic: ClassVar[bool] = False

    def laplacian(self, u):
        left = jnp.concatenate([u[:1], u[:-1]])
        right = jnp.concatenate([u[1:], u[-1:]])
        return left + right - 2 * u


class Periodic(AbstractBoundary):
    """Periodic ends: `x_0 = x_N - N` and `x_{N+1} = x_1 + N` (a ring of N blocks of length N)."""

    periodic: ClassVar[bool] = True

    def laplacian(self, u):
        return jnp.roll(u, 1, axis=0) + jnp.roll(u, -1, axis=0) - 2 * u
