"""Where independent pieces of a run execute: in this process (``local``) or as Ray tasks (``ray``).

An engine maps a function over calls and yields ``(index, result)`` as each call finishes; the
caller saves what comes back (atomically, in the run directory on this machine), so a run is
resumable whichever engine produced it and the workers need no access to the run directory. The
function and its arguments are the same for both engines, and every call seeds itself, so results
are bit-identical between them.

The local engine runs independent units (training units, frozen extraction per behavior) in
``workers`` processes side by side (``ComputeConfig.workers``; default one per core on a CPU, one
with a GPU), at most one per usable core and one per ``WORKER_MEMORY`` of available memory
(``worker_cap``): more only shares the cores out thinner and holds an interpreter with torch each
(about 0.3 GB before any work). A worker exits as soon as the process that started it is gone, even
while it is still starting (``_start_worker``).

Ray is optional (``pip install 'mosaic-multisensory[ray]'``). A Ray task whose worker dies is
retried (``MAX_RETRIES``); a task asks for one GPU when the cluster has GPUs and the run's device is
not ``cpu``. """

from __future__ import annotations

import functools
import logging
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from mosaic.config import ComputeConfig

log = logging.getLogger(__name__)

#: Ray task retries after a worker dies (a node lost, a process killed); application errors are not
#: retried
MAX_RETRIES = 3
#: available memory a local worker is counted to need: an interpreter with torch and mosaic (about
#: 0.3 GB before any work) and a training unit's or an extraction's tensors
WORKER_MEMORY = 1 << 30
#: how often a local worker checks that the process that started it is still there (seconds)
PARENT_WATCH_EVERY = 0.1


class LocalEngine:
    """Calls run on this machine: one after another in this process, or, with ``workers`` > 1 and
    ``parallel`` maps, side by side in that many spawned processes, the cores shared out as torch
    threads (small vectorised steps use two single-threaded processes about 1.25x better than one
    process on two threads)."""

    name = "local"

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(1, int(workers))
        self._pool: ProcessPoolExecutor | None = None  # started ahead by ``started``, else one per map

    @contextmanager
    def started(self, imports: tuple[str, ...] = ()) -> Iterator[LocalEngine]:
        """The workers start now and serve every parallel map inside the block: their start (a fresh
        interpreter importing torch, mosaic's registries and the modules named in ``imports``, ~2 s
        of CPU each) overlaps what the caller does before its first map (e.g. loading the data)
        instead of delaying it. The workers carry the registries as they are now."""
        snap = _picklable_registries() if self.workers > 1 and self._pool is None else None
        if snap is None:
            yield self
            return
        with _spawn_pool(self.workers, _threads_each(self.workers), snap) as pool:
            for _ in range(self.workers):
                pool.submit(_import, imports)
            self._pool = pool
            try:
                yield self
            finally:
                self._pool = None

    def accelerated(self, compute: ComputeConfig) -> bool:
        """Whether ``compute``'s work runs on a GPU (or another accelerator) here."""
        from mosaic.devices import resolve_device

        return resolve_device(compute.device).type not in ("cpu", "meta")

    def share(self, obj: Any) -> Any:
        """A handle to pass ``obj`` to many calls (local: the object itself)."""
        return obj

    def submit(self, fn: Callable, *args: Any) -> Pending:
        """``fn(*args)`` queued in the started workers (after what is queued there already), while
        this process goes on; its ``Pending`` result. Without started workers, or once they stopped
        (a worker killed), it runs here, when its result is first asked for. For work beside this
        process's own (``reproduce``: the baseline and the first figures while fetch is scored), so
        its result must not depend on where it runs."""
        here = Pending.lazy(fn, *args)

        def stopped(e: BrokenProcessPool) -> Pending:
            log.warning(f"local workers stopped ({e}); {getattr(fn, '__name__', fn)} runs here")
            return here

        if self._pool is None:
            return here
        try:
            future = self._pool.submit(fn, *args)
        except BrokenProcessPool as e:
            return stopped(e)

        def wait() -> Any:
            try:
                return future.result()
            except BrokenProcessPool as e:  # a worker killed mid-call (e.g. out of memory): the call is redone here
                return stopped(e)()

        return Pending(wait, future.done)

    def map(self, fn: Callable, calls: Sequence[tuple], gpu: bool = False,
            parallel: bool = False) -> Iterator[tuple[int, Any]]:
        n = min(self.workers, len(calls)) if parallel else 1
        done: set[int] = set()
        if n > 1:
            snap = _picklable_registries()
            if snap is None:
                log.warning("local workers: a registered plugin cannot be sent to a worker process (not picklable); "
                            "running here, one call after another")
            else:
                try:
                    for i, result in self._in_workers(fn, calls, n, snap):
                        done.add(i)
                        yield i, result
                    return
                except BrokenProcessPool as e:  # e.g. a plugin defined where a fresh interpreter cannot import it
                    log.warning(f"local workers stopped ({e}); running the remaining calls here")
        for i, args in enumerate(calls):
            if i not in done:
                yield i, fn(*args)

    def _in_workers(self, fn: Callable, calls: Sequence[tuple], n: int, snap: dict) -> Iterator[tuple[int, Any]]:
        if self._pool is not None:
            yield from _completed(self._pool, fn, calls)
            return
        with _spawn_pool(n, _threads_each(n), snap) as pool:
            yield from _completed(pool, fn, calls)


