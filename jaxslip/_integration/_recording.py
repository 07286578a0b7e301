"""What a chunk records of its samples: the displacement of every block over every sampling
interval (the event detector's input), or, computed where the displacements are, their slip
summary (slipping blocks as bits, and the moment of every run so far)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int


def displacement(u_before, u_after, drive):
    """`x(t_n) - x(t_{n-1})` of every block from two co-moving samples and the driver's travel
    per sampling interval, in float64 whatever the run's precision (the event detector's input)."""
    return (u_after.astype(jnp.float64) - u_before.astype(jnp.float64)) + jnp.asarray(
        drive, jnp.float64
    )


def pack_bits(mask: Bool[Array, " blocks *batch"]) -> Int[Array, " words *batch"]:
    """uint64 words whose bit `b` of word `j` is `mask[64 j + b]` (blocks on the leading axis)."""
    n_blocks, batch = mask.shape[0], mask.shape[1:]
    n_words = -(-n_blocks // 64)
    padded = (
        jnp.zeros((64 * n_words,) + batch, jnp.uint64).at[:n_blocks].set(mask.astype(jnp.uint64))
    )
    shifts = jnp.arange(64, dtype=jnp.uint64).reshape((1, 64) + (1,) * len(batch))
    # Distinct bits: their sum is their bitwise or.
    return jnp.sum(padded.reshape((n_words, 64) + batch) << shifts, axis=1, dtype=jnp.uint64)


def slip_summary(
    dx: Float[Array, "samples blocks *batch"], threshold
) -> tuple[Int[Array, "samples words *batch"], Float[Array, "samples blocks *batch"]]:
    """What the event detector needs of a chunk, computed where the displacements are.

    **Arguments:** `dx`: displacements with time leading (float64); `threshold`: dx_min, one per
    chain (broadcast against the trailing batch axes).

    **Returns:** `(words, sums)`. `words[t]`: the slipping blocks at sample t as bits
    (`pack_bits`). `sums[t, i]`: at a slipping point, the sum of `dx` over the points of block i
    slipping without a break from the chunk's first row or the last quiet point before t, up to
    t (a direct sum in time order, no cancellation); 0 elsewhere. At the last point of a run it
    is the run's moment.

    The host detector (`EnsembleEventDetector.push_summary`) then reads O(samples) words and one
    sum per run instead of every displacement: the threshold, run and moment passes over all
    lattice points move into the compiled chunk. The constant-step kernels compute the same
    thing sample by sample (`record_sample`); this whole-chunk form serves the adaptive path.
    """

    def step(total, d):
        outputs, total = _runs_record(d, threshold, total)
        return total, outputs

    _, (words, sums) = jax.lax.scan(step, jnp.zeros_like(dx[0]), dx)
    return words, sums


def _runs_record(dx, threshold, total):
    """One sample of `slip_summary`: `((words, sums), sums)`."""
    slipping = dx > threshold
    total = jnp.where(slipping, total + dx, 0.0)
    return (pack_bits(slipping), total), total


def initial_sums(collect, u):
    """The run sums a chunk starts from (`slip_summary`), or None when it does not record them."""
    return jnp.zeros(u.shape, jnp.float64) if collect == "runs" else None


def record_sample(collect, u_before, u_after, drive, sums, threshold):
    """What one sampling interval contributes to the chunk's output (see `advance`):
    `((u_samples, dx_samples, slip_words, run_sums), sums)`, None for what is not collected."""
    if not collect:
        return (None, None, None, None), sums
    dx = displacement(u_before, u_after, drive)
    if collect == "runs":
        (words, sums), _ = _runs_record(dx, threshold, sums)
        return (None, None, words, sums), sums
    return ((u_after if collect is True else None), dx, None, None), sums


def only_valid(sample, n_valid):
    """`sample(carry, n)` of a chunk's scan, run only for `n < n_valid` (a runtime count): the
    later samples keep the carry and record zeros (no slip), so that one chunk compiled at
    `n_samples` serves every shorter one and no run length compiles a chunk of its own. With
    `n_valid=None` every sample runs (no branch)."""
    if n_valid is None:
        return sample

    def masked(c, n):
        recorded = jax.eval_shape(sample, c, n)[1]

        def idle(c, n):
            return c, jax.tree.map(lambda r: jnp.zeros(r.shape, r.dtype), recorded)

        return jax.lax.cond(n < n_valid, sample, idle, c, n)

    return masked


def steps_taken(n_samples: int, m: int, n_valid=None):
    """Integration steps of a constant-step chunk of `n_samples` compiled samples of `m` steps
    of which `n_valid` run (`only_valid`)."""
    if n_valid is None:
        return jnp.asarray(n_samples * m, jnp.int32)
    return (jnp.minimum(n_valid, n_samples) * m).astype(jnp.int32)
