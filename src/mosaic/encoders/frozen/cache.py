"""On-disk cache of frozen-encoder outputs: each encoder runs once per frame / clip, ahead of
training.

An entry is keyed by the encoder's ``id`` and ``weights_hash``, the preprocessing parameters and the
identity of the source recording (path + size + mtime, or an archive member's CRC). Changing any of
them changes the key, so exactly the entries it affects are recomputed: new audio parameters leave
every vision entry valid. Entries are ``.npz`` files (``value`` + the ``key`` text, no pickle)
written atomically under ``<root>/<encoder id>/<weights hash>/<key[:2]>/<key>.npz``. """

from __future__ import annotations

import hashlib
import json
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mosaic.io import atomic_path
from mosaic.paths import user_cache_dir


def default_feature_cache_dir() -> Path:
    """``<user cache>/frozen-features`` (``$MOSAIC_CACHE`` honoured)."""
    return user_cache_dir() / "frozen-features"


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "_"


@dataclass(frozen=True)
class CacheKey:
    """What an entry depends on; ``digest`` names it on disk."""

    encoder_id: str
    weights_hash: str
    params: dict[str, Any]
    source: str

    @property
    def text(self) -> str:
        return json.dumps({"encoder": self.encoder_id, "weights": self.weights_hash, "params": self.params,
                           "source": self.source}, sort_keys=True, default=str)

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()


@dataclass
class CacheStats:
    """Counts since the cache was opened; ``repaired`` entries were unreadable and recomputed."""

    hits: int = 0
    misses: int = 0
    writes: int = 0
    repaired: int = 0
    repaired_entries: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"hits": self.hits, "misses": self.misses, "writes": self.writes, "repaired": self.repaired,
                "repaired_entries": list(self.repaired_entries)}


class FeatureCache:
    """Frozen features on disk, one ``.npz`` per (encoder, weights, parameters, source)."""

    def __init__(self, root: str | Path | None = None) -> None:
        self.root = Path(root) if root is not None else default_feature_cache_dir()
        self.stats = CacheStats()

    def path_of(self, key: CacheKey) -> Path:
        d = key.digest
        return self.root / _safe(key.encoder_id) / _safe(key.weights_hash[:16]) / d[:2] / f"{d}.npz"

    def get(self, key: CacheKey, dim: int | None = None) -> np.ndarray | None:
        """The stored array, or None (missing, unreadable, for another key, or, given the encoder's
        ``dim``, of another dimension or not finite: counted as a miss, repaired by recomputing
        it)."""
        path = self.path_of(key)
        if not path.exists():
            self.stats.misses += 1
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                stored_key = str(z["key"])
                value = z["value"]
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as e:
            self._repair(path, f"unreadable ({type(e).__name__})")
            return None
        if stored_key != key.text:
            self._repair(path, "key mismatch")
            return None
        if dim is not None and (value.ndim == 0 or value.shape[-1] != dim):
            self._repair(path, f"shape {tuple(value.shape)}, the encoder's dim is {dim}")
            return None
        if np.issubdtype(value.dtype, np.floating) and not np.isfinite(value).all():
            self._repair(path, "non-finite values")
            return None
        self.stats.hits += 1
        return value

    def put(self, key: CacheKey, value: np.ndarray) -> Path:
        """Store ``value`` atomically; returns its path."""
        path = self.path_of(key)
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, value=np.ascontiguousarray(value), key=np.array(key.text))
        self.stats.writes += 1
        return path

    def contains(self, key: CacheKey) -> bool:
        return self.path_of(key).exists()

    def _repair(self, path: Path, why: str) -> None:
        self.stats.misses += 1
        self.stats.repaired += 1
        self.stats.repaired_entries.append(f"{path.name} ({why})")

    def __len__(self) -> int:
        return sum(1 for _ in self.root.rglob("*.npz")) if self.root.exists() else 0
