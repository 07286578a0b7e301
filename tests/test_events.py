"""Slip-event detector against scipy.ndimage.label, whole-array and streamed in chunks."""

import numpy as np
import pytest
from scipy import ndimage

from jaxslip._events import (
    EnsembleEventDetector,
    EventDetector,
    Events,
    detect_events,
    label_points,
    split_by_member,
)

LATTICES = [(4, False), (8, False), (4, True), (8, True)]
CHUNK_SIZES = [None, 1, 2, 7, 64]


# ---------------------------------------------------------------- reference (scipy + Python loops)


def reference_labels(mask, connectivity, periodic):
    """ndimage.label, then a union-find that merges the labels touching across the seam."""
    structure = ndimage.generate_binary_structure(2, 1 if connectivity == 4 else 2)
    labels, n = ndimage.label(mask, structure)
    if not periodic:
        return labels
    parent = np.arange(n + 1)

    def find(a):
        while parent[a] != a:
            a = parent[a]
        return a

    pairs = [(labels[:, -1], labels[:, 0])]
    if connectivity == 8:
        pairs += [(labels[:-1, -1], labels[1:, 0]), (labels[:-1, 0], labels[1:, -1])]
    for left, right in pairs:
        for a, b in zip(left, right):
            if a and b:
                parent[find(a)] = find(b)
    roots = np.array([find(a) for a in range(n + 1)])[labels]
    return np.searchsorted(np.union1d([0], roots), roots)  # 0 stays background


def reference_arc(blocks, n_blocks, periodic):
    """(first, last) block: min/max, or for a ring the arc leaving out the largest gap."""
    blocks = sorted(set(blocks))
    if not periodic:
        return blocks[0], blocks[-1]
    if len(blocks) == n_blocks:
        return 0, n_blocks - 1
    best = None
    for k, b in enumerate(blocks):
        after = blocks[(k + 1) % len(blocks)]
        gap = (after - b - 1) % n_blocks
        if best is None or (gap, -after) > best[0]:
            best = ((gap, -after), after, b)
    return best[1], best[2]


def reference_events(dx, labels, periodic):
    """Rows (step_start, first, start_col, duration, last, n_blocks, n_points, moment), sorted."""
    out = []
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")
    splits = np.flatnonzero(np.diff(lab[order])) + 1
    for sel in np.split(order, splits) if order.size else []:
        r, c = rows[sel], cols[sel]
        first, last = reference_arc(c, labels.shape[1], periodic)
        start = r.min()
        out.append(
            (
                start,
                first,
                c[r == start].min(),
                r.max() - start + 1,
                last,
                len(set(c)),
                len(r),
                dx[r, c].sum(),
            )
        )
    out.sort()
    return out


def assert_matches(events, reference):
    assert len(events) == len(reference)
    if not reference:
        return
    ref = np.array(reference)
    got = np.stack(
        [
            events.step_start,
            events.first_block,
            events.duration,
            events.last_block,
            events.n_blocks,
            events.n_points,
        ],
        axis=1,
    )
    np.testing.assert_array_equal(got, ref[:, [0, 1, 3, 4, 5, 6]].astype(np.int64))
    np.testing.assert_allclose(events.moment, ref[:, 7], rtol=1e-12, atol=0)


def random_cases(seed, n_cases):
    rng = np.random.default_rng(seed)
    shapes = [(1, 1), (5, 1), (40, 2), (30, 3), (1, 20), (300, 20), (40, 130)]  # 130: 3 words
    for k in range(n_cases):
        shape = (
            shapes[k] if k < len(shapes) else (int(rng.integers(1, 301)), int(rng.integers(1, 21)))
        )
        density = rng.uniform(0.05, 0.6)
        yield rng.random(shape), 1.0 - density  # dx > threshold with probability `density`


# ---------------------------------------------------------------- random masks against reference


