"""Run a piece of code in a child Python whose address space is capped: a bound that does not hold
fails the test with a MemoryError there, instead of taking the machine's memory here."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

resource = pytest.importorskip("resource")  # POSIX only


def run_capped(code: str, memory: int = 1 << 30, timeout: float = 60) -> subprocess.CompletedProcess:
    """Run ``code`` with at most ``memory`` bytes of address space and ``timeout`` seconds; its
    result (stdout, stderr text; returncode)."""

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=cap, env=env)
