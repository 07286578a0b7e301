"""The Carlson-Langer reading of events (`EventOptions(reading="carlson-langer")`, docs/models.md item
3): the detector on hand-made transitions, the same events as the numba reference's `events_cl`
(1989 law), the same events as the lattice reading of the same trajectory for nu -> 0 (1991 law),
the moment budget in both readings, a transitions buffer that overflows, a resumed checkpoint, the
option refused where it does not apply, and the command-line flag through a results file."""

import dataclasses
import json
import re
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest
from carlson_langer_exact import reference
from conftest import one_error_line, resumed_after_kill

import jaxslip
import jaxslip._simulation._carlson_langer_run as cl_run
from jaxslip._cli import main
from jaxslip._events import CarlsonLangerDetector
from jaxslip._integration import LEFT_SLIPS, ONSET, RIGHT_SLIPS, STOP, Transitions
from jaxslip._integration._stick_slip._transitions import record
from jaxslip._io._models import carlson_langer_plan
from jaxslip._simulation import execute_plan
from jaxslip._simulation._carlson_langer_readings import lattice_reading

SIGMA = 0.01
LAW_1989 = jaxslip.CarlsonLangerParams(l=10.0, alpha=2.5, nu=0.01, law=jaxslip.Law1989())
LAW_1991 = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=SIGMA, nu=0.0)


def _plan(
    n_blocks,
    params,
    *,
    seed=0,
    realizations=1,
    rows=256,
    reading="carlson-langer",
    boundary=None,
    **length,
):
    chain = jaxslip.Chain(
        n_blocks=n_blocks,
        initial=jaxslip.RandomOffsets(0.002),
        boundary=jaxslip.Free() if boundary is None else boundary,
    )
    return jaxslip.make_plan(
        params,
        chain,
        seed=seed,
        realizations=realizations,
        integrator=jaxslip.Integrator(dt=0.02, chunk_samples=rows),
        events=jaxslip.EventOptions(reading=reading),
        **length,
    )


def _cells(events, start=None):
    """Events as sorted (start, duration, first, last, points, moment) tuples."""
    start = (
        getattr(events, "step_start", getattr(events, "start_step", None))
        if start is None
        else start
    )
    rows = zip(
        start,
        events.duration,
        events.first_block,
        events.last_block,
        events.n_points,
        events.moment,
    )
    return sorted(tuple(int(x) for x in row[:5]) + (float(row[5]),) for row in rows)


def _same(ours, theirs, compared, rtol):
    assert len(ours) >= compared and len(theirs) >= compared
    for a, b in zip(ours[:compared], theirs[:compared]):
        assert a[:5] == b[:5], (a, b)
        assert abs(a[5] / b[5] - 1) < rtol, (a, b)


# ---------------------------------------------------------------------------------------------
# The detector alone


def _push(detector, transitions, row_offset=0):
    """Push (row, block, u, kind) tuples of one member (member 0 of a one-member detector),
    `kind` as the stepping records it."""
    row, block, u, kind = (np.array([[t[i] for t in transitions]]) for i in range(4))
    return detector.push_transitions(
        row,
        block,
        u.astype(float),
        (kind & ONSET) != 0,
        (kind & LEFT_SLIPS) != 0,
        (kind & RIGHT_SLIPS) != 0,
        np.array([len(transitions)]),
        row_offset=row_offset,
    )


def test_detector_links_merges_and_counts_points():
    # Blocks 5 and 8 start alone (two events); 6 starts beside 5 (joins it); 7 starts between 6
    # and 8 (merges the two); 5 stops in row 4 and restarts in row 4 beside 6 (the same event:
    # its row 4 counted once); block 20 is an event of its own. Across two pushes (a chunk
    # boundary at row 5).
    detector = CarlsonLangerDetector(1, 30)
    first = [
        (0, 5, 0.0, ONSET),
        (0, 8, 1.0, ONSET),
        (1, 6, 2.0, ONSET | LEFT_SLIPS),
        (2, 7, 3.0, ONSET | LEFT_SLIPS | RIGHT_SLIPS),
        (3, 20, 7.0, ONSET),
        (4, 5, 0.5, STOP),
        (4, 5, 0.5, ONSET | RIGHT_SLIPS),
    ]
    events, member = _push(detector, first)
    assert len(events) == 0 and detector.n_open == 2
    second = [
        (0, 20, 7.25, STOP),
        (1, 8, 1.5, STOP),
        (2, 5, 0.75, STOP),
        (2, 6, 2.5, STOP),
        (3, 7, 3.25, STOP),
    ]
    events, member = _push(detector, second, row_offset=5)
    assert detector.n_open == 0 and np.all(member == 0)
    # points: block 5 rows 0-4 and 4-7 (row 4 once), 6 rows 1-7, 7 rows 2-8, 8 rows 0-6
    assert _cells(events) == [
        (0, 9, 5, 8, 5 + 3 + 7 + 7 + 7, 0.5 + 0.25 + 0.5 + 0.25 + 0.5),
        (3, 3, 20, 20, 3, 0.25),
    ]
    assert list(events.n_blocks) == [4, 1]
    assert detector.finish()[0].moment.size == 0


