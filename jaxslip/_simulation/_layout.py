"""The layout of a run's chunk loop: everything `execute_plan` derives from a `Plan` before its
first chunk, in one object (`ChunkLayout`): the members padded to a multiple of the devices, their
parameters, depths and initial offsets, the vector field and the stepping, the chunk length and
the list of chunks, the slip thresholds, and the lanes (one slice of members per device). The
helpers that place a chunk in the run (`frame_at`, `site_range`) serve `Ensemble` too."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._integration import Carry, Stepping, _blocks_major
from .._model import ChainField, Frame, Params
from ._plan import Plan

CHUNK_BYTES = 32 * 2**20


def member_bucket(per_device: int) -> int:
    """Chains per device compiled for a batch of `per_device` chains per device: the next of
    1, 2, 4, 8, 12, 16, 24, 32, 48, ... (powers of two, and 1.5 times them from 12 on), so that
    every batch count up to a bucket reuses its compiled chunk and padding is at most a third of
    the work beyond 8 chains. Below 8 only powers of two: 3 chains would run on the vmapped
    kernel, 4 on the blocks-major one, which is faster even with a padding chain
    (`_integration/_blocks_major.py`)."""
    power = 1 << (max(per_device, 1) - 1).bit_length()  # the power of two at or above
    if power > 8 and power * 3 // 4 >= per_device:
        return power * 3 // 4
    return power


def site_bucket(n_sites: int) -> int:
    """Sites compiled for a realization of `n_sites`: the next power of two, at least 256 (the
    depths past the realization are zero, no well, as outside it anyway)."""
    return max(256, 1 << (n_sites - 1).bit_length())


def padded_members(n_members: int, n_devices: int) -> int:
    """Members compiled for `n_members` on `n_devices` (a bucket per device, `member_bucket`)."""
    return member_bucket(-(-n_members // n_devices)) * n_devices


def padded_depths(depths: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """`depths[rows]`, zero-padded to `site_bucket` sites."""
    out = np.zeros((rows.size, site_bucket(depths.shape[1])))
    out[:, : depths.shape[1]] = depths[rows]
    return out


def _member_arrays(plan: Plan, n_padded: int):
    """Per-member parameters, depths and initial offsets, padded to `n_padded` members by
    repeating the last one (padding members are integrated but never read) and the depths to
    `site_bucket` sites, so that the compiled chunk depends on neither the batch count (up to
    its bucket) nor the run's length."""
    members = np.minimum(np.arange(n_padded), plan.batch - 1)
    p_index, r_index = members // plan.realizations, members % plan.realizations
    params = plan.params.broadcast(plan.n_param_sets)
    params = jax.tree.map(lambda a: np.asarray(a)[p_index], params)
    return params, padded_depths(plan.depths, r_index), plan.initial_offsets[r_index]


