"""Where data and caches live: ``--data DIR``, else ``$MOSAIC_DATA``, else a per-user cache
directory."""

from __future__ import annotations

import os
from pathlib import Path


class DataMissingError(FileNotFoundError):
    """The CY101 data is not where it was looked for; the message says how to get it."""


def user_cache_dir() -> Path:
    """``$MOSAIC_CACHE``, else ``$XDG_CACHE_HOME/mosaic``, else ``~/.cache/mosaic``."""
    if os.environ.get("MOSAIC_CACHE"):
        return Path(os.environ["MOSAIC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mosaic"


def default_data_dir() -> Path:
    return user_cache_dir() / "data" / "cy101"


def resolve_data_dir(data: str | os.PathLike | None = None) -> Path:
    """The data directory to use, by precedence: argument, ``$MOSAIC_DATA``, the per-user cache."""
    if data:
        return Path(data)
    if os.environ.get("MOSAIC_DATA"):
        return Path(os.environ["MOSAIC_DATA"])
    return default_data_dir()


def how_to_get_data(where: Path) -> str:
    return (
        f"CY101 feature data not found in {where} (expected {where / 'features'}/<behavior>_<modality>.txt).\n"
        f"Get it with:   mosaic data download --dest {where}\n"
        "or point to an existing copy with --data DIR or the MOSAIC_DATA environment variable."
    )


def require_features_dir(data: str | os.PathLike | None = None) -> Path:
    """The ``features`` folder of the data directory, or DataMissingError saying how to get it."""
    root = resolve_data_dir(data)
    feats = root / "features"
    if not feats.is_dir() or not any(feats.glob("*_*.txt")):
        raise DataMissingError(how_to_get_data(root))
    return feats