def test_detector_refuses_an_overflowed_buffer_and_a_stop_without_onset():
    detector = CarlsonLangerDetector(1, 4)
    with pytest.raises(ValueError, match="overflowed"):
        flags = np.ones((1, 2), bool)
        detector.push_transitions(
            np.zeros((1, 2)),
            np.zeros((1, 2), int),
            np.zeros((1, 2)),
            flags,
            flags,
            flags,
            np.array([3]),
        )
    with pytest.raises(RuntimeError, match="without its onset"):
        _push(detector, [(0, 1, 0.0, STOP)])


def test_periodic_neighbours_and_arc():
    # On a ring of 6 blocks, block 5 starts beside the slipping block 0: one event on the arc
    # {5, 0}, reported first 5, last 0 (as the lattice reading reports a wrapping arc).
    detector = CarlsonLangerDetector(1, 6, periodic=True)
    events, _ = _push(
        detector,
        [
            (0, 0, 0.0, ONSET),
            (0, 5, 0.0, ONSET | RIGHT_SLIPS),
            (1, 0, 1.0, STOP),
            (1, 5, 1.0, STOP),
        ],
    )
    assert (int(events.first_block[0]), int(events.last_block[0]), len(events)) == (5, 0, 1)


# ---------------------------------------------------------------------------------------------
# The stepping's record of one stage


def _stage(modes, u):
    return SimpleNamespace(
        state=SimpleNamespace(mode=jnp.asarray(modes, jnp.int32), u=jnp.asarray(u, float))
    )


@pytest.mark.parametrize("periodic", [False, True])
def test_record_of_a_stage(periodic):
    # Chain 0: block 0 stops while block 1 starts beside it (its left neighbour counts as
    # slipping: it slipped up to this instant), block 4 starts beside the slipping block 3 (and,
    # on a ring, beside block 0); block 3 reverses (neither). Chain 1 is not collecting. The
    # stage's onsets come first, then its stops; a buffer of 3 keeps 3 of the 4 of two stages.
    before = _stage([[1, 0, 0, 1, 0], [0, 0, 0, 0, 0]], [[10, 11, 12, 13, 14], [0] * 5])
    after = _stage([[0, 1, 0, -1, 1], [1, 1, 0, 0, 0]], [[20, 21, 22, 23, 24], [0] * 5])
    empty = Transitions.empty(2, 3)
    row, collecting = jnp.asarray([7, 7]), jnp.asarray([True, False])
    out = record(empty, before, after, row, collecting, periodic)
    right = RIGHT_SLIPS if periodic else 0
    assert out.count.tolist() == [3, 0]
    assert out.block[0].tolist() == [1, 4, 0] and out.row[0].tolist() == [7, 7, 7]
    assert out.kind[0].tolist() == [ONSET | LEFT_SLIPS, ONSET | LEFT_SLIPS | right, STOP]
    assert out.u[0].tolist() == [11.0, 14.0, 20.0]  # the onset's U before, the stop's after
    again = record(out, before, after, row, collecting, periodic)
    assert again.count.tolist() == [6, 0] and again.block[0].tolist() == [1, 4, 0]


# ---------------------------------------------------------------------------------------------
# Runs


@pytest.fixture(scope="module")
def run_1989():
    """The 1989 law on the initial state of `test_same_events_as_the_reference`, Carlson-Langer
    reading, with the numba reference's run beside it."""
    plan = _plan(40, LAW_1989, seed=3, cycles=5.0, burn_cycles=0)
    run = execute_plan(plan)
    ref = reference().simulate(
        40,
        10.0,
        2.5,
        sigma=SIGMA,
        law="1989",
        nu=0.01,
        dt=0.02,
        u_init=plan.initial_offsets[0],
        burn_travel=0.0,
        collect_travel=5.0,
        max_events=10**6,
    )
    return run, ref


def _time_rows(plate):
    # jaxslip counts lattice rows from the first collected one, the reference rows of time:
    # compare start rows from the plate at each event's start (nu dt = 2e-4 per row)
    return np.rint(plate / (0.01 * 0.02)).astype(np.int64)