def chunk_samples(plan: Plan, n_padded: int, n_devices: int, stepping: Stepping) -> int:
    """Samples per chunk: the integrator's `chunk_samples`, or sized to keep a chunk's output near
    `CHUNK_BYTES` (with the floors and caps measured below)."""
    if plan.integrator.chunk_samples is not None:
        return plan.integrator.chunk_samples
    per_sample = n_padded * plan.chain.n_blocks * 8
    # Wide batches get at least 512 samples per chunk (up to 8x the nominal memory): the event
    # detector has a fixed cost per call, so short chunks of many members spend much of their
    # time in it. Measured end to end at batch 256 (2000 and 8000 steps, best of 4): 256 samples
    # per chunk 55.6 and 51.6 M block-steps/s, 512 samples 56.8 and 57.3 M, 1024 samples 51.7
    # and 55.2 M (with the detector of `_events/` and the lanes of `_integration/_lanes.py`; the old
    # detector, one call per member, had needed 1024).
    floor = min(512, 8 * CHUNK_BYTES // per_sample)
    samples = int(np.clip(CHUNK_BYTES // per_sample, max(floor, 16), 50_000))
    if n_padded // n_devices == 1 and _blocks_major.applies(
        stepping, n_padded, n_devices, plan.chain.n_blocks
    ):
        # Short enough for a small depth window (50,000 samples would span 10 sites of drive);
        # independent of dt, so that a run at a new dt reuses the compiled chunk.
        samples = min(samples, _blocks_major.SINGLE_CHAIN_CHUNK)
    return samples


def frame_at(
    plan,
    params,
    depths,
    step0: int,
    dtype,
    threshold=None,
    device=None,
    constants: Frame | None = None,
) -> Frame:
    """The `Frame` of a chunk that starts at step `step0`: the driver's offset `v t_0` split
    into an integer shift of every block's site and an O(1) fraction (see `ChainField`), put on
    `device` (default: JAX's default device).

    `constants`: the parts that do not change from chunk to chunk (parameters, depths,
    threshold), already on `device` (`frame_constants`); then only the shift and the fraction are
    put there: 0.43 ms of host work per chunk instead of 1.09 ms (measured in isolation; a
    one-chain chunk takes 25-35 ms, and this runs on the lane's path between two chunks)."""
    v = np.asarray(params.v, float)
    drive = v * (step0 * plan.dt)
    shift = np.floor(drive)
    base = np.arange(1, plan.chain.n_blocks + 1)[None, :] + shift[:, None].astype(np.int64)
    # Built from NumPy arrays and put on the device in one transfer: a cast, or a copy between
    # devices, done by JAX compiles a small program once per shape (batch bucket).
    if constants is None:
        constants = frame_constants(params, depths, dtype, threshold, device)
    base, frac = jax.device_put((base.astype(np.int32), np.asarray(drive - shift, dtype)), device)
    return dataclasses.replace(constants, base=base, frac=frac)


def frame_constants(params, depths, dtype, threshold=None, device=None) -> Frame:
    """The parts of a chunk's `Frame` that stay the same over a run, on `device` (its `base`
    and `frac` are placeholders that `frame_at` replaces)."""
    cast = lambda a: np.asarray(a, dtype)
    params, depths, base, frac, threshold = jax.device_put(  # in one transfer
        (
            jax.tree.map(cast, params),
            cast(depths),
            np.zeros(1, np.int32),
            np.zeros((), dtype),
            None if threshold is None else np.asarray(threshold, np.float64),
        ),
        device,
    )
    return Frame(params=params, depths=depths, base=base, frac=frac, threshold=threshold)


def site_range(plan, params, u_lo, u_hi, step0, n_steps):
    """Lowest and highest site each member's wells reached in a chunk of `n_steps` steps from
    `step0`, from the chunk's extremes of `u` (to check that no block left the potential)."""
    v = np.asarray(params.v, float)[:, None]
    i = np.arange(1, plan.chain.n_blocks + 1)[None, :]
    lo = i + np.floor(u_lo + v * step0 * plan.dt) - (plan.wells_per_side - 1)
    hi = i + np.floor(u_hi + v * (step0 + n_steps) * plan.dt) + plan.wells_per_side
    return lo.min(axis=1), hi.max(axis=1)


@dataclasses.dataclass(frozen=True, eq=False)
class ChunkLayout:
    """What `execute_plan` derives from a `Plan` before its first chunk (see the module docstring).

    **Fields:**

    - `n_devices`: devices (and lanes) the members are split over; `n_padded`: members, padded
      to a multiple of `n_devices` by repeating the last one.
    - `params`, `depths`, `offsets`, `v`: per padded member, its parameters (NumPy leaves), its
      potential's depths, its initial offsets `x_i(0) - i` and its pulling speed.
    - `field`, `stepping`, `dtype`: the vector field, how to step, and the precision.
    - `chunk_samples`: sampling intervals per chunk; `burn_samples`, `total_samples`: of the
      burn-in and of the collected part; `chunks`: `(collect?, first sample index from t = 0,
      n_samples)` of every chunk, burn-in first.
    - `threshold`: the slip threshold dx_min of every member.
    - `devices`: each lane's device (`[None]` without a device split); `lane_members`: each
      lane's slice of members; `lane_inputs`: each lane's `(params, depths, threshold)`, sliced
      once for all its chunks.
    """

    n_devices: int
    n_padded: int
    params: Params
    depths: np.ndarray
    offsets: np.ndarray
    v: np.ndarray
    field: ChainField
    stepping: Stepping
    dtype: np.dtype
    chunk_samples: int
    burn_samples: int
    total_samples: int
    chunks: list[tuple[bool, int, int]]
    threshold: np.ndarray
    devices: list
    lane_members: list[slice]
    lane_inputs: list[tuple[Params, np.ndarray, np.ndarray]]

    def initial_carry(self) -> Carry:
        """Every member at rest at its initial offsets (co-moving velocity `-v`)."""
        return Carry(
            jnp.asarray(self.offsets, self.dtype),
            jnp.asarray(-self.v[:, None] * np.ones_like(self.offsets), self.dtype),
        )


def chunk_layout(plan: Plan) -> ChunkLayout:
    """The `ChunkLayout` of a plan on this process's devices."""
    integ = plan.integrator
    dtype = jnp.dtype(integ.dtype)
    n_devices = min(jax.local_device_count(), plan.batch)
    n_padded = padded_members(plan.batch, n_devices)
    params, depths, offsets = _member_arrays(plan, n_padded)
    field = ChainField(plan.chain.boundary, plan.wells_per_side)
    stepping = Stepping(
        integ.solver,
        integ.stepsize_controller,
        jnp.asarray(plan.dt),
        integ.sample_every,
        integ.max_steps,
    )
    v = np.asarray(params.v, float)
    m = integ.sample_every
    per_chunk = chunk_samples(plan, n_padded, n_devices, stepping)
    total_samples = -(-plan.steps // m)
    burn_samples = -(-plan.burn_steps // m)
    chunks = []  # (collect?, first sample index from t = 0, n_samples)
    for collect, first, count in ((False, 0, burn_samples), (True, burn_samples, total_samples)):
        for s in range(0, count, per_chunk):
            chunks.append((collect, first + s, min(per_chunk, count - s)))
    threshold = plan.event_options.threshold_factor * v * plan.dt * m
    # One lane per device (`_integration/_lanes.py`): a contiguous slice of members.
    width = n_padded // n_devices
    devices = jax.local_devices()[:n_devices] if n_devices > 1 else [None]
    lane_members = [slice(i * width, (i + 1) * width) for i in range(n_devices)]
    lane_inputs = [
        (
            jax.tree.map(lambda a, members=members: a[members], params),
            depths[members],
            threshold[members],
        )
        for members in lane_members
    ]
    return ChunkLayout(
        n_devices=n_devices,
        n_padded=n_padded,
        params=params,
        depths=depths,
        offsets=offsets,
        v=v,
        field=field,
        stepping=stepping,
        dtype=dtype,
        chunk_samples=per_chunk,
        burn_samples=burn_samples,
        total_samples=total_samples,
        chunks=chunks,
        threshold=threshold,
        devices=devices,
        lane_members=lane_members,
        lane_inputs=lane_inputs,
    )
