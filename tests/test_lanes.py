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


def test_a_lane_runs_at_most_depth_chunks_ahead_and_stops_when_closed():
    started = {0: 0}
    lock = threading.Lock()

    def integrate(lane, chunk, carry):
        with lock:
            started[lane] += 1
        return chunk, carry

    lanes = Lanes(integrate, [0], list(range(100)), depth=2)
    time.sleep(0.3)
    # Two outputs queued and a third waiting to be queued: no further chunk was started.
    assert started[0] == 3
    assert lanes.next() == [0]
    lanes.close()
    assert started[0] <= 5


def test_an_error_in_a_lane_reaches_the_host_loop():
    def integrate(lane, chunk, carry):
        if lane == 1 and chunk == 2:
            raise FloatingPointError("lane 1 failed at chunk 2")
        return chunk, carry

    with pytest.raises(FloatingPointError, match="lane 1 failed at chunk 2"):
        with Lanes(integrate, [0, 0], list(range(5))) as lanes:
            for _ in range(5):
                lanes.next()