def test_same_events_as_the_reference_1989(run_1989):
    # Event for event (start, duration, blocks, points, moment to rounding) the reference's
    # Carlson-Langer reading, until chaos has amplified the rounding (after 215 events here);
    # the two readings differ within these events, so the lattice one would fail this test.
    run, ref = run_1989
    ours = _cells(run.events, _time_rows(run.diagnostics["event_plate"]))
    _same(ours, _cells(ref.events_cl), 150, 1e-11)
    assert _cells(ref.events)[:150] != _cells(ref.events_cl)[:150]
    assert sum(e[3] > e[2] for e in ours[:150]) >= 4  # events of several blocks too


def test_readings_of_one_trajectory_1989(run_1989):
    # The lattice reading kept beside the Carlson-Langer one is of the same trajectory: it is
    # the reference's lattice reading event for event; the readings differ, by a few events.
    run, ref = run_1989
    lattice, member = lattice_reading(run.diagnostics)
    start = _time_rows(run.diagnostics["lattice_event_plate"])
    _same(_cells(lattice, start), _cells(ref.events), 150, 1e-11)
    n_lat, n_cl = len(lattice), len(run.events)
    assert _cells(lattice) != _cells(run.events) and abs(n_lat - n_cl) < 0.05 * n_lat
    assert np.all(member == 0)


def test_1991_readings_agree_event_for_event():
    # nu -> 0: a stuck block starts only through a slipping neighbour (or the loading, which
    # starts an episode), so the two readings of one trajectory are the same events.
    run = execute_plan(_plan(64, LAW_1991, seed=5, realizations=2, cycles=3.0, burn_cycles=1.0))
    lattice, member = lattice_reading(run.diagnostics)
    assert len(run.events) > 500
    for b in (0, 1):
        ours, theirs = run.events.select(run.member == b), lattice.select(member == b)
        assert len(ours) == len(theirs)
        for name in ("step_start", "duration", "first_block", "last_block", "n_blocks", "n_points"):
            np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name), name)
        np.testing.assert_allclose(ours.moment, theirs.moment, rtol=1e-12, atol=0)
    assert np.sum(run.events.n_blocks > 1) > 50


@pytest.fixture(scope="module")
def small_1989():
    """A short 1989-law run of two members in chunks of 64 rows (events across chunks)."""
    return execute_plan(
        _plan(24, LAW_1989, seed=2, realizations=2, rows=64, cycles=6.0, burn_cycles=1.0)
    )


@pytest.mark.parametrize("boundary", ["free", "periodic"])
def test_moment_budget_in_both_readings(boundary, small_1989):
    # Collection starts and ends with every block stuck, so each reading's moments add up to
    # the blocks' travel, member by member (1989 law: backward slips included).
    run = (
        small_1989
        if boundary == "free"
        else execute_plan(
            _plan(
                24,
                LAW_1989,
                seed=2,
                realizations=2,
                rows=64,
                cycles=6.0,
                burn_cycles=1.0,
                boundary=jaxslip.Periodic(),
            )
        )
    )
    lattice, member = lattice_reading(run.diagnostics)
    travel = run.diagnostics["block_travel"].sum(axis=1)
    for b in (0, 1):
        assert travel[b] > 100
        for moments in (run.events.moment[run.member == b], lattice.moment[member == b]):
            assert abs(moments.sum() / travel[b] - 1) < 1e-10
    assert len(run.events) > 500 and np.all(run.diagnostics["final_mode"] == 0)


def test_overflowing_buffer_runs_the_chunk_again(small_1989, monkeypatch):
    # A buffer of 64 transitions per member overflows in busy chunks: each such chunk runs again
    # with a larger one, and the events are the same as with the large buffer from the start.
    sizes = []

    def tiny(rows, n_blocks, needed=0):
        sizes.append(needed)
        return 1 << max(needed - 1, 63).bit_length()

    monkeypatch.setattr(cl_run, "transition_capacity", tiny)
    run = execute_plan(
        _plan(24, LAW_1989, seed=2, realizations=2, rows=64, cycles=6.0, burn_cycles=1.0)
    )
    assert max(sizes) > 64  # it did overflow
    for name in ("moment", "step_start", "duration", "first_block", "n_points"):
        np.testing.assert_array_equal(getattr(run.events, name), getattr(small_1989.events, name))


def test_resumed_checkpoint_gives_the_same_events(small_1989, tmp_path, monkeypatch):
    # Killed after the 5th checkpoint (open events and segments inside it), the same call again
    # resumes and gives the uninterrupted run's events bit for bit.
    path = tmp_path / "run.ckpt"
    plan = _plan(24, LAW_1989, seed=2, realizations=2, rows=64, cycles=6.0, burn_cycles=1.0)
    run = resumed_after_kill(plan, path, 5, monkeypatch)
    assert not path.exists()
    for name in ("moment", "step_start", "duration", "first_block", "last_block", "n_points"):
        np.testing.assert_array_equal(getattr(run.events, name), getattr(small_1989.events, name))
    np.testing.assert_array_equal(
        run.diagnostics["lattice_moment"], small_1989.diagnostics["lattice_moment"]
    )


