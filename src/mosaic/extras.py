"""Optional dependencies, imported when first needed: a missing one is an ImportError naming the
extra that installs it (``pip install 'mosaic-multisensory[<extra>]'``)."""

from __future__ import annotations

import importlib
from typing import Any


def require(module: str, extra: str, purpose: str = "this") -> Any:
    """``module``, imported now.

    Args:
        module: the module's import name (``av``, ``soundfile``, ``h5py``, ...).
        extra: the mosaic extra that installs it (``data``, ``hf``, ``tracking``).
        purpose: what needs it, for the message.

    Returns:
        The module.

    Raises:
        ImportError: it is not installed, naming the extra."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"{module} is not installed; {purpose} needs it: pip install "
                          f"'mosaic-multisensory[{extra}]' ({e})") from e
