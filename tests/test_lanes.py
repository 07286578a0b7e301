"""The lanes of `_integration/_lanes.py`: per-device threads that integrate ahead of the host
loop."""

import threading
import time

import pytest

from jaxslip._integration import Lanes


def test_lanes_deliver_every_chunk_in_order_with_their_own_carry():
    calls = []

    def integrate(lane, chunk, carry):
        time.sleep(0.002 * (lane + 1))  # lanes at different speeds
        calls.append((lane, chunk))
        return (lane, chunk, carry), carry + 1

    with Lanes(integrate, [100, 200], list(range(6))) as lanes:
        got = [lanes.next() for _ in range(6)]
    assert got == [[(0, k, 100 + k), (1, k, 200 + k)] for k in range(6)]
    assert sorted(calls) == [(lane, k) for lane in (0, 1) for k in range(6)]


def wait_until(condition, what, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.001)


def test_a_lane_runs_at_most_depth_chunks_ahead_and_stops_when_closed():
    # The invariant, checked at every chunk a lane starts: at most `depth` outputs queued plus
    # the one it is integrating, beyond the chunks the host took (+1: the host counts a chunk
    # just after taking it, when the lane may already have started the next).
    depth, started, taken, ahead = 2, [0], [0], []
    lock = threading.Lock()

    def integrate(lane, chunk, carry):
        with lock:
            started[0] += 1
            ahead.append(started[0] - taken[0])
        return chunk, carry

    with Lanes(integrate, [0], list(range(100)), depth=depth) as lanes:
        # Left alone, the lane fills its queue and blocks with one more chunk done ...
        wait_until(
            lambda: lanes._lanes[0].outputs.full() and started[0] == depth + 1,
            "the lane to fill its queue",
        )
        for expected in range(40):
            assert lanes.next() == [expected]
            with lock:
                taken[0] += 1
    assert max(ahead) <= depth + 2, ahead
    # ... and once closed, the lane stops: its thread ends, far short of the 100 chunks.
    assert not any(lane.is_alive() for lane in lanes._lanes)
    assert started[0] <= 40 + depth + 2
    assert all(lane.daemon for lane in lanes._lanes)  # a lane left open never blocks exit


def test_an_error_in_a_lane_reaches_the_host_loop():
    def integrate(lane, chunk, carry):
        if lane == 1 and chunk == 2:
            raise FloatingPointError("lane 1 failed at chunk 2")
        return chunk, carry

    with pytest.raises(FloatingPointError, match="lane 1 failed at chunk 2"):
        with Lanes(integrate, [0, 0], list(range(5))) as lanes:
            for _ in range(5):
                lanes.next()
