"""The device split: a batch's leading axis spread over the local devices with `jax.shard_map`
(one CPU device per core, see `_jax_configuration.py`)."""

from __future__ import annotations

import functools

import jax
import numpy as np
from jax.sharding import Mesh, PartitionSpec


@functools.cache
def device_mesh(n_devices: int) -> Mesh:
    return Mesh(np.asarray(jax.local_devices()[:n_devices]), ("batch",))


def over_devices(batch_fn, n_devices: int):
    """`batch_fn(carry, frame, n_valid)` with the leading (batch) axis of `carry` and `frame`
    split over `n_devices` devices (`n_valid`, a scalar or None, is the same on every device)."""
    if n_devices == 1:
        return batch_fn
    spec = PartitionSpec("batch")

    def split(carry, frame, n_valid):
        if n_valid is None:
            return jax.shard_map(
                lambda c, f: batch_fn(c, f, None),
                mesh=device_mesh(n_devices),
                in_specs=(spec, spec),
                out_specs=spec,
                check_vma=False,
            )(carry, frame)
        return jax.shard_map(
            batch_fn,
            mesh=device_mesh(n_devices),
            in_specs=(spec, spec, PartitionSpec()),
            out_specs=spec,
            check_vma=False,
        )(carry, frame, n_valid)

    return split
