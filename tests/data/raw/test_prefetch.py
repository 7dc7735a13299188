"""The prefetching reader (mosaic.data.raw.prefetch) and the allocator policy extraction runs under
(mosaic.allocator)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from mosaic import allocator
from mosaic.data.raw.extract import ExtractOptions, _rows
from mosaic.data.raw.prefetch import prefetch


def _producer(n: int, made: list[int], rows: int = 16):
    for i in range(n):
        made.append(i)
        yield "trial", np.zeros((rows, 2))


def test_items_come_in_order_and_a_producer_error_comes_where_it_happened() -> None:
    assert list(prefetch(iter(range(10)), depth=2)) == list(range(10))

    def failing():
        yield 1
        raise OSError("video.mp4: truncated")

    got = []
    with pytest.raises(OSError, match="truncated"):
        for x in prefetch(failing(), weight=lambda x: 1, limit=4):
            got.append(x)
    assert got == [1]


def test_a_weight_limit_bounds_what_waits_ready_by_rows() -> None:
    made: list[int] = []
    it = prefetch(_producer(50, made), weight=_rows, limit=64)
    first = next(it)
    time.sleep(0.3)  # the producer runs ahead as far as the limit lets it
    assert first[1].shape == (16, 2)
    # 16-row chunks: 4 wait (64 rows) beside the one taken, and one is made and held back
    assert 5 <= len(made) <= 6
    rest = list(it)
    assert len(rest) == 49 and made == list(range(50))


def test_one_item_heavier_than_the_limit_still_passes() -> None:
    made: list[int] = []
    assert len(list(prefetch(_producer(3, made, rows=500), weight=_rows, limit=64))) == 3


def test_leaving_early_stops_the_producer() -> None:
    made: list[int] = []
    for _ in prefetch(_producer(10_000, made), weight=_rows, limit=64):
        break
    time.sleep(0.3)
    n = len(made)
    time.sleep(0.2)
    assert len(made) == n < 100
    assert not any(t.name == "mosaic-prefetch" and t.is_alive() for t in threading.enumerate())


def test_extraction_retains_freed_memory_by_default_and_an_unknown_policy_is_refused() -> None:
    assert ExtractOptions().malloc == "retain"
    assert allocator.apply("retain") is True  # glibc (Linux): mallopt accepted both values
    assert allocator.retain_freed_memory() is True  # once per process, then the same answer
    with pytest.raises(ValueError, match="unknown allocator policy 'jemalloc'"):
        allocator.apply("jemalloc")
