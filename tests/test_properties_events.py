"""Property tests of the event detectors (hypothesis): arbitrary slip masks, chunk splits at
arbitrary places, periodic seams, 4- and 8-connectivity, the slip-summary path, and the
Carlson-Langer onset and stop streams.

The references are computed here, independently of jaxslip's code: `scipy.ndimage.label` for the
clusters of a mask (with the ring's seam joined by `scipy.sparse.csgraph.connected_components`
over the label pairs that touch across it, which is the library's convention: with periodic ends
block N - 1 neighbours block 0, for 8-connectivity also diagonally), a plain cumulative sum for
the slip summary, and for the Carlson-Langer reading a graph of slip segments whose components
(again `connected_components`) are the events. Moments are compared with rtol 1e-12: every
slipping displacement here is positive, so any summation order agrees to a few ulps per term.

Cost (ci profile, 2-core Zen 3): about 15 s for the whole file, NumPy only (no JAX program).
"""

import numpy as np
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from jaxslip._events import (
    CarlsonLangerDetector,
    EnsembleEventDetector,
    EventDetector,
    Events,
    detect_events,
    label_points,
    split_by_member,
)

THRESHOLD = 0.3
FIELDS = ("step_start", "first_block", "duration", "last_block", "n_blocks", "n_points")


# ---------------------------------------------------------------- independent references


def components(n_nodes, pairs):
    """Connected components of `n_nodes` nodes linked by `pairs` (scipy's csgraph)."""
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), (n_nodes, n_nodes))
    return connected_components(graph, directed=False)[1]


def reference_labels(mask, connectivity, periodic):
    """Cluster labels of a mask (0: not slipping): ndimage.label, the seam joined on a ring."""
    structure = ndimage.generate_binary_structure(2, 1 if connectivity == 4 else 2)
    labels, n = ndimage.label(mask, structure)
    if not periodic or n == 0:
        return labels
    across = [(labels[:, -1], labels[:, 0])]
    if connectivity == 8:
        across += [(labels[:-1, -1], labels[1:, 0]), (labels[1:, -1], labels[:-1, 0])]
    pairs = [(a, b) for left, right in across for a, b in zip(left, right) if a and b]
    root = components(n + 1, pairs)
    _, merged = np.unique(root[1:], return_inverse=True)
    return np.where(labels > 0, np.r_[0, merged + 1][labels], 0)


def arc(blocks, n_blocks, periodic):
    """(first, last) block of a set of blocks: min and max, or on a ring the arc that leaves out
    the largest circular gap (every block: 0, N - 1)."""
    blocks = sorted(set(int(b) for b in blocks))
    if not periodic:
        return blocks[0], blocks[-1]
    if len(blocks) == n_blocks:
        return 0, n_blocks - 1
    gaps = [((blocks[(k + 1) % len(blocks)] - b - 1) % n_blocks, k) for k, b in enumerate(blocks)]
    _, k = max(gaps)  # a connected cluster covers one arc: its largest gap is unique
    return blocks[(k + 1) % len(blocks)], blocks[k]


def reference_rows(dx, labels, periodic):
    """One tuple per cluster, (step_start, first, duration, last, n_blocks, n_points, lowest
    block of the first row, moment), in the library's documented order (step_start, first
    block, lowest block of the first row)."""
    rows = []
    for label in range(1, labels.max() + 1):
        r, c = np.nonzero(labels == label)
        first, last = arc(c, labels.shape[1], periodic)
        start = r.min()
        rows.append(
            (
                int(start),
                first,
                int(r.max() - start + 1),
                last,
                len(set(c.tolist())),
                len(r),
                int(c[r == start].min()),
                float(dx[r, c].sum()),
            )
        )
    return sorted(rows, key=lambda row: (row[0], row[1], row[6]))


def columns(events):
    return np.stack([getattr(events, name) for name in FIELDS], axis=1).reshape(-1, len(FIELDS))


def assert_events(events, rows, *, ordered=True):
    """`events` are the reference's `rows` as a multiset and, with `ordered`, in the documented
    order (step_start, then first block; the lowest block of the first row, which breaks the
    remaining ties, is not a field of `Events`, and in the Carlson-Langer reading two events can
    share it, a cell where one segment stops and the next starts)."""
    assert len(events) == len(rows)
    got = sorted((*map(int, c), float(m)) for c, m in zip(columns(events), events.moment))
    want = sorted((*row[:6], row[7]) for row in rows)
    np.testing.assert_array_equal(
        np.array([g[:6] for g in got]).reshape(-1, 6),
        np.array([w[:6] for w in want]).reshape(-1, 6),
    )
    np.testing.assert_allclose([g[6] for g in got], [w[6] for w in want], rtol=1e-12, atol=0)
    if ordered:
        keys = np.stack([events.step_start, events.first_block], axis=1).reshape(-1, 2)
        np.testing.assert_array_equal(keys, np.array([row[:2] for row in rows]).reshape(-1, 2))


