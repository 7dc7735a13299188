"""Items of an iterator made ahead in a background thread: recordings are decoded and preprocessed
while the frozen encoder runs on the ones before (decoders and torch release the GIL)."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")
_END = object()


class _Budget:
    """How much of what the producer made is waiting: it waits while the items queued weigh
    ``limit`` or more (one item always fits, however heavy)."""

    def __init__(self, limit: float) -> None:
        self.limit, self.used = limit, 0.0
        self.cv = threading.Condition()

    def take(self, w: float, stop: threading.Event) -> bool:
        with self.cv:
            while self.used > 0 and self.used + w > self.limit and not stop.is_set():
                self.cv.wait(0.1)
            if stop.is_set():
                return False
            self.used += w
            return True

    def give(self, w: float) -> None:
        with self.cv:
            self.used -= w
            self.cv.notify_all()


def prefetch(items: Iterable[T], depth: int = 4, weight: Callable[[T], float] | None = None,
             limit: float | None = None) -> Iterator[T]:
    """``items`` in order, made ahead by a background thread: at most ``depth`` of them, or, with
    ``weight`` and ``limit``, as many as weigh at most ``limit`` together (e.g. frames: the
    encoder's next batches are ready when it comes back for them). An exception of the producer is
    raised here, where the item it failed on would have come. Leaving the loop early stops the
    producer."""
    budget = _Budget(limit) if weight is not None and limit is not None else None
    q: queue.Queue = queue.Queue(maxsize=0 if budget else depth)
    stop = threading.Event()

    def put(x) -> bool:
        while not stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        try:
            for x in items:
                w = weight(x) if budget else 0.0
                if budget and not budget.take(w, stop):
                    return
                if not put((x, None, w)):
                    return
        except BaseException as e:  # noqa: BLE001 - handed to the consumer, raised there
            put((_END, e, 0.0))
            return
        put((_END, None, 0.0))

    worker = threading.Thread(target=run, name="mosaic-prefetch", daemon=True)
    worker.start()
    try:
        while True:
            x, err, w = q.get()
            if budget:
                budget.give(w)
            if x is _END:
                if err is not None:
                    raise err
                return
            yield x
    finally:
        stop.set()
        worker.join(timeout=5)