def _threads_each(n: int) -> int:
    """Torch threads of each of ``n`` workers: the cores shared out."""
    return max(1, usable_cores() // n)


def _completed(pool: ProcessPoolExecutor, fn: Callable, calls: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
    futures = {pool.submit(fn, *args): i for i, args in enumerate(calls)}
    for f in as_completed(futures):
        yield futures[f], f.result()


def _import(modules: tuple[str, ...]) -> None:
    """Modules a worker would import for its first call anyway, imported while it waits for that
    call."""
    import importlib

    for name in modules:
        importlib.import_module(name)


def _spawn_pool(n: int, threads: int, snap: dict) -> ProcessPoolExecutor:
    """``n`` worker processes, each with ``threads`` torch threads and this process's registries.
    Spawned: fresh interpreters, not forks of this one with torch's thread pools already started."""
    import multiprocessing
    import pickle

    # the registries travel pickled, unpickled only once the worker watches its parent: unpickling a
    # plugin imports its module, as heavy as the worker wants, and the process object's arguments
    # are unpickled first
    return ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"), initializer=_start_worker,
                               initargs=(os.getpid(), threads, pickle.dumps(snap)))


class Pending:
    """A result that may still be on its way: call it to wait for it; ``done()`` says whether it is
    there."""

    def __init__(self, wait: Callable[[], Any], done: Callable[[], bool]) -> None:
        self._wait, self.done = wait, done

    def __call__(self) -> Any:
        return self._wait()

    @classmethod
    def ready(cls, value: Any) -> Pending:
        return cls(lambda: value, lambda: True)

    @classmethod
    def lazy(cls, fn: Callable, *args: Any) -> Pending:
        """``fn(*args)`` run here when first asked for, once."""
        result = functools.cache(lambda: fn(*args))
        return cls(result, lambda: result.cache_info().currsize > 0)


def _picklable_registries() -> dict | None:
    """The registries' snapshot, if it can go to a worker (multiprocessing pickles it), else
    None."""
    import pickle

    from mosaic.registry import snapshot

    snap = snapshot()
    try:
        pickle.dumps(snap)
    except (pickle.PicklingError, TypeError, AttributeError):
        return None
    return snap


def _start_worker(parent: int, threads: int, snap: bytes) -> None:
    """A worker process: first a watch that ends it when the process that started it is gone, then
    (the heavy part: torch's import is seconds of CPU each on a loaded machine) its torch threads
    and that process's registries (plugins). Started after them, the watch let a worker killed while
    starting outlive its parent by 4-110 s."""
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True, name="mosaic-parent-watch").start()
    import pickle

    import torch

    from mosaic.registry import restore

    torch.set_num_threads(threads)
    restore(pickle.loads(snap))