@pytest.mark.parametrize("connectivity,periodic", LATTICES)
def test_random_against_ndimage(connectivity, periodic):
    for dx, threshold in random_cases(seed=connectivity + 10 * periodic, n_cases=14):
        mask = dx > threshold
        reference = reference_events(dx, reference_labels(mask, connectivity, periodic), periodic)
        for chunk_size in CHUNK_SIZES:
            events = detect_events(
                dx, threshold, connectivity=connectivity, periodic=periodic, chunk_size=chunk_size
            )
            assert_matches(events, reference)


@pytest.mark.parametrize("connectivity,periodic", LATTICES)
def test_label_points_partition_and_order(connectivity, periodic):
    for dx, threshold in random_cases(seed=100 + connectivity + periodic, n_cases=10):
        mask = dx > threshold
        labels, n = label_points(mask, connectivity=connectivity, periodic=periodic)
        ref = reference_labels(mask, connectivity, periodic)
        assert labels.shape == mask.shape and labels.dtype == np.int64
        np.testing.assert_array_equal(labels > 0, mask)
        # Same partition: the label pairs over slipping points form a bijection.
        pairs = np.unique(np.stack([labels[mask], ref[mask]]), axis=1)
        assert n == ref.max() == pairs.shape[1] == len(np.unique(pairs[0]))
        # Same order as detect_events: per-label sums of dx are the moments.
        events = detect_events(dx, threshold, connectivity=connectivity, periodic=periodic)
        sums = np.bincount(labels.ravel(), weights=dx.ravel(), minlength=n + 1)[1:]
        np.testing.assert_allclose(sums, events.moment, rtol=1e-12)
        np.testing.assert_array_equal(
            np.bincount(labels.ravel(), minlength=n + 1)[1:], events.n_points
        )


@pytest.mark.parametrize("connectivity,periodic", [(4, False), (8, True)])
def test_irregular_pushes_match_whole(connectivity, periodic):
    rng = np.random.default_rng(7)
    dx = rng.random((400, 12))
    whole = detect_events(dx, 0.7, connectivity=connectivity, periodic=periodic)
    detector = EventDetector(12, connectivity=connectivity, periodic=periodic)
    parts, start = [], 0
    while start < len(dx):
        size = int(rng.choice([0, 1, 3, 17, 50]))
        part = detector.push(dx[start : start + size], 0.7)
        assert np.all(np.diff(part.step_start) >= 0)  # each push is sorted
        parts.append(part)
        start += size
    parts.append(detector.finish())
    streamed = Events.concatenate(parts)
    assert detector.n_open == 0
    order = np.lexsort((streamed.first_block, streamed.step_start))
    streamed = streamed.select(order)
    for name in ("step_start", "duration", "first_block", "last_block", "n_blocks", "n_points"):
        np.testing.assert_array_equal(getattr(streamed, name), getattr(whole, name), name)
    np.testing.assert_allclose(streamed.moment, whole.moment, rtol=1e-12)


@pytest.mark.parametrize("connectivity,periodic", LATTICES)
def test_ensemble_detector_equals_members_alone(connectivity, periodic):
    # Members with their own thresholds (and densities), streamed together in irregular chunks:
    # each member's events equal the scipy reference of its own lattice, and no event spans two
    # members although member b's last block sits next to member b + 1's first in memory.
    rng = np.random.default_rng(30 + connectivity + periodic)
    n_members, n_rows, n_blocks = 5, 240, 9
    dx = rng.random((n_members, n_rows, n_blocks))
    threshold = rng.uniform(0.3, 0.8, n_members)
    dx[2] = 1.0  # one member slips everywhere: a single event, open through every chunk
    detector = EnsembleEventDetector(
        n_members, n_blocks, connectivity=connectivity, periodic=periodic
    )
    parts, start = [], 0
    while start < n_rows:
        size = int(rng.choice([0, 1, 2, 13, 60]))
        events, member = detector.push(dx[:, start : start + size], threshold, step_offset=start)
        assert np.all(np.diff(member) >= 0)  # sorted by member
        parts.append((events, member))
        start += size
    parts.append(detector.finish())
    assert detector.n_open == 0
    events = Events.concatenate([e for e, _ in parts])
    member = np.concatenate([b for _, b in parts])
    by_member = np.argsort(member, kind="stable")
    per_member = split_by_member(events.select(by_member), member[by_member], n_members)
    for b in range(n_members):
        mask = dx[b] > threshold[b]
        reference = reference_events(
            dx[b], reference_labels(mask, connectivity, periodic), periodic
        )
        mine = per_member[b]
        order = np.lexsort((mine.first_block, mine.step_start))
        assert_matches(mine.select(order), reference)
    assert len(per_member[2]) == 1 and per_member[2].n_points[0] == n_rows * n_blocks


