"""Items of an iterator made ahead in a background thread: recordings are decoded and preprocessed
while the frozen encoder runs on the ones before (decoders and torch release the GIL)."""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")
_END = object()


def prefetch(items: Iterable[T], depth: int = 4) -> Iterator[T]:
    """``items`` in order, at most ``depth`` made ahead by a background thread; an exception of the
    producer is raised here, where the item it failed on would have come. Leaving the loop early
    stops the producer."""
    q: queue.Queue = queue.Queue(maxsize=depth)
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
                if not put((x, None)):
                    return
        except BaseException as e:  # noqa: BLE001 - handed to the consumer, raised there
            put((_END, e))
            return
        put((_END, None))

    worker = threading.Thread(target=run, name="mosaic-prefetch", daemon=True)
    worker.start()
    try:
        while True:
            x, err = q.get()
            if x is _END:
                if err is not None:
                    raise err
                return
            yield x
    finally:
        stop.set()
        worker.join(timeout=5)