def _exit_with_parent(parent: int, every: float = PARENT_WATCH_EVERY) -> None:
    """Exit as soon as ``parent`` is no longer this process's parent: a run killed with SIGTERM or
    SIGKILL (not Ctrl-C, which reaches the whole process group) would otherwise leave its workers
    training on, holding the cores, with nobody to save what they compute."""
    while os.getppid() == parent:
        time.sleep(every)
    os._exit(1)


class RayEngine:
    """Calls run as Ray tasks; large inputs are put in the object store once (``share``) and
    reused."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        ray = require_ray()
        if not ray.is_initialized():
            address = address or os.environ.get("RAY_ADDRESS")
            ray.init(address=address, num_cpus=None if address else num_cpus, log_to_driver=False,
                     include_dashboard=False)
        self.ray = ray
        self._remote: dict[Callable, Any] = {}

    @contextmanager
    def started(self, imports: tuple[str, ...] = ()) -> Iterator[RayEngine]:
        """Ray's workers are the cluster's: nothing to start here."""
        yield self

    def accelerated(self, compute: ComputeConfig) -> bool:
        """Whether ``compute``'s tasks ask for a GPU on this cluster."""
        return wants_gpu(compute) and self.has_gpus()

    def has_gpus(self) -> bool:
        return self.ray.cluster_resources().get("GPU", 0) > 0

    def share(self, obj: Any) -> Any:
        return self.ray.put(obj)

    def submit(self, fn: Callable, *args: Any) -> Pending:
        """``fn(*args)`` run here when its result is first asked for: work beside the driver's own
        writes this machine's run directory, which a cluster's workers may not see."""
        return Pending.lazy(fn, *args)

    def map(self, fn: Callable, calls: Sequence[tuple], gpu: bool = False,
            parallel: bool = True) -> Iterator[tuple[int, Any]]:
        """Submit every call, then yield ``(index, result)`` in completion order (errors re-raised);
        every map is parallel on Ray."""
        if fn not in self._remote:
            self._remote[fn] = self.ray.remote(fn)
        task = self._remote[fn].options(num_gpus=1 if gpu and self.has_gpus() else 0, max_retries=MAX_RETRIES)
        pending = {task.remote(*args): i for i, args in enumerate(calls)}
        lost = _lost_worker_errors(self.ray)
        while pending:
            done, _ = self.ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                try:
                    result = self.ray.get(ref)
                except lost as e:  # retried MAX_RETRIES times already: one line naming the call, the rest stopped
                    for other in pending:
                        self.ray.cancel(other)
                    raise WorkerLostError(f"{describe_call(fn, calls[i], i)}: its Ray worker was lost "
                                          f"{MAX_RETRIES + 1} times ({type(e).__name__}: "
                                          f"{' '.join(str(e).split())[:200]}); what finished before is kept: run "
                                          "the same command again to resume (--engine local runs it here)") from e
                yield i, result


class WorkerLostError(RuntimeError):
    """A call whose workers kept dying (Ray's retries exhausted: a node lost, a process killed each
    time); the message names the call (a training unit: its method, folds and behaviors)."""


def _lost_worker_errors(ray) -> tuple[type[BaseException], ...]:
    """Ray's errors of a worker, node or object lost (not the call's own error, which Ray raises as
    itself)."""
    names = ("WorkerCrashedError", "NodeDiedError", "ObjectLostError", "LocalRayletDiedError", "OutOfMemoryError")
    return tuple(getattr(ray.exceptions, n) for n in names if hasattr(ray.exceptions, n))


def describe_call(fn: Callable, args: tuple, index: int) -> str:
    """A call in words: its first argument's ``describe()`` (a training unit's), else the function
    and index."""
    describe = getattr(args[0], "describe", None) if args else None
    if callable(describe):
        try:
            return str(describe())
        except Exception:  # noqa: BLE001 (a description is never worth a second error)
            pass
    return f"{getattr(fn, '__name__', fn)} (call {index + 1})"


