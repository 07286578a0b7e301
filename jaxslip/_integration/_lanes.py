"""Lanes: one thread per device, each integrating its share of a batch ahead of the host loop.

`execute_plan` (`_simulation/_chunk_loop.py`) splits the (padded) batch into one contiguous slice
of members per device. Each slice is a *lane*: a thread that integrates its members chunk after
chunk on its own device and queues every chunk's output (converted to host arrays) for the host
loop, which takes the chunks of all lanes in order, checks them and detects their events.

Why not one `shard_map` over the devices: its call returns only when every device is done, so
whatever else runs on a core (the host loop's event detection, the GIL-holding Python around it)
delays one device while the other idles at that barrier. Lanes do not wait for each other; a lane
runs at most `depth` chunks ahead of the host loop, which bounds the memory held in queues.
Each lane's compiled chunk is the one a device ran under `shard_map` (same chains per device,
same chunk length), so the trajectories are the same.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence
from typing import Any, Self


class _Lane(threading.Thread):
    def __init__(
        self,
        index: int,
        integrate: Callable,
        carry: Any,
        chunks: Sequence,
        stop: threading.Event,
        depth: int,
    ):
        # A daemon: a lane whose `Lanes` was never closed must not keep the process alive.
        super().__init__(name=f"jaxslip-lane-{index}", daemon=True)
        self.index, self._integrate, self._carry, self._chunks = index, integrate, carry, chunks
        self._stop_event = stop
        self.outputs: queue.Queue = queue.Queue(maxsize=depth)

    def run(self):
        carry = self._carry
        self._carry = None
        try:
            for chunk in self._chunks:
                if self._stop_event.is_set():
                    return
                out, carry = self._integrate(self.index, chunk, carry)
                self._put((True, out))
        except BaseException as error:  # noqa: BLE001 (handed to the host loop, which raises it
            self._put((False, error))

    def _put(self, item):
        while not self._stop_event.is_set():
            try:
                self.outputs.put(item, timeout=0.1)
                return
            except queue.Full:
                continue


class Lanes:
    """`integrate(lane, chunk, carry) -> (host_output, carry)` run for every chunk on one thread
    per lane, starting from `carries[lane]`; `next()` returns the next chunk's outputs, one per
    lane. Use as a context manager (leaving it stops the lanes after their current chunk)."""

    def __init__(self, integrate: Callable, carries: Sequence, chunks: Sequence, depth: int = 2):
        self._stop = threading.Event()
        self._lanes = [
            _Lane(i, integrate, carry, chunks, self._stop, depth) for i, carry in enumerate(carries)
        ]
        for lane in self._lanes:
            lane.start()

    def next(self) -> list:
        outputs = []
        for lane in self._lanes:
            ok, value = lane.outputs.get()
            if not ok:
                raise value
            outputs.append(value)
        return outputs

    def close(self, wait: bool = True) -> None:
        """Stop the lanes after the chunk each is integrating; `wait`: join their threads."""
        self._stop.set()
        for lane in self._lanes:
            while True:  # unblock a lane waiting to queue an output
                try:
                    lane.outputs.get_nowait()
                except queue.Empty:
                    break
        if wait:
            for lane in self._lanes:
                lane.join()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        # After an error or an interrupt, do not keep the caller waiting for the chunks in
        # flight: the lanes stop by themselves once those are done.
        self.close(wait=kind is None)
