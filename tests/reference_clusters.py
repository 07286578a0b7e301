"""Slip events of a trajectory found without the library: scipy.ndimage's labels of the slip mask
(the reference of tests that check the events a run finds)."""

import numpy as np
import scipy.ndimage


def scipy_clusters(dx, threshold, periodic):
    """The events of a trajectory's displacements dx (steps x blocks) by scipy.ndimage: the
    4-connected clusters of dx > threshold (label), joined across the seam for periodic ends,
    their moments summed by ndimage.sum; sorted by start step, first block, moment."""
    mask = dx > threshold
    labels, n = scipy.ndimage.label(mask)
    if periodic:  # block N-1 touches block 0: merge the labels that meet across the seam
        parent = np.arange(n + 1)

        def root(i):
            while parent[i] != i:
                i = parent[i]
            return i

        for a, b in zip(labels[:, -1], labels[:, 0]):
            if a and b:
                parent[root(a)] = root(b)
        labels = np.vectorize(root)(labels) * (labels > 0)
    index = np.unique(labels[labels > 0])
    rows, blocks = np.indices(mask.shape)
    first_row = scipy.ndimage.minimum(rows, labels, index).astype(int)
    n_blocks = mask.shape[1]
    out = {
        "moment": scipy.ndimage.sum(dx, labels, index),
        "step_start": first_row,
        "duration": scipy.ndimage.maximum(rows, labels, index).astype(int) - first_row + 1,
        "n_points": scipy.ndimage.sum(mask, labels, index).astype(int),
    }
    first, last, count = [], [], []
    for label in index:
        present = np.any(labels == label, axis=0)
        count.append(int(present.sum()))
        columns = np.flatnonzero(present)
        if not periodic or present.all():
            first.append(columns[0] if not present.all() else 0)
            last.append(columns[-1] if not present.all() else n_blocks - 1)
            continue
        # the arc that leaves out the largest circular gap of absent blocks
        gaps = np.diff(np.append(columns, columns[0] + n_blocks))
        widest = int(np.argmax(gaps))
        first.append(columns[(widest + 1) % columns.size])
        last.append(columns[widest])
    out.update(first_block=np.array(first), last_block=np.array(last), n_blocks=np.array(count))
    order = np.lexsort((out["moment"], out["first_block"], out["step_start"]))
    return {name: np.asarray(value)[order] for name, value in out.items()}
