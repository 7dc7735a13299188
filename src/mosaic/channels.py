"""Event channels: what a call running under an engine (this process, a local worker process, a Ray
task) sends back to the process that started it while the call is still running (live tracking of
training: ``mosaic.tracking``).

A channel has a ``sink``, picklable, given to the calls (``sink.put(item)`` from any of the engine's
processes), and ``drain()``, here, which returns what arrived since the last drain in the order put.
The local engine with one process uses a plain queue; with worker processes a queue served by a
``multiprocessing`` manager (its proxy travels to the spawned workers); Ray an actor queue
(``ray.util.queue.Queue``), which reaches the driver from any node of the cluster. """

from __future__ import annotations

import queue
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class Channel:
    """``sink`` for the calls, ``drain()`` for the process that reads them."""

    def __init__(self, sink: Any) -> None:
        self.sink = sink

    def drain(self) -> list:
        """Every item put since the last drain, oldest first (never blocks)."""
        out = []
        while True:
            try:
                out.append(self.sink.get_nowait())
            except queue.Empty:  # ray.util.queue.Empty is one too
                return out


@contextmanager
def event_channel(engine: Any) -> Iterator[Channel]:
    """A channel from the calls ``engine`` runs back to this process, open for the block.

    Args:
        engine: a ``mosaic.engines.LocalEngine`` or ``RayEngine`` (its ``name`` picks the channel).

    Returns:
        The channel; items still in it when the block ends are lost (drain before).
    """
    if getattr(engine, "name", "local") == "ray":
        from ray.util.queue import Queue

        q = Queue(actor_options={"num_cpus": 0})  # holds events, needs no core
        try:
            yield Channel(q)
        finally:
            q.shutdown()
        return
    if getattr(engine, "workers", 1) <= 1:
        yield Channel(queue.SimpleQueue())
        return
    import multiprocessing

    with multiprocessing.get_context("spawn").Manager() as manager:  # a small server process, no torch
        yield Channel(manager.Queue())
