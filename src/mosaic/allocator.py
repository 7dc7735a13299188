"""How the C allocator hands freed memory back (glibc on Linux).

glibc returns freed memory to the system eagerly: blocks over a threshold (128 KiB at first,
adjusted up to 32 MiB as they are freed) are mapped and unmapped on every allocation, and the top of
the heap is trimmed once 2 x that threshold is free. A CPU forward allocates and frees its
activations layer by layer, so it page-faults them in again on every batch; and while another
thread of the process works (the decoder that feeds the frozen encoder), every unmapping interrupts
that thread's core as well (a TLB shootdown). :func:`retain_freed_memory` keeps blocks up to
:data:`MMAP_THRESHOLD` in the heap and up to :data:`TRIM_THRESHOLD` of free heap top, which then
stays with the process (figures: docs/scale.md, "Raw recordings on a CPU"). """

from __future__ import annotations

import ctypes
import dataclasses
import sys

from mosaic.config import ComputeConfig

#: glibc's ``mallopt`` parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: blocks up to this size come from the heap (glibc's largest allowed value on 64-bit systems)
MMAP_THRESHOLD = 32 << 20
#: free memory at the heap's top kept before it is returned
TRIM_THRESHOLD = 1 << 30
#: the allocator policies (``ComputeConfig.malloc``'s choices)
POLICIES: tuple[str, ...] = next(f.metadata["choices"] for f in dataclasses.fields(ComputeConfig) if f.name == "malloc")

_applied: bool | None = None


def _glibc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return None
    return libc if hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt") else None


def retain_freed_memory() -> bool:
    """Keep freed blocks in the process's heap (once per process; glibc only).

    Returns:
        Whether the policy is in force (False: not glibc, or glibc refused a value).
    """
    global _applied
    if _applied is None:
        libc = _glibc()
        _applied = bool(libc is not None and libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
                        and libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1)
    return _applied


def apply(policy: str) -> bool:
    """``policy`` (``POLICIES``): ``retain`` calls :func:`retain_freed_memory`; ``system`` leaves
    the C library's default. Returns whether freed memory is retained.

    Raises:
        ValueError: an unknown policy.
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown allocator policy {policy!r}; known: {', '.join(POLICIES)}")
    return retain_freed_memory() if policy == "retain" else bool(_applied)
