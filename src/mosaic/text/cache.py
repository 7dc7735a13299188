"""On-disk cache of text embeddings keyed by (encoder id, text): no text is embedded twice."""

from __future__ import annotations

import hashlib
import os
import re
import sqlite3
import sys
from pathlib import Path

import numpy as np


def cache_file_name(encoder_id: str) -> str:
    """A file name for an encoder id: readable, and distinct for distinct ids (``a:b`` vs
    ``a_b``)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", encoder_id)[:80]
    digest = hashlib.sha256(encoder_id.encode()).hexdigest()[:12]
    return f"{safe}-{digest}.sqlite"


class TextEmbeddingCache:
    """One SQLite file per encoder id; every insert is a transaction, so a crash loses nothing
    written."""

    def __init__(self, root: str | Path, encoder_id: str, dim: int) -> None:
        self.encoder_id = encoder_id
        self.path = Path(root) / cache_file_name(encoder_id)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ValueError(f"text cache folder {self.path.parent} cannot be created ({e.strerror}); set "
                             "MOSAIC_CACHE to a writable folder") from e
        self.dim = dim
        try:
            self._db = self._open()
        except sqlite3.DatabaseError as e:  # not an SQLite file, a damaged one or another schema: only a cache
            aside = self.path.with_name(self.path.name + ".corrupt")
            os.replace(self.path, aside)
            print(f"mosaic: text cache {self.path} was corrupt ({e}); moved to {aside.name} and rebuilt",
                  file=sys.stderr)
            self._db = self._open()

    def _open(self) -> sqlite3.Connection:
        try:
            db = sqlite3.connect(self.path, timeout=60)
        except sqlite3.OperationalError as e:  # e.g. the folder is not writable
            raise ValueError(f"cannot open text cache {self.path}: {e}; set MOSAIC_CACHE to a writable folder") from e
        try:
            _check_schema(db)
            db.execute("CREATE TABLE IF NOT EXISTS emb (text TEXT PRIMARY KEY, vec BLOB NOT NULL)")
            db.commit()
            db.execute("SELECT COUNT(*) FROM emb").fetchone()
        except sqlite3.OperationalError as e:
            db.close()
            if "readonly" in str(e) or "unable to open" in str(e):
                raise ValueError(f"cannot write text cache {self.path}: {e}; set MOSAIC_CACHE to a writable "
                                 "folder") from e
            raise sqlite3.DatabaseError(str(e)) from e
        except sqlite3.DatabaseError:
            db.close()
            raise
        return db

    def get(self, texts: list[str]) -> dict[str, np.ndarray]:
        found: dict[str, np.ndarray] = {}
        uniq = list(dict.fromkeys(texts))
        for i in range(0, len(uniq), 900):
            chunk = uniq[i:i + 900]
            q = f"SELECT text, vec FROM emb WHERE text IN ({','.join('?' * len(chunk))})"
            for text, blob in self._db.execute(q, chunk):
                vec = np.frombuffer(blob, dtype=np.float32)
                if vec.shape == (self.dim,):
                    found[text] = self._finite(text, vec)
        return found

    def _finite(self, text: str, vec: np.ndarray) -> np.ndarray:
        """``vec`` when every value is finite; a poisoned cache is refused, never used (nor saved in
        results)."""
        if not np.isfinite(vec).all():
            raise ValueError(f"text cache {self.path} holds a non-finite embedding (of {text!r:.60}); it is only a "
                             f"cache: delete {self.path} and run again to rebuild it")
        return vec

    def put(self, texts: list[str], vecs: np.ndarray) -> None:
        rows = [(t, np.ascontiguousarray(v, dtype=np.float32).tobytes()) for t, v in zip(texts, vecs, strict=True)]
        with self._db:
            self._db.executemany("INSERT OR REPLACE INTO emb VALUES (?, ?)", rows)

    def __len__(self) -> int:
        return self._db.execute("SELECT COUNT(*) FROM emb").fetchone()[0]

    def close(self) -> None:
        self._db.close()


#: the one table a text cache holds, and its columns
SCHEMA = {"emb": ["text", "vec"]}


def _check_schema(db: sqlite3.Connection) -> None:
    """A file with other tables, or an ``emb`` of other columns, is not a text cache: a
    DatabaseError (the cache is moved aside and rebuilt). A new, empty file passes."""
    tables = sorted(r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                    if not r[0].startswith("sqlite_"))
    columns = [r[1] for r in db.execute("PRAGMA table_info(emb)")]
    if tables and (tables != list(SCHEMA) or columns != SCHEMA["emb"]):
        raise sqlite3.DatabaseError(f"another schema: tables {', '.join(tables)}; emb columns "
                                    f"{', '.join(columns) or 'none'}, expected emb (text, vec)")