def require_ray():
    """The ``ray`` module, or an error saying which extra to install."""
    try:
        import ray
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError("--engine ray needs Ray: pip install 'mosaic-multisensory[ray]'") from e
    return ray


def make_engine(compute: ComputeConfig) -> LocalEngine | RayEngine:
    """The engine a run's ``compute`` settings name."""
    if compute.engine == "ray":
        return RayEngine(compute.ray_address)
    if compute.engine == "local":
        return LocalEngine(local_workers(compute))
    raise ValueError(f"unknown engine {compute.engine!r}; use local or ray")


_AUTO_WORKERS = False


@contextmanager
def auto_workers() -> Iterator[None]:
    """``workers = 0`` (auto) means one per core inside this block (the command line), and one
    process outside it: a spawned worker re-imports the ``__main__`` module, so a script calling
    mosaic needs an ``if __name__ == "__main__":`` guard to use workers, and asks for them with
    ``workers=N``."""
    global _AUTO_WORKERS
    before, _AUTO_WORKERS = _AUTO_WORKERS, True
    try:
        yield
    finally:
        _AUTO_WORKERS = before


def local_workers(compute: ComputeConfig) -> int:
    """``compute.workers``, or (0) from the command line one per CPU core when the work runs on the
    CPU, else one (a single GPU, or a script: see ``auto_workers``); at most ``worker_cap()``, a
    capped number reported on stderr once."""
    if compute.workers:
        return capped_workers(compute.workers)
    if not _AUTO_WORKERS:
        return 1
    from mosaic.devices import resolve_device

    on_cpu = compute.device == "cpu" or (compute.device == "auto" and resolve_device("auto").type == "cpu")
    return capped_workers(usable_cores(), auto=True) if on_cpu else 1


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity: a container's or ``taskset``'s share),
    else all."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def available_memory() -> int | None:
    """Bytes of memory available to new processes without swapping (Linux ``MemAvailable``, and
    within a cgroup v2 memory limit what is left of it), None where unknown."""
    found = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    found = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    try:  # a container's limit
        limit = open("/sys/fs/cgroup/memory.max").read().strip()
        if limit != "max":
            left = int(limit) - int(open("/sys/fs/cgroup/memory.current").read())
            found = left if found is None else min(found, left)
    except (OSError, ValueError):
        pass
    return None if found is None else max(0, found)


def worker_cap() -> tuple[int, str]:
    """The most local workers worth starting here, and why: one per usable core (a worker more only
    shares the cores out thinner) and one per ``WORKER_MEMORY`` of available memory, at least
    one."""
    cores = usable_cores()
    memory = available_memory()
    by_memory = max(1, memory // WORKER_MEMORY) if memory is not None else cores
    if by_memory < cores:
        return by_memory, f"{memory / 2**30:.1f} GiB of memory available, {WORKER_MEMORY / 2**30:g} GiB a worker"
    return cores, f"{cores} usable core{'s' if cores != 1 else ''}"


_REPORTED: set[tuple[int, int]] = set()


def capped_workers(asked: int, auto: bool = False) -> int:
    """``asked`` workers, at most ``worker_cap()``; a capped number is reported on stderr, once a
    process."""
    cap, why = worker_cap()
    if asked <= cap:
        return asked
    if (asked, cap) not in _REPORTED:
        _REPORTED.add((asked, cap))
        what = "one per core" if auto else f"--workers {asked}"
        print(f"mosaic: {what}: {cap} local worker{'s' if cap != 1 else ''} ({why})", file=sys.stderr)
    return cap


def wants_gpu(compute: ComputeConfig) -> bool:
    """Whether tasks should ask the scheduler for a GPU: any device but the CPU (``auto``
    included)."""
    return compute.device not in ("cpu", "meta")


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """``torch.set_num_threads(n)`` for a block (0: leave torch's default), restored after."""
    import torch

    before = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)
