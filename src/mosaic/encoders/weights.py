"""Weights files and content hashes shared by the trainable and frozen encoders.

``load_weights_file`` reads ``.safetensors`` or torch files with ``weights_only=True`` (never a
plain unpickle); the hashes name the weights actually loaded, so a cache keyed by them is never
stale. """

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

import torch


class WeightsFileError(ValueError):
    """A weights file exists but cannot be read (truncated, corrupt, wrong format)."""


def load_weights_file(path: str | Path) -> dict[str, torch.Tensor]:
    """A state dict from ``.safetensors`` or a torch file (``weights_only=True``); unwraps
    ``{"state_dict": ...}``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"weights file not found: {path}")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path), device="cpu")
        else:
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # every reader error means the same to the user: the file is bad
        raise WeightsFileError(f"cannot read weights file {path} (truncated or corrupt?): {e}") from e
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise WeightsFileError(f"weights file {path} does not hold a state dict of tensors")
    return state


def sha256_of_files(paths: Iterable[str | Path], length: int = 16) -> str:
    """sha256 (hex prefix) over the bytes of ``paths``, in the order given."""
    h = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()[:length]


def sha256_of_state_dict(state: dict[str, torch.Tensor], length: int = 16) -> str:
    """sha256 (hex prefix) over the names and bytes of a state dict's tensors, sorted by name."""
    h = hashlib.sha256()
    for k in sorted(state):
        t = state[k].detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str(t.dtype).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()[:length]
