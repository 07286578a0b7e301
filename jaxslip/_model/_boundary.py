r"""Boundary conditions of the chain: free ends (two readings) or periodic ends.

In co-moving coordinates `u_i = x_i - i - v t` the neighbour coupling of paper Eq. 5 is

$$x_{i+1} - 2 x_i + x_{i-1} = (\Delta u)_i + c_i,$$

the Laplacian `laplacian(u)` (linear in u, with the boundary's end rule) plus a constant `c`
(`laplacian_offset`), which is zero except for the literal reading of free ends (`FreeLiteral`).
"""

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
    `x_{i+1} - 2 x_i + x_{i-1}` equals `laplacian(u)_i + c_i`: `laplacian` is linear in u, and the
    constant `c` (`laplacian_offset`) is `+end_pull` on the first block, `-end_pull` on the last
    and zero elsewhere.
    """

    # Whether block N neighbours block 1 (the event detector links them).
    periodic: eqx.AbstractClassVar[bool]
    # The constant part of the coupling of an end block, in units of the spring constant s1: the
    # inward pull of the end springs on a chain at rest at x_i = i (0 unless FreeLiteral).
    end_pull: eqx.AbstractClassVar[float]

    @abc.abstractmethod
    def laplacian(self, u: Float[Array, " blocks *batch"]) -> Float[Array, " blocks *batch"]:
        """The part of `x_{i+1} - 2 x_i + x_{i-1}` linear in u, with this boundary's end rule,
        along the leading axis (any trailing axes are chains of a blocks-major batch, see
        `_integration/_blocks_major.py`)."""

    def laplacian_matrix(self, n_blocks: int) -> np.ndarray:
        """The (N, N) matrix of `laplacian` (`laplacian(u) == matrix @ u`; the constant part is
        `laplacian_offset`)."""
        with jax.ensure_compile_time_eval():  # a constant, also when called under a trace
            return np.asarray(self.laplacian(jnp.eye(n_blocks)))

    def ghost_rows_apply(self, n_blocks: int) -> bool:
        """Whether `with_ghost_rows` holds for this boundary and N: its Laplacian is the
        nearest-neighbour one, `laplacian(u) = (g[:-2] + g[2:]) - 2 u` with `g =
        with_ghost_rows(u)` (checked on `laplacian_matrix`, so a boundary of another form is
        told apart and stepped without ghost rows)."""
        key = (self, n_blocks)
        if key not in _GHOST_ROWS_APPLY:
            eye = np.eye(n_blocks)
            ghosts = np.concatenate(_ghosts(self.periodic, eye))
            matrix = (ghosts[:-2] + ghosts[2:]) - 2 * eye
            _GHOST_ROWS_APPLY[key] = bool(np.array_equal(self.laplacian_matrix(n_blocks), matrix))
        return _GHOST_ROWS_APPLY[key]

    def with_ghost_rows(self, u: Float[Array, " blocks *batch"]) -> Float[Array, " rows *batch"]:
        """u with one ghost row before the first block and one after the last: the missing
        neighbours the end rule puts there (free ends: each end block itself, `u_0 = u_1`;
        periodic: the other end), so that the Laplacian is three slices of one array with no
        end case (`ghost_rows_apply`). The blocks-major kernel keeps a stage point in this form
        (`_integration/_solvers.sequential_step`): a Laplacian of shifted slices compiles to a
        loop that branches at the ends, which LLVM left scalar at 128 bits (issue 31)."""
        return jnp.concatenate(_ghosts(self.periodic, u))

    def laplacian_offset(
        self, u: Float[Array, " blocks *batch"]
    ) -> Float[Array, " blocks *ones"] | None:
        """The constant `c` of the coupling, shaped to broadcast against `u` (N along the leading
        axis, ones after it) and of its dtype, or None where it is zero (free and periodic ends,
        which then compile exactly as before)."""
        if not self.end_pull:
            return None
        c = np.zeros((u.shape[0],) + (1,) * (u.ndim - 1))
        c[0] += self.end_pull  # added, not set: with N = 1 both ends pull on one block
        c[-1] -= self.end_pull
        return jnp.asarray(c, u.dtype)


# `ghost_rows_apply` per (boundary, N): its check builds the Laplacian's matrix, once.
_GHOST_ROWS_APPLY: dict = {}


def _ghosts(periodic: bool, u):
    """(row before, u, row after) of `with_ghost_rows`."""
    if periodic:
        return u[-1:], u, u[:1]
    return u[:1], u, u[-1:]


def _free_laplacian(u):
    """The Laplacian with each end block's missing neighbour at its own offset, `u_0 = u_1` and
    `u_{N+1} = u_N`."""
    left = jnp.concatenate([u[:1], u[:-1]])
    right = jnp.concatenate([u[1:], u[-1:]])
    return left + right - 2 * u


class Free(AbstractBoundary):
    r"""Free ends at natural length (the default): an end block's missing neighbour sits one
    spacing away, `x_0 = x_1 - 1` and `x_{N+1} = x_N + 1` (in offsets `u_0 = u_1`,
    `u_{N+1} = u_N`), so the missing spring exerts no force and a chain at rest at `x_i = i`
    feels none from its ends. The end block feels `s1 (x_2 - x_1 - 1)`.

    This is jaxslip's reading of the paper's "free ends" with springs of rest length 1
    (docs/conventions.md); `jaxslip.FreeLiteral()` is Eq. 5 read literally.

    **Example:**

    ```python
    chain = jaxslip.Chain(50, jaxslip.Free())
    ```
    """

    periodic: ClassVar[bool] = False
    end_pull: ClassVar[float] = 0.0

    def laplacian(self, u):
        return _free_laplacian(u)


class FreeLiteral(AbstractBoundary):
    r"""Free ends read literally from paper Eq. 5: the missing neighbour of an end block sits at
    the end block's own position, `x_0 = x_1` and `x_{N+1} = x_N` in absolute coordinates.

    The end block then feels `s1 (x_2 - x_1)`: a spring of zero rest length. In co-moving
    coordinates this is the natural-length Laplacian of `jaxslip.Free()` plus a constant,

    $$x_2 - x_1 = (u_2 - u_1) + 1, \qquad x_{N-1} - x_N = (u_{N-1} - u_N) - 1,$$

    so a chain at rest at `x_i = i` feels a constant inward pull `+s1` on block 1 and `-s1` on
    block N, and nothing in the interior. It is a different model from `Free()`: the ends are
    compressed over a few blocks. Without the potential the static compression decays as
    `r^(i-1)` into the chain, with `r + 1/r = 2 + s2/s1` (decay length about `sqrt(s1/s2)`
    blocks, 1.7 at the standard set) and the end block displaced inward by
    `s1 / (s1 (1 - r) + s2)` sites (1.3 at the standard set). The event detector treats these
    ends as free (blocks 1 and N are not neighbours).

    **Example:**

    ```python
    chain = jaxslip.Chain(50, jaxslip.FreeLiteral())  # `jaxslip run --boundary free-literal`
    ```
    """

    periodic: ClassVar[bool] = False
    end_pull: ClassVar[float] = 1.0

    def laplacian(self, u):
        return _free_laplacian(u)


class Periodic(AbstractBoundary):
    """Periodic ends: `x_0 = x_N - N` and `x_{N+1} = x_1 + N` (a ring of N blocks of length N;
    in offsets `u_0 = u_N`, `u_{N+1} = u_1`).

    **Example:**

    ```python
    chain = jaxslip.Chain(50, jaxslip.Periodic())
    ```
    """

    periodic: ClassVar[bool] = True
    end_pull: ClassVar[float] = 0.0

    def laplacian(self, u):
        return jnp.roll(u, 1, axis=0) + jnp.roll(u, -1, axis=0) - 2 * u
