"""Shared type aliases."""

from __future__ import annotations

from jaxtyping import Array, ArrayLike, Float, Int

Scalar = Float[Array, ""]
ScalarLike = float | Float[ArrayLike, ""]
Positions = Float[Array, " blocks"]
Depths = Float[Array, " sites"]
IntScalar = Int[Array, ""]

__all__ = ["Array", "Depths", "Float", "Int", "IntScalar", "Positions", "Scalar", "ScalarLike"]
