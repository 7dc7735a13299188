"""Live tracking of a run: every trained model's epochs and every task's results reach the trackers
``RunConfig.log`` names while the run goes on, wherever the models train.

Each training unit puts its epochs in an event channel (``mosaic.channels``: a plain queue here, a
manager's queue from local worker processes, a Ray actor queue from Ray tasks); here a thread drains
it every ``PUMP_EVERY`` seconds into the trackers, and the pipeline drains it once more as each unit
finishes, before saving it, so a model's curves are in the trackers before the model is on disk. The
trackers are only ever called with the lock held: from one thread at a time. A tracker that fails is
reported on stderr once and dropped; the run goes on. """

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

from mosaic.config import ConfigError
from mosaic.registry import TRACKERS, RegistryError
from mosaic.tracking.writers import TrackedRun, metric_key, result_values

#: seconds between two drains of the event channel while units train
PUMP_EVERY = 1.0


def parse_log(specs: list[str]) -> list[tuple[str, str | None]]:
    """``["tensorboard:DIR", "wandb", "mlflow:file:///x"]`` -> ``[("tensorboard", "DIR"), ("wandb",
    None), ("mlflow", "file:///x")]``: the kind before the first ``:``, where it writes after it.

    Raises:
        ConfigError: an entry naming no registered tracker (the message names the entry and the
            known kinds), or an empty place after ``:``.
    """
    out = []
    for spec in specs:
        kind, sep, where = spec.partition(":")
        if kind not in TRACKERS:
            raise ConfigError(f"log: {spec!r:.60} names no tracker; use {', '.join(TRACKERS.names())} "
                              "(KIND or KIND:WHERE)")
        if sep and not where:
            raise ConfigError(f"log: {spec!r:.60} has nothing after ':' (KIND or KIND:WHERE)")
        out.append((kind, where or None))
    return out


def check_log(specs: list[str]) -> None:
    """Before a run writes anything: every entry names a tracker whose library is installed (else
    ConfigError, or ImportError naming the extra)."""
    for kind, _ in parse_log(specs):
        try:
            cls = TRACKERS.get(kind)
        except RegistryError as e:
            raise ImportError(str(e)) from e
        require = getattr(cls, "require", None)
        if require is not None:
            require()


def flat_params(d: dict, where: str = "") -> dict[str, Any]:
    """A nested config dict as ``{"train.model.dim": 16, ...}`` (lists and empty dicts as they are)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{where}.{k}" if where else str(k)
        if isinstance(v, dict) and v:
            out.update(flat_params(v, key))
        else:
            out[key] = v
    return out


class LiveTracking:
    """The trackers of one run and the channel their events come through.

    Args:
        trackers: opened trackers (``mosaic.tracking.writers``).
        channel: a ``mosaic.channels.Channel`` whose ``sink`` the training units get, or None (no
            units send anything: results only).
    """

    def __init__(self, trackers: list, channel: Any = None) -> None:
        self.trackers = list(trackers)
        self.channel = channel
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def sink(self) -> Any:
        """What a ``UnitJob`` carries as ``events`` (None: nothing to track)."""
        return self.channel.sink if self.channel is not None and self.trackers else None

    def start(self) -> LiveTracking:
        """Drain the channel every ``PUMP_EVERY`` seconds in a thread of this process."""
        if self.sink is not None and self._thread is None:
            self._thread = threading.Thread(target=self._loop, daemon=True, name="mosaic-tracking")
            self._thread.start()
        return self

    def _loop(self) -> None:
        while not self._stop.wait(PUMP_EVERY):
            self.pump()

    def pump(self) -> int:
        """Forward every epoch the units sent so far to the trackers and flush them; the number of
        epoch rows forwarded."""
        if self.channel is None or not self.trackers:
            return 0
        with self._lock:
            n = 0
            for batch in self.channel.drain():
                for event in batch:
                    unit = metric_key(event["method"], event["behavior"], f"fold{event['fold']}")
                    row = {k: v for k, v in event.items() if k not in ("kind", "method", "behavior", "fold")}
                    self._each("log_epoch", unit, row)
                    n += 1
            if n:
                self._each("flush")
            return n

    def log_results(self, task: str, rows: list[dict]) -> None:
        """A task's result rows (``CategoryRow``/``FetchRow`` JSON) to every tracker, as named numbers
        (``mosaic.tracking.writers.result_values``)."""
        if not self.trackers:
            return
        try:
            values = result_values(task, rows)
        except (KeyError, TypeError, ValueError) as e:  # never worth stopping a run for
            print(f"mosaic: {task} results not tracked ({type(e).__name__}: {e})", file=sys.stderr, flush=True)
            return
        with self._lock:
            self._each("log_results", task, values)
            self._each("flush")

    def _each(self, method: str, *args: Any) -> None:
        for t in list(self.trackers):
            try:
                getattr(t, method)(*args)
            except Exception as e:  # noqa: BLE001 (a tracker's failure must not stop the training)
                self.trackers.remove(t)
                print(f"mosaic: tracker {getattr(t, 'kind', type(t).__name__)} failed and is dropped "
                      f"({type(e).__name__}: {' '.join(str(e).split())[:200]})", file=sys.stderr, flush=True)

    def close(self, failed: bool = False) -> None:
        """Stop the thread, forward what is left, close every tracker (``failed``: the run stopped on
        an error; trackers are closed with ``close(failed=True)``, W&B and MLflow then mark their run
        failed)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self.pump()
        with self._lock:
            self._each("close", *((True,) if failed else ()))


def open_trackers(specs: list[str], run_root: str | Path, config: dict) -> list:
    """The trackers ``specs`` (``RunConfig.log``) name, opened for the run at ``run_root``; those
    opened before one that fails are closed again."""
    run = TrackedRun(Path(run_root), Path(run_root).resolve().name, flat_params(config))
    opened: list = []
    try:
        for kind, where in parse_log(specs):
            opened.append(TRACKERS.get(kind)(where, run))
    except BaseException:
        for t in opened:
            t.close()
        raise
    return opened


@contextmanager
def live_tracking(specs: list[str], run_root: str | Path, config: dict, engine: Any = None
                  ) -> Iterator[LiveTracking]:
    """The trackers ``specs`` name, fed by a channel from ``engine``'s calls (None: results only),
    open for the block and closed after it (everything sent before forwarded first).

    Args:
        specs: ``RunConfig.log`` (empty: a ``LiveTracking`` that does nothing, no channel opened).
        run_root: the run directory (default places are under it; the run's name is its folder's).
        config: the run's config as a dict (``RunConfig.to_dict``): the trackers' parameters.
        engine: the engine the units train under (``mosaic.engines``).
    """
    if not specs:
        yield LiveTracking([])
        return
    from mosaic.channels import event_channel

    trackers = open_trackers(specs, run_root, config)
    with event_channel(engine) if engine is not None else nullcontext() as channel:
        live = LiveTracking(trackers, channel).start()
        try:
            yield live
        except BaseException:
            live.close(failed=True)
            raise
        live.close()
