"""Shared type aliases."""

from __future__ import annotations

from typing import Union

from jaxtyping import Array, ArrayLike, Float, Int

Scalar = Float[Array, ""]
ScalarLike = Union[float, Float[ArrayLike, ""]]
Positions = Float[Array, " blocks"]
Depths = Float[Array, " sites"]
IntScalar = Int[Array, ""]

__all__ = ["Scalar", "ScalarLike", "Positions", "Depths", "IntScalar", "Float", "Int", "Array"]