# ---------------------------------------------------------------------------------------------
# Options, command line, results files


def test_option_refused_where_it_does_not_apply():
    with pytest.raises(ValueError, match=r"Carlson-Langer chain only \(--model carlson-langer\)"):
        jaxslip.make_plan(
            jaxslip.Params(),
            jaxslip.Chain(8),
            steps=100,
            events=jaxslip.EventOptions(reading="carlson-langer"),
        )
    with pytest.raises(ValueError, match="reading='clusters' must be one of 'lattice', "):
        jaxslip.EventOptions(reading="clusters")
    with pytest.raises(ValueError, match="connectivity=8 applies to the lattice reading"):
        jaxslip.EventOptions(reading="carlson-langer", connectivity=8)
    assert jaxslip.EventOptions().reading == "lattice"


TINY = [
    "run",
    "--model",
    "carlson-langer",
    "--law",
    "1989",
    "--nu",
    "0.01",
    "--l",
    "10",
    "--alpha",
    "2.5",
    "--N",
    "12",
    "--cycles",
    "1",
    "--burn-cycles",
    "0.5",
    "--realizations",
    "2",
    "--quiet",
]


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["run", "--event-reading", "carlson-langer"],
            "--event-reading belong.* to the Carlson-Langer chain; add --model carlson-langer",
        ),
        (TINY + ["--event-reading", "clusters"], "invalid choice: 'clusters'"),
        (
            TINY + ["--event-reading", "carlson-langer", "--connectivity", "8"],
            "connectivity=8 applies to the lattice reading",
        ),
    ],
)
def test_bad_flags_are_refused(argv, message, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "x.npz")]) == 2
    line = one_error_line(capsys)
    assert re.search(message, line), line
    assert not (tmp_path / "x.npz").exists()


def test_flag_round_trips_through_the_results_file(tmp_path, capsys):
    out = tmp_path / "cl.npz"
    assert main([*TINY, "--event-reading", "carlson-langer", "--seed", "4", "--out", str(out)]) == 0
    capsys.readouterr()
    with np.load(out) as data:
        assert json.loads(str(data["meta"]))["event_reading"] == "carlson-langer"
    saved = jaxslip.load_run(out)
    assert saved.plan().event_options == jaxslip.EventOptions(reading="carlson-langer")
    again = jaxslip.replay(out)
    np.testing.assert_array_equal(again.events.moment, saved.events.moment)
    np.testing.assert_array_equal(again.member, saved.member)
    lattice, _ = lattice_reading(saved.diagnostics)  # kept in the file too
    np.testing.assert_array_equal(lattice.moment, lattice_reading(again.diagnostics)[0].moment)
    travel = saved.diagnostics["block_travel"].sum()
    assert abs(saved.events.moment.sum() / travel - 1) < 1e-10
    # a file without the key (written before the option) holds the lattice reading
    meta = dict(saved.meta)
    meta.pop("event_reading")
    assert carlson_langer_plan(meta, saved.initial_offsets).event_options.reading == "lattice"
    lattice_file = tmp_path / "lattice.npz"
    assert main([*TINY, "--seed", "4", "--out", str(lattice_file)]) == 0
    assert jaxslip.load_run(lattice_file).meta["event_reading"] == "lattice"


def test_scan_in_the_carlson_langer_reading(capsys, tmp_path):
    # A scan point is one batched simulate: in the Carlson-Langer reading, its events are those
    # of the batched run in that reading, and the scan's settings record the reading.
    chain = jaxslip.Chain(n_blocks=12, initial=jaxslip.RandomOffsets(0.002))
    length = {"cycles": 1.0, "burn_cycles": 0.5, "seed": 2, "realizations": 2}
    events = jaxslip.EventOptions(reading="carlson-langer")
    ds = jaxslip.scan({"alpha": [2.5, 3.0]}, params=LAW_1989, chain=chain, events=events, **length)
    batch = jaxslip.simulate(
        dataclasses.replace(LAW_1989, alpha=np.array([2.5, 3.0])), chain, events=events, **length
    )
    lattice, _ = lattice_reading(batch.diagnostics)
    assert len(batch.events) != len(lattice)  # the readings differ on this run
    for p, alpha in enumerate((2.5, 3.0)):
        assert int(ds.n_events.sel(alpha=alpha)) == int(np.sum(batch.param_index == p))
    assert json.loads(ds.attrs["settings"])["event_reading"] == "carlson-langer"
    assert (
        main(
            [
                "scan",
                "--k",
                "250,300",
                "--event-reading",
                "carlson-langer",
                "--out",
                str(tmp_path / "x.nc"),
            ]
        )
        == 2
    )
    assert "Carlson-Langer chain only" in one_error_line(capsys)