def slip_summary(dx, threshold):
    """NumPy reference of `_integration.slip_summary` for one chunk (B, T, N): bit b of word j
    is block 64 j + b; the sum of dx along each run so far, restarted at the chunk's first row."""
    mask = dx > threshold
    n_members, n_rows, n_blocks = mask.shape
    words = np.zeros((n_members, n_rows, -(-n_blocks // 64)), np.uint64)
    for block in range(n_blocks):
        words[:, :, block // 64] |= mask[:, :, block].astype(np.uint64) << np.uint64(block % 64)
    sums = np.zeros(dx.shape)
    for row in range(n_rows):
        before = sums[:, row - 1] if row else 0.0
        sums[:, row] = np.where(mask[:, row], before + dx[:, row], 0.0)
    return words, sums


# ---------------------------------------------------------------- strategies


@st.composite
def lattices(draw, max_rows=24, max_blocks=70):
    """(dx, connectivity, periodic): an arbitrary slip mask (sometimes wider than one 64-bit
    word), displacements above THRESHOLD where it slips and at or below it elsewhere (negative
    ones too: a block may move back), a connectivity and the ends."""
    n_blocks = draw(st.one_of(st.integers(1, 12), st.integers(60, max_blocks)))
    n_rows = draw(st.integers(1, max_rows))
    density = draw(st.sampled_from([0.1, 0.3, 0.5, 0.8, 1.0]))
    mask = draw(
        hnp.arrays(bool, (n_rows, n_blocks), elements=st.booleans())
        if density == 0.5
        else st.just(
            np.random.default_rng(draw(st.integers(0, 2**32 - 1))).random((n_rows, n_blocks))
            < density
        )
    )
    size = draw(hnp.arrays(np.float64, mask.shape, elements=st.floats(0.01, 2.0)))
    dx = np.where(mask, THRESHOLD + size, THRESHOLD - size)
    return dx, draw(st.sampled_from([4, 8])), draw(st.booleans())


def splits(n_rows):
    """Chunk boundaries: sorted rows in 0..n_rows, repeats allowed (empty pushes)."""
    return st.lists(st.integers(0, n_rows), max_size=6).map(sorted)


def chunks(n_rows, cuts):
    bounds = [0, *cuts, n_rows]
    return list(zip(bounds[:-1], bounds[1:]))


# ---------------------------------------------------------------- lattice reading


@settings(max_examples=examples(150))  # ~4 ms each
@given(lattices(), st.data())
def test_streamed_equals_whole_equals_ndimage(lattice, data):
    dx, connectivity, periodic = lattice
    n_rows, n_blocks = dx.shape
    rows = reference_rows(dx, reference_labels(dx > THRESHOLD, connectivity, periodic), periodic)
    whole = detect_events(dx, THRESHOLD, connectivity=connectivity, periodic=periodic)
    assert_events(whole, rows)  # in the documented order

    detector = EventDetector(n_blocks, connectivity=connectivity, periodic=periodic)
    parts = []
    for a, b in chunks(n_rows, data.draw(splits(n_rows), label="cuts")):
        part = detector.push(dx[a:b], THRESHOLD)
        assert np.all(np.diff(part.step_start) >= 0)  # each push is sorted
        parts.append(part)
    parts.append(detector.finish())
    assert detector.n_open == 0
    streamed = Events.concatenate(parts)
    assert_events(streamed, rows, ordered=False)
    # The moments add up to every slipping displacement, whatever the clusters.
    np.testing.assert_allclose(streamed.moment.sum(), dx[dx > THRESHOLD].sum(), rtol=1e-12)
    assert streamed.n_points.sum() == np.count_nonzero(dx > THRESHOLD)


@settings(max_examples=examples(100))  # ~3 ms each
@given(lattices())
def test_label_points_is_the_partition_of_ndimage(lattice):
    dx, connectivity, periodic = lattice
    mask = dx > THRESHOLD
    labels, n = label_points(mask, connectivity=connectivity, periodic=periodic)
    reference = reference_labels(mask, connectivity, periodic)
    np.testing.assert_array_equal(labels > 0, mask)
    # The same partition: label pairs over the slipping points are a bijection.
    pairs = np.unique(np.stack([labels[mask], reference[mask]]), axis=1)
    assert n == reference.max() == pairs.shape[1] == len(np.unique(pairs[0]))
    # Labels in the order of the events: per-label sums of dx are the reference's moments.
    rows = reference_rows(dx, reference, periodic)
    sums = np.bincount(labels.ravel(), weights=dx.ravel(), minlength=n + 1)[1:]
    np.testing.assert_allclose(sums, [row[7] for row in rows], rtol=1e-12)


@st.composite
def ensembles(draw):
    """(dx (B, T, N), thresholds (B,), connectivity, periodic) for a few members."""
    n_members = draw(st.integers(1, 3))
    n_blocks = draw(st.one_of(st.integers(1, 9), st.integers(63, 66)))
    n_rows = draw(st.integers(1, 20))
    dx = draw(hnp.arrays(np.float64, (n_members, n_rows, n_blocks), elements=st.floats(-0.5, 1.5)))
    thresholds = draw(hnp.arrays(np.float64, n_members, elements=st.floats(0.0, 1.0)))
    # A point slips strictly above its threshold; keep slipping displacements positive.
    return dx, thresholds, draw(st.sampled_from([4, 8])), draw(st.booleans())


@settings(max_examples=examples(100))  # ~5 ms each
@given(ensembles(), st.data())
def test_ensemble_push_and_slip_summary_equal_each_member_alone(ensemble, data):
    # Members streamed together, once from their displacements and once from their slip
    # summary (the path of a simulated run), in chunks cut anywhere: each member's events are
    # the ndimage reference of its own lattice (no event crosses from one member to the next).
    dx, thresholds, connectivity, periodic = ensemble
    n_members, n_rows, n_blocks = dx.shape
    cuts = chunks(n_rows, data.draw(splits(n_rows), label="cuts"))
    found = {"push": [], "summary": []}
    by_dx = EnsembleEventDetector(n_members, n_blocks, connectivity=connectivity, periodic=periodic)
    by_summary = EnsembleEventDetector(
        n_members, n_blocks, connectivity=connectivity, periodic=periodic
    )
    for a, b in cuts:
        found["push"].append(by_dx.push(dx[:, a:b], thresholds))
        words, sums = slip_summary(dx[:, a:b], thresholds[:, None, None])
        found["summary"].append(by_summary.push_summary(words, sums))
    found["push"].append(by_dx.finish())
    found["summary"].append(by_summary.finish())
    for path, parts in found.items():
        events = Events.concatenate([e for e, _ in parts])
        member = np.concatenate([m for _, m in parts]).astype(np.int64)
        order = np.argsort(member, kind="stable")
        for b, mine in enumerate(split_by_member(events.select(order), member[order], n_members)):
            mask = dx[b] > thresholds[b]
            rows = reference_rows(dx[b], reference_labels(mask, connectivity, periodic), periodic)
            assert_events(mine, rows, ordered=False)


# ---------------------------------------------------------------- Carlson-Langer reading


@st.composite
def transition_streams(draw):
    """A valid stream of one chain's transitions, as the stepping records them: instants in
    order, each in a row (rows never go back; several instants may share a row), its onsets
    (of stuck blocks, each with whether its left and right neighbours slip: arbitrary flags,
    the detector links only to a neighbour whose segment is open) before its stops (of blocks
    that slipped before the instant). A stuck block does not move; a slipping one moves by its
    slip, drawn here. The stream ends with every block stuck, as a run does."""
    n_blocks = draw(st.integers(1, 9))
    periodic = draw(st.booleans())
    n_instants = draw(st.integers(1, 30))
    u = np.zeros(n_blocks)
    slipping = np.zeros(n_blocks, bool)
    row, stream = 0, []
    for instant in range(n_instants + 1):
        row += draw(st.sampled_from([0, 0, 1, 2]))
        last = instant == n_instants
        starts = [] if last else draw(st.lists(st.integers(0, n_blocks - 1), unique=True))
        starts = [j for j in starts if not slipping[j]]
        moving = [j for j in range(n_blocks) if slipping[j]]
        stops = moving if last else [j for j in moving if draw(st.booleans())]
        for j in starts:
            left, right = draw(st.booleans()), draw(st.booleans())
            stream.append((row, j, u[j], True, left, right))
        for j in stops:
            u[j] += draw(st.floats(0.001, 3.0))
            stream.append((row, j, u[j], False, False, False))
        slipping[starts] = True
        slipping[stops] = False
    return n_blocks, periodic, stream


def carlson_langer_reference(n_blocks, periodic, stream):
    """Rows as `reference_rows` gives them, from a graph of slip segments: a segment per onset;
    an onset links its segment to each neighbour's open segment whose flag is set; the events
    are the graph's connected components. n_points: the rows each segment touches, a row shared
    with the block's previous segment (it stopped in the row this one starts) counted once when
    the two are connected at this onset, by the edges made so far: the documented rule of
    `_events/_carlson_langer.py` and of the numba reference (two segments that share a row and
    are joined only by a later onset count that row twice)."""
    segments, edges, open_segment = [], [], [-1] * n_blocks
    last_stop = [(-1, -1)] * n_blocks  # (row, segment) of each block's last stop
    for row, j, u, onset, left, right in stream:
        if onset:
            index = len(segments)
            segments.append({"block": j, "row0": row, "u0": u, "shared": 0})
            sides = ((j - 1) % n_blocks, (j + 1) % n_blocks) if periodic else (j - 1, j + 1)
            for side, flag in zip(sides, (left, right)):
                if flag and 0 <= side < n_blocks and open_segment[side] >= 0:
                    edges.append((index, open_segment[side]))
            stopped_row, previous = last_stop[j]
            if stopped_row == row:
                label = components(len(segments), edges)
                segments[index]["shared"] = int(label[previous] == label[index])
            open_segment[j] = index
        else:
            segment = segments[open_segment[j]]
            segment["row1"], segment["slip"] = row, u - segment["u0"]
            last_stop[j] = (row, open_segment[j])
            open_segment[j] = -1
    if not segments:
        return []
    label = components(len(segments), edges)
    rows = []
    for event in range(label.max() + 1):
        mine = [s for s, lab in zip(segments, label) if lab == event]
        start = min(s["row0"] for s in mine)
        blocks = [s["block"] for s in mine]
        first, last = arc(blocks, n_blocks, periodic)
        rows.append(
            (
                start,
                first,
                max(s["row1"] for s in mine) - start + 1,
                last,
                len(set(blocks)),
                sum(s["row1"] - s["row0"] + 1 - s["shared"] for s in mine),
                min(s["block"] for s in mine if s["row0"] == start),
                sum(s["slip"] for s in mine),
            )
        )
    return sorted(rows, key=lambda row: (row[0], row[1], row[6]))


def push_stream(detector, stream, cuts, member=0, n_members=1):
    """Push `stream` (one member's) in chunks cut at `cuts` (indices into the stream); rows of
    each chunk are given relative to its first row and `row_offset`."""
    parts = []
    for a, b in chunks(len(stream), cuts):
        piece = stream[a:b]
        offset = piece[0][0] if piece else 0
        arrays = [
            np.zeros((n_members, max(len(piece), 1)), dtype)
            for dtype in (np.int64, np.int64, np.float64, bool, bool, bool)
        ]
        for k, transition in enumerate(piece):
            for array, value in zip(arrays, transition):
                array[member, k] = value
        arrays[0][member, : len(piece)] -= offset
        count = np.zeros(n_members, np.int64)
        count[member] = len(piece)
        parts.append(detector.push_transitions(*arrays, count, row_offset=offset))
    parts.append(detector.finish())
    assert detector.n_open == 0
    return Events.concatenate([e for e, _ in parts]), np.concatenate([m for _, m in parts])


@settings(max_examples=examples(150))  # ~2 ms each
@given(transition_streams(), st.data())
def test_carlson_langer_streams_are_the_segment_graph(chain, data):
    n_blocks, periodic, stream = chain
    rows = carlson_langer_reference(n_blocks, periodic, stream)
    whole, _ = push_stream(CarlsonLangerDetector(1, n_blocks, periodic=periodic), stream, [])
    assert_events(whole, rows)  # one push: in the documented order
    cuts = data.draw(splits(len(stream)), label="cuts")
    streamed, member = push_stream(
        CarlsonLangerDetector(1, n_blocks, periodic=periodic), stream, cuts
    )
    assert_events(streamed, rows, ordered=False)
    assert np.all(member == 0)
    # The moments add up to the blocks' total displacement (stuck blocks do not move).
    total = sum(u for _, _, u, onset, _, _ in stream if not onset) - sum(
        u for _, _, u, onset, _, _ in stream if onset
    )
    np.testing.assert_allclose(streamed.moment.sum(), total, rtol=1e-12, atol=1e-12)


@settings(max_examples=examples(50))  # ~3 ms each
@given(transition_streams(), st.integers(2, 3), st.data())
def test_carlson_langer_members_never_share_an_event(chain, n_members, data):
    # One member's stream inside an ensemble of quiet members: the same events, all its own.
    n_blocks, periodic, stream = chain
    member = data.draw(st.integers(0, n_members - 1), label="member")
    rows = carlson_langer_reference(n_blocks, periodic, stream)
    detector = CarlsonLangerDetector(n_members, n_blocks, periodic=periodic)
    events, members = push_stream(
        detector, stream, data.draw(splits(len(stream)), label="cuts"), member, n_members
    )
    assert_events(events, rows, ordered=False)
    assert np.all(members == member)
