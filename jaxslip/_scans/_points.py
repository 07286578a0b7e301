"""The points of a parameter scan: a product grid or an explicit list of parameter sets.

A point fixes every setting that may be scanned: the six physical parameters of paper Eq. 5
(`s1`, `s2`, `k`, `d`, `v`, `gamma`) or, for the Carlson-Langer chain, its four (`l`, `alpha`,
`sigma`, `nu`), the number of blocks `N` and the threshold factor `threshold_factor` (c in
`dx_min = c v dt`). What a point does not name comes from the base
`Params`, `Chain` and `EventOptions` of the scan.

A grid keeps its axes as dimensions (`k` x `gamma`, last axis fastest, like `Params.grid`); a list
has one dimension, `point`. Points are numbered in C order of the grid (or list order): that
number is the `point` index used by the scan's store and by the per-event variables of a dataset.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

from .._model import CARLSON_LANGER_NAMES, PARAMETER_NAMES

# The random potential's six parameters and the Carlson-Langer chain's four (a scan's base
# parameters say which model it runs; `_tasks.py` refuses the other model's names).
SCANNABLE = (*PARAMETER_NAMES, *CARLSON_LANGER_NAMES, "N", "threshold_factor")
_INTEGER = ("N",)


def _check_value(name: str, value) -> float | int:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} is not a number") from None
    if not math.isfinite(number):
        raise ValueError(f"{name}={value!r} must be finite")
    if name in _INTEGER:
        if number != int(number) or number < 2:
            raise ValueError(f"{name}={value!r} must be an integer number of blocks >= 2")
        return int(number)
    return number


def _check_name(name) -> str:
    if name not in SCANNABLE:
        raise ValueError(f"cannot scan {name!r}; scannable settings are {', '.join(SCANNABLE)}")
    return name


@dataclasses.dataclass(frozen=True)
class ScanPoints:
    """Resolved points of a scan.

    **Fields:**

    - `dims`: dimension names, the grid's axes in order, or `("point",)` for a list.
    - `shape`: the length of each dimension.
    - `axes`: for a grid, each axis' values (`dims[j]` -> tuple); empty for a list.
    - `values`: setting name -> one value per point (C order), for every setting that some point
      sets (the scanned ones).
    """

    dims: tuple[str, ...]
    shape: tuple[int, ...]
    axes: dict[str, tuple]
    values: dict[str, tuple]

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def is_grid(self) -> bool:
        return self.dims != ("point",)

    def point(self, index: int) -> dict[str, float | int]:
        """The scanned settings of point `index` (C order)."""
        return {name: values[index] for name, values in self.values.items()}

    def to_json(self) -> dict:
        if self.is_grid:
            return {"grid": {name: list(self.axes[name]) for name in self.dims}}
        return {"points": [self.point(i) for i in range(self.size)]}

    @classmethod
    def from_grid(cls, grid: Mapping[str, Sequence]) -> ScanPoints:
        """Product of the axes `grid[name]` (each a non-empty 1-D sequence of distinct values)."""
        axes = {}
        for name, raw in grid.items():
            _check_name(name)
            values = np.atleast_1d(np.asarray(raw, dtype=object))
            if values.ndim != 1 or values.size == 0:
                raise ValueError(f"the values of {name} must be a non-empty 1-D list, got {raw!r}")
            checked = tuple(_check_value(name, v) for v in values)
            if len(set(checked)) != len(checked):
                raise ValueError(
                    f"the values of {name} repeat ({list(checked)}); give each value once"
                )
            axes[name] = checked
        dims = tuple(axes)
        shape = tuple(len(axes[name]) for name in dims)
        mesh = np.meshgrid(*[np.arange(n) for n in shape], indexing="ij") if dims else []
        values = {name: tuple(axes[name][i] for i in m.ravel()) for name, m in zip(dims, mesh)}
        if not dims:  # an empty grid is the single base point
            return cls(dims=("point",), shape=(1,), axes={}, values={})
        return cls(dims=dims, shape=shape, axes=axes, values=values)

    @classmethod
    def from_list(cls, points: Sequence[Mapping[str, float]]) -> ScanPoints:
        """An explicit list of parameter sets (each a mapping of scanned settings)."""
        if isinstance(points, Mapping) or not len(points):
            raise ValueError(
                "points must be a non-empty list of mappings such as "
                "[{'k': 250, 'gamma': 3}, {'k': 300, 'gamma': 5}]"
            )
        names: list[str] = []
        for point in points:
            if not isinstance(point, Mapping):
                raise ValueError(f"each point must be a mapping of settings, got {point!r}")
            for name in point:
                if _check_name(name) not in names:
                    names.append(name)
        rows = []
        for index, point in enumerate(points):
            missing = [n for n in names if n not in point]
            if missing:
                raise ValueError(
                    f"point {index} lacks {', '.join(missing)}; give every point the same settings"
                )
            rows.append({n: _check_value(n, point[n]) for n in names})
        keys = [tuple(row[n] for n in names) for row in rows]
        if len(set(keys)) != len(keys):
            raise ValueError("the list of points holds the same point twice; give each once")
        values = {n: tuple(row[n] for row in rows) for n in names}
        return cls(dims=("point",), shape=(len(rows),), axes={}, values=values)

    @classmethod
    def from_json(cls, spec: dict) -> ScanPoints:
        return cls.from_grid(spec["grid"]) if "grid" in spec else cls.from_list(spec["points"])
