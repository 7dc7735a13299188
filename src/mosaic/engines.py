"""Where independent pieces of a run execute: in this process (``local``) or as Ray tasks (``ray``).

An engine maps a function over calls and yields ``(index, result)`` as each call finishes; the caller saves
what comes back (atomically, in the run directory on this machine), so a run is resumable whichever engine
produced it and the workers need no access to the run directory. The function and its arguments are the
same for both engines, and every call seeds itself, so results are bit-identical between them.

Ray is optional (``pip install 'mosaic-multisensory[ray]'``). A Ray task whose worker dies is retried
(``MAX_RETRIES``); a task asks for one GPU when the cluster has GPUs and the run's device is not ``cpu``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from mosaic.config import ComputeConfig

#: Ray task retries after a worker dies (a node lost, a process killed); application errors are not retried
MAX_RETRIES = 3


class LocalEngine:
    """Calls run one after another in this process."""

    name = "local"

    def share(self, obj: Any) -> Any:
        """A handle to pass ``obj`` to many calls (local: the object itself)."""
        return obj

    def map(self, fn: Callable, calls: Sequence[tuple], gpu: bool = False) -> Iterator[tuple[int, Any]]:
        for i, args in enumerate(calls):
            yield i, fn(*args)


class RayEngine:
    """Calls run as Ray tasks; large inputs are put in the object store once (``share``) and reused."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        ray = require_ray()
        if not ray.is_initialized():
            address = address or os.environ.get("RAY_ADDRESS")
            ray.init(address=address, num_cpus=None if address else num_cpus, log_to_driver=False,
                     include_dashboard=False)
        self.ray = ray
        self._remote: dict[Callable, Any] = {}

    def has_gpus(self) -> bool:
        return self.ray.cluster_resources().get("GPU", 0) > 0

    def share(self, obj: Any) -> Any:
        return self.ray.put(obj)

    def map(self, fn: Callable, calls: Sequence[tuple], gpu: bool = False) -> Iterator[tuple[int, Any]]:
        """Submit every call, then yield ``(index, result)`` in completion order (errors re-raised)."""
        if fn not in self._remote:
            self._remote[fn] = self.ray.remote(fn)
        task = self._remote[fn].options(num_gpus=1 if gpu and self.has_gpus() else 0, max_retries=MAX_RETRIES)
        pending = {task.remote(*args): i for i, args in enumerate(calls)}
        while pending:
            done, _ = self.ray.wait(list(pending), num_returns=1)
            for ref in done:
                yield pending.pop(ref), self.ray.get(ref)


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
        return LocalEngine()
    raise ValueError(f"unknown engine {compute.engine!r}; use local or ray")


def wants_gpu(compute: ComputeConfig) -> bool:
    """Whether tasks should ask the scheduler for a GPU: any device but the CPU (``auto`` included)."""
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