def test_ensemble_detector_errors():
    with pytest.raises(ValueError, match="n_members"):
        EnsembleEventDetector(0, 5)
    detector = EnsembleEventDetector(3, 5)
    with pytest.raises(ValueError, match=r"shape \(3, T, 5\)"):
        detector.push(np.zeros((2, 4, 5)), 0.5)
    with pytest.raises(ValueError, match="threshold"):
        detector.push(np.zeros((3, 4, 5)), [0.5, np.nan, 0.5])
    dx = np.zeros((3, 4, 5))
    dx[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite displacements, at member 1, row 2"):
        detector.push(dx, 0.5)


# ---------------------------------------------------------------- hand-made cases


def grid(n_rows, n_blocks, points, value=1.0):
    dx = np.zeros((n_rows, n_blocks))
    for r, c in points:
        dx[r, c] = value
    return dx


def test_cluster_wrapping_the_seam():
    dx = grid(3, 50, [(1, 48), (1, 49), (1, 0), (2, 0), (2, 1)])
    wrapped = detect_events(dx, 0.5, periodic=True, chunk_size=1)
    assert len(wrapped) == 1
    assert (wrapped.first_block[0], wrapped.last_block[0]) == (48, 1)
    assert (wrapped.n_blocks[0], wrapped.n_points[0], wrapped.duration[0]) == (4, 5, 2)
    assert wrapped.step_start[0] == 1
    free = detect_events(dx, 0.5, periodic=False)
    np.testing.assert_array_equal(free.first_block, [0, 48])
    np.testing.assert_array_equal(free.last_block, [1, 49])


def test_cluster_covering_every_block():
    dx = grid(2, 6, [(0, c) for c in range(6)])
    events = detect_events(dx, 0.5, periodic=True)
    assert (events.first_block[0], events.last_block[0], events.n_blocks[0]) == (0, 5, 6)


def test_diagonal_only_contact():
    dx = grid(4, 10, [(0, 2), (1, 3), (2, 9), (3, 0)])  # (2, 9)-(3, 0) is diagonal across the seam
    assert len(detect_events(dx, 0.5, connectivity=4)) == 4
    assert len(detect_events(dx, 0.5, connectivity=8)) == 3
    assert len(detect_events(dx, 0.5, connectivity=4, periodic=True)) == 4
    joined = detect_events(dx, 0.5, connectivity=8, periodic=True, chunk_size=1)
    assert len(joined) == 2
    assert (joined.first_block[1], joined.last_block[1], joined.duration[1]) == (9, 0, 2)


def test_event_open_for_many_chunks():
    dx = grid(1001, 8, [(r, 3) for r in range(1000)], value=0.25)
    dx[500, 4] = 0.25
    detector = EventDetector(8)
    for start in range(0, 994, 7):  # the event touches the last row of every one of these chunks
        assert len(detector.push(dx[start : start + 7], 0.1)) == 0
        assert detector.n_open == 1  # O(open events) state: one event, one carried point
        assert (detector._ensemble._carry >= 0).sum() == 1
    events = Events.concatenate([detector.push(dx[994:], 0.1), detector.finish()])
    assert len(events) == 1 and detector.n_open == 0
    assert (events.step_start[0], events.duration[0], events.n_points[0]) == (0, 1000, 1001)
    assert (events.first_block[0], events.last_block[0], events.n_blocks[0]) == (3, 4, 2)
    np.testing.assert_allclose(events.moment, [0.25 * 1001])
    np.testing.assert_allclose(events.mu, np.log([0.25 * 1001]))


def test_u_shape_joins_in_later_chunk():
    # Two arms (blocks 2 and 6) open as separate events, joined by a bar at row 10, then a third
    # arm continues past the join: the merged event stays open after merging.
    points = [(r, 2) for r in range(10)] + [(r, 6) for r in range(10)]
    points += [(10, c) for c in range(2, 7)] + [(11, 4), (12, 4)]
    dx = grid(14, 9, points)
    detector = EventDetector(9)
    assert len(detector.push(dx[:4], 0.5)) == 0 and detector.n_open == 2
    assert len(detector.push(dx[4:8], 0.5)) == 0 and detector.n_open == 2
    assert len(detector.push(dx[8:11], 0.5)) == 0 and detector.n_open == 1
    assert len(detector.push(dx[11:12], 0.5)) == 0 and detector.n_open == 1
    events = detector.push(dx[12:], 0.5)
    assert len(events) == 1 and len(detector.finish()) == 0
    assert (events.step_start[0], events.duration[0], events.n_points[0]) == (0, 13, 27)
    assert (events.first_block[0], events.last_block[0], events.n_blocks[0]) == (2, 6, 5)


def test_split_then_rejoin_is_one_event():
    points = [(0, c) for c in range(1, 6)] + [(r, 1) for r in range(1, 4)]
    points += [(r, 5) for r in range(1, 4)] + [(4, c) for c in range(1, 6)]  # a ring
    for chunk_size in (1, 2, 3):
        events = detect_events(grid(6, 7, points), 0.5, chunk_size=chunk_size)
        assert len(events) == 1 and events.n_points[0] == 16


def test_chunk_edge_cases_and_step_offset():
    detector = EventDetector(4)
    assert len(detector.push(np.zeros((0, 4)), 0.5)) == 0
    assert len(detector.push(np.zeros((3, 4)), 0.5)) == 0  # no slip
    assert len(detector.push(np.ones((2, 4)), 0.5, step_offset=100)) == 0  # all slipping, open
    events = detector.push(np.zeros((1, 4)), 0.5)  # a single quiet row closes it
    assert (events.step_start[0], events.duration[0], events.n_points[0]) == (100, 2, 8)
    assert (events.first_block[0], events.last_block[0], events.n_blocks[0]) == (0, 3, 4)
    assert len(detector.finish()) == 0
    assert len(detect_events(np.zeros((0, 4)), 0.5)) == 0
    assert len(detect_events(np.ones((5, 4)), 0.5, chunk_size=1)) == 1


def test_events_container():
    events = detect_events(grid(5, 6, [(0, 0), (2, 3), (2, 4), (4, 1)]), 0.5)
    assert len(events) == 3
    np.testing.assert_array_equal(events.step_start, [0, 2, 4])
    assert len(events.select(events.n_points > 1)) == 1
    assert events.select(2).step_start.tolist() == [4]
    assert events.select([2, 0]).step_start.tolist() == [4, 0]
    both = Events.concatenate([events, Events.empty(), events])
    assert len(both) == 6 and both.step_start.dtype == np.int64
    assert len(Events.concatenate([])) == 0 and Events.empty().moment.dtype == np.float64


# ---------------------------------------------------------------- errors


def test_errors():
    with pytest.raises(ValueError, match="connectivity"):
        EventDetector(5, connectivity=6)
    with pytest.raises(ValueError, match="connectivity"):
        label_points(np.zeros((2, 3), bool), connectivity=2)
    with pytest.raises(ValueError, match="n_blocks"):
        EventDetector(0)
    dx = np.zeros((6, 5))
    dx[3, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite displacements, at row 3"):
        detect_events(dx, 0.5)
    with pytest.raises(ValueError, match="non-finite displacements, at row 3"):
        detect_events(dx, 0.5, chunk_size=2)
    dx[3, 2] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        EventDetector(5).push(dx, 0.5)
    with pytest.raises(ValueError, match="2-D"):
        detect_events(np.zeros(5), 0.5)
    with pytest.raises(ValueError, match="shape"):
        EventDetector(5).push(np.zeros((2, 4)), 0.5)
    with pytest.raises(ValueError, match="2-D"):
        label_points(np.zeros((2, 3, 4), bool))
    with pytest.raises(ValueError, match="chunk_size"):
        detect_events(np.zeros((3, 2)), 0.5, chunk_size=0)


def test_order_ties_broken_by_first_point():
    # Equal step_start and first_block: scipy's label order already agrees with the rule, so the
    # private reducers get members in an order that differs from it, to pin the rule itself.
    from jaxslip._events._bits import _interval_bits
    from jaxslip._events._clusters import _Clusters, _to_events

    # Members sorted by (row, block) as `reduce` requires; cluster 0 = (0, 4), (0, 7), (1, 7),
    # (2, 2..7), cluster 1 = (0, 2), labelled in the reverse of their start order.
    lo, hi = np.array([2, 4, 7, 7, 2]), np.array([2, 4, 7, 7, 7])
    row = np.array([0, 0, 0, 1, 2])
    members = _Clusters(
        moment=np.arange(1.0, 6.0),
        n_points=hi - lo + 1,
        start_row=row,
        start_step=row,
        start_col=lo,
        last_row=row,
        bits=_interval_bits(lo, hi, 1),
        member=np.zeros(5, np.int64),
    )
    merged = members.reduce(np.array([1, 0, 0, 0, 0]), 2)
    np.testing.assert_array_equal(merged.start_col, [4, 2])  # lowest block of the first row
    np.testing.assert_array_equal(merged.last_row, [2, 0])
    events, _, order = _to_events(merged, 10, False)
    np.testing.assert_array_equal(order, [1, 0])  # both start at step 0 in block 2
    np.testing.assert_array_equal(events.moment, [1.0, 14.0])
    np.testing.assert_array_equal(events.n_points, [1, 9])
    np.testing.assert_array_equal(events.duration, [1, 3])


def test_far_apart_step_offsets():
    # An event from a chunk at step 0 finishes together with events of a chunk at step 2**61:
    # the steps no longer fit the one-integer sort key, and the lexsort fallback takes over.
    detector = EventDetector(5)
    assert len(detector.push(grid(2, 5, [(0, 3), (1, 3)]), 0.5)) == 0
    events = detector.push(grid(3, 5, [(0, 1), (1, 4), (1, 0)]), 0.5, step_offset=2**61)
    np.testing.assert_array_equal(events.step_start, [0, 2**61, 2**61 + 1, 2**61 + 1])
    np.testing.assert_array_equal(events.first_block, [3, 1, 0, 4])
    np.testing.assert_array_equal(events.duration, [2, 1, 1, 1])


def test_connected_components_match_scipy():
    # The detector's graph labels (numpy hooking and pointer jumping) are SciPy's, label for
    # label: random graphs, and shuffled paths and stars (the slowest shapes for hooking).
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from jaxslip._events._clusters import _components

    rng = np.random.default_rng(11)
    for trial in range(90):
        n = int(rng.integers(1, 2000))
        shape = trial % 3
        if shape == 0:
            src, dst = rng.integers(0, n, size=(2, int(rng.integers(0, 2 * n))))
        elif shape == 1:
            order = rng.permutation(n)
            src, dst = order[:-1], order[1:]
        else:
            src, dst = np.full(n, rng.integers(0, n)), rng.permutation(n)
        labels, count = _components(n, src, dst)
        if src.size:
            graph = coo_matrix((np.ones(src.size), (src, dst)), shape=(n, n))
            expected_count, expected = connected_components(graph, directed=False)
        else:
            expected_count, expected = n, np.arange(n)
        assert count == expected_count and np.array_equal(labels, expected), trial
