"""Physical parameters of the chain (paper Eq. 4-5)."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

_NAMES = ("s1", "s2", "k", "d", "v", "gamma")
PARAMETER_NAMES = _NAMES  # the fields of `Params`, in order (for the scans)
_MEANING = {
    "s1": "the spring constant between neighbouring blocks",
    "s2": "the pulling-spring constant",
    "k": "the depth of the random potential",
    "d": "the width parameter of the potential wells",
    "v": "the pulling speed",
    "gamma": "the viscous damping",
}


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _leaf(value) -> Float[Array, "..."]:
    return jnp.asarray(value, dtype=float)


class Params(eqx.Module):
    r"""Parameters of paper Eq. 5, one array leaf each (differentiable).

    $$x_i'' = s_1 (x_{i+1} - 2 x_i + x_{i-1}) + s_2 (v t - (x_i - i))
              - k \sum_l R_l (x_i - l) e^{-d (x_i - l)^2} - \gamma x_i'$$

    Each field is a scalar, or a 1-D array of one value per member of a batch (all batched fields
    must have the same length, or length 1).

    **Arguments:**

    - `s1`, `s2`, `k`, `d`, `v`, `gamma`: as in the equation; all must be finite, `v` and `d`
      positive, the others non-negative. Defaults: the paper's standard set.

    **Example:**

    ```python
    import jaxslip
    p = jaxslip.Params(k=320.0, gamma=5.0)
    ```
    """

    s1: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=60.0)
    s2: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=20.0)
    k: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=250.0)
    d: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=50.0)
    v: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=0.015)
    gamma: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=3.0)

    def __check_init__(self):
        sizes = set()
        for name in _NAMES:
            value = getattr(self, name)
            if value.ndim > 1:
                raise ValueError(
                    f"{name} has shape {value.shape}; pass a scalar or a 1-D array with one value "
                    "per batch member"
                )
            if value.ndim == 1:
                sizes.add(value.shape[0])
            if not _is_concrete(value):
                continue
            arr = np.asarray(value)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}={arr} ({_MEANING[name]}) must be finite")
            if name in ("v", "d"):
                if np.any(arr <= 0):
                    raise ValueError(
                        f"{name}={arr} ({_MEANING[name]}) must be positive; the paper uses "
                        f"{name}={_STANDARD[name]}"
                    )
            elif np.any(arr < 0):
                raise ValueError(
                    f"{name}={arr} ({_MEANING[name]}) must be non-negative; the paper uses "
                    f"{name}={_STANDARD[name]}"
                )
        sizes.discard(1)
        if len(sizes) > 1:
            raise ValueError(
                f"batched parameters have different lengths {sorted(sizes)}; give every batched "
                "field the same length (use jaxslip.Params.grid for a product grid)"
            )

    @property
    def batch_size(self) -> int | None:
        """Length of the batch, or None when every field is a scalar."""
        sizes = [getattr(self, n).shape[0] for n in _NAMES if getattr(self, n).ndim == 1]
        return max(sizes) if sizes else None

    def broadcast(self, size: int) -> "Params":
        """The same parameters with every field of shape (size,)."""
        return Params(**{n: jnp.broadcast_to(getattr(self, n), (size,)) for n in _NAMES})

    def member(self, index: int) -> "Params":
        """Parameters of batch member `index` (scalars pass through)."""
        return Params(
            **{
                n: (getattr(self, n)[index] if getattr(self, n).ndim else getattr(self, n))
                for n in _NAMES
            }
        )

    def as_dict(self) -> dict[str, float | list[float]]:
        """Plain Python values, for results files."""
        out = {}
        for n in _NAMES:
            arr = np.asarray(getattr(self, n))
            out[n] = float(arr) if arr.ndim == 0 else arr.tolist()
        return out

    def default_dt(self) -> float:
        """The paper's time step, 0.0002 of a loading cycle 1/v (needs one v for the batch)."""
        v = np.unique(np.asarray(self.v))
        if v.size != 1:
            raise ValueError(
                f"the batch has several pulling speeds {v.tolist()}, so there is no single default "
                "dt = 0.0002/v; pass dt explicitly"
            )
        return 0.0002 / float(v[0])

    def highest_frequency(self, max_depth: float = 1.0) -> float:
        """Upper bound of the chain's angular frequencies, `sqrt(4 s1 + s2 + k max|R|)`.

        The linearized force constant on one block is at most 4 s1 (neighbour springs) + s2 (pulling
        spring) + k max|R| (the curvature of one well: the derivative of k R z exp(-d z^2) at
        z = 0). Maximized over the batch. It sets the explicit solvers' step limits.
        """
        s1, s2, k = (np.max(np.asarray(getattr(self, n))) for n in ("s1", "s2", "k"))
        return math.sqrt(4 * s1 + s2 + k * max_depth)

    @classmethod
    def standard(cls) -> "Params":
        """The paper's standard set: s1=60, s2=20, k=250, d=50, v=0.015, gamma=3."""
        return cls(**_STANDARD)

    @classmethod
    def fig2(cls) -> "Params":
        """The set of the paper's Fig. 2: s1=30, s2=20, k=350, d=50, v=0.015, gamma=4."""
        return cls(**_FIG2)

    @classmethod
    def grid(cls, base: "Params | None" = None, **axes: ArrayLike) -> tuple["Params", dict]:
        """Product grid over the named parameters, flattened to one batch axis.

        **Arguments:**

        - `base`: the parameters not scanned (default: standard set).
        - `axes`: parameter name -> 1-D values, e.g. `k=[250, 300], gamma=[3, 4]`.

        **Returns:** `(params, coords)` with params batched over the product (last axis fastest)
        and `coords[name]` the value of each member.
        """
        base = cls.standard() if base is None else base
        unknown = set(axes) - set(_NAMES)
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}; choose from {_NAMES}")
        values = [np.atleast_1d(np.asarray(axes[n], dtype=float)) for n in axes]
        mesh = np.meshgrid(*values, indexing="ij") if values else []
        coords = {n: m.ravel() for n, m in zip(axes, mesh)}
        fields = {n: getattr(base, n) for n in _NAMES}
        fields.update({n: jnp.asarray(c) for n, c in coords.items()})
        return cls(**fields), coords


_STANDARD = dict(s1=60.0, s2=20.0, k=250.0, d=50.0, v=0.015, gamma=3.0)
_FIG2 = dict(s1=30.0, s2=20.0, k=350.0, d=50.0, v=0.015, gamma=4.0)
PRESETS = {"standard": _STANDARD, "fig2": _FIG2}
