"""Weights files and content hashes shared by the trainable and frozen encoders.

``load_weights_file`` reads ``.safetensors`` or torch files with ``weights_only=True`` (never a
plain unpickle); the hashes name the weights actually loaded, so a cache keyed by them is never
stale. """

from __future__ import annotations

import hashlib
import json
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


#: hashes computed in this process, by the files' (path, size, mtime) stat key
_HASHED: dict[str, str] = {}


def _stat_key(paths: list[Path]) -> str:
    parts = []
    for p in paths:
        st = p.stat()
        parts.append(f"{p.resolve()}|{st.st_size}|{st.st_mtime_ns}")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def weights_hash(paths: Iterable[str | Path], store: str | Path | None = None) -> str:
    """``sha256_of_files(paths)``, computed once per content: remembered by the files' path, size
    and modification time in this process and in ``store`` (a JSON file; default
    ``<user cache>/weights-hashes.json``), so a 400 MB checkpoint is read once, not per run.

    Args:
        paths: the weight files, in the order hashed. store: the on-disk memo (a cache only: an
            unreadable one is ignored and rewritten).

    Returns:
        the 16-hex-digit prefix of the sha256 of the files' bytes."""
    from mosaic.io import write_json
    from mosaic.paths import user_cache_dir

    files = [Path(p) for p in paths]
    key = _stat_key(files)
    if key in _HASHED:
        return _HASHED[key]
    store = Path(store) if store is not None else user_cache_dir() / "weights-hashes.json"
    try:
        memo = json.loads(store.read_text(encoding="utf-8")) if store.is_file() else {}
        memo = memo if isinstance(memo, dict) else {}
    except (OSError, ValueError):
        memo = {}
    digest = memo.get(key)
    if not (isinstance(digest, str) and len(digest) == 16):
        digest = sha256_of_files(files)
        memo[key] = digest
        try:
            write_json(store, memo)
        except OSError:  # a read-only cache folder: the hash is still right, only not remembered
            pass
    _HASHED[key] = digest
    return digest


def model_weight_files(directory: str | Path) -> list[Path]:
    """The weight files of a model folder (Hugging Face / sentence-transformers layout): its
    ``*.safetensors``, else its ``pytorch_model*.bin``; a FileNotFoundError naming the folder when
    it has neither."""
    d = Path(directory)
    files = sorted(d.glob("*.safetensors")) or sorted(d.glob("pytorch_model*.bin"))
    if not files:
        raise FileNotFoundError(f"no model.safetensors or pytorch_model.bin in {d}")
    return files
