"""Models of the Hugging Face Hub as frozen encoders: a repo id or a folder to a local directory,
its revision and weights hash; nothing is downloaded unless the user allows it.

``resolve_model("org/name")`` reads the Hub cache (``huggingface_hub.snapshot_download`` with
``local_files_only=True``; ``cache_dir`` names the cache, else huggingface_hub's own), and only with
``allow_download=True`` fetches what the cache lacks. A folder is read as it is; one laid out as the
cache lays it out (``models--org--name/snapshots/<commit>/``) gives its repo and commit. No
environment variable is read or set here: offline is ``local_files_only``, passed per call.

The optional libraries (``transformers``, ``huggingface_hub``, ``sentence-transformers``: the
``[hf]`` extra) are imported by :func:`require`, whose error names the extra. """

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from mosaic.encoders.weights import model_weight_files, weights_hash
from mosaic.extras import require as require_extra

#: the extra that installs the Hugging Face libraries
EXTRA = "hf"
#: a Hub repo id: ``name`` or ``org/name``
REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*(/[A-Za-z0-9][A-Za-z0-9_.-]*)?$")
M = TypeVar("M")


def require(module: str, attr: str | None = None) -> Any:
    """``module`` (or its ``attr``), imported now; an ImportError naming the ``[hf]`` extra when it
    is not installed."""
    mod = require_extra(module, EXTRA, "this encoder")
    return getattr(mod, attr) if attr else mod


def hub_options(compute: Any) -> dict[str, Any]:
    """What a ``ComputeConfig`` says of where encoder weights come from: ``allow_download`` and the
    Hub ``cache_dir`` (given to the encoders that take them)."""
    return {"allow_download": bool(getattr(compute, "allow_download", False)),
            "cache_dir": getattr(compute, "hub_cache", None)}


def with_hub_options(factory: Any, options: dict[str, Any], hub: dict[str, Any] | None) -> dict[str, Any]:
    """``options`` plus the entries of ``hub`` that ``factory`` takes and ``options`` does not set
    (a ``None`` value is left out: the factory's default stands)."""
    import inspect

    if not hub:
        return dict(options)
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return dict(options)
    return {**{k: v for k, v in hub.items() if k in params and v is not None}, **options}


@dataclass(frozen=True)
class HubModel:
    """A model folder found locally: where it is, what it is (repo, revision) and its weights.

    Attributes:
        directory: the folder read. name: what names it anywhere: the repo id (given, or read from
            the cache layout), else the folder's name, or the name a local copy was given for.
            revision: the commit of a cache snapshot, else the revision asked for (None: unknown).
            weights_hash: ``weights_hash`` of its weight files.
    """

    directory: Path
    name: str
    revision: str | None
    weights_hash: str

    @property
    def portable_id(self) -> str:
        """``hf:<name>``: never a path."""
        return f"hf:{self.name}"

    def config(self) -> dict:
        return json.loads((self.directory / "config.json").read_text(encoding="utf-8"))


def snapshot_of(directory: Path) -> tuple[str | None, str | None]:
    """``(org/name, commit)`` of a folder laid out as the Hub cache lays it out
    (``models--org--name/snapshots/<commit>``), else ``(None, None)``."""
    d = Path(os.path.abspath(directory))
    if d.parent.name == "snapshots" and d.parent.parent.name.startswith("models--"):
        return d.parent.parent.name[len("models--"):].replace("--", "/"), d.name
    return None, None


def resolve_model(ref: str, revision: str | None = None, cache_dir: str | Path | None = None,
                  allow_download: bool = False, path: str | Path | None = None) -> HubModel:
    """The local model folder of ``ref`` (a folder, or a Hub repo id).

    Args:
        ref: a folder with ``config.json``, or ``org/name``. revision: a branch, tag or commit of the
            repo (default: ``main``). cache_dir: the Hub cache (default: huggingface_hub's).
            allow_download: fetch what the cache lacks (else a FileNotFoundError saying how to get
            it). path: a local copy to read instead (the repo id and revision still name it).

    Returns:
        the :class:`HubModel`; FileNotFoundError naming what was looked for when there is none."""
    local = Path(ref).expanduser()
    if path is not None:
        directory, name = Path(path).expanduser(), ref
    elif local.is_dir():
        directory, name = local, None
    elif REPO_ID.match(ref):
        directory, name = _snapshot(ref, revision, cache_dir, allow_download), ref
    else:
        raise FileNotFoundError(f"hf:{ref}: no such folder, and not a Hub repo id (org/name)")
    if not (directory / "config.json").is_file():
        raise FileNotFoundError(f"{directory}: no config.json (not a Hugging Face model folder)")
    repo, commit = snapshot_of(directory)
    name = name or repo or directory.name
    return HubModel(directory, name, commit or revision, weights_hash(model_weight_files(directory)))


def _snapshot(repo: str, revision: str | None, cache_dir: str | Path | None, allow_download: bool) -> Path:
    snapshot_download = require("huggingface_hub", "snapshot_download")
    cache = None if cache_dir is None else str(cache_dir)
    try:
        return Path(snapshot_download(repo, revision=revision, cache_dir=cache, local_files_only=True))
    except Exception as e:  # LocalEntryNotFoundError and friends: not in the local cache
        if not allow_download:
            where = cache_dir or "huggingface_hub's cache"
            at = f"@{revision}" if revision else ""
            raise FileNotFoundError(
                f"hf:{repo}{at} is not in the Hugging Face cache ({where}) and nothing is downloaded unless "
                "allowed: pass --allow-download (allow_download=True), or give a local folder (hf:/path/to/model)"
            ) from e
    return Path(snapshot_download(repo, revision=revision, cache_dir=cache))


@contextmanager
def quiet_transformers() -> Iterator[None]:
    """Silence transformers' load report and progress bars (another tower's keys are expected
    extras)."""
    hf_logging = require("transformers.utils.logging")
    level, bar = hf_logging.get_verbosity(), hf_logging.is_progress_bar_enabled()
    hf_logging.set_verbosity_error()
    hf_logging.disable_progress_bar()
    try:
        yield
    finally:
        hf_logging.set_verbosity(level)
        if bar:
            hf_logging.enable_progress_bar()


def load_tower(cls: type[M], directory: Path) -> M:
    """``cls.from_pretrained(directory, local_files_only=True)`` (one tower of a two-tower folder
    included), refusing missing or mismatched weights with a ValueError naming the folder.

    A two-tower folder (CLIP, CLAP) keeps ``projection_dim`` at its top level; it is copied into
    the tower's config, since transformers would otherwise re-initialise the projection at its
    default size."""
    model_weight_files(directory)
    try:
        with quiet_transformers():
            config_class = getattr(cls, "config_class", None) or require("transformers", "AutoConfig")
            config = config_class.from_pretrained(str(directory), local_files_only=True)
            top = json.loads((directory / "config.json").read_text(encoding="utf-8"))
            if top.get("model_type") != config.model_type and "projection_dim" in top \
                    and hasattr(config, "projection_dim"):
                config.projection_dim = top["projection_dim"]
            model, info = cls.from_pretrained(str(directory), config=config, local_files_only=True,
                                              output_loading_info=True)
    except Exception as e:
        raise ValueError(f"cannot load {cls.__name__} from {directory} (corrupt or incompatible files?): {e}") from e
    bad = [str(k) for k in info.get("missing_keys", [])] + [str(k) for k in info.get("mismatched_keys", [])]
    if bad:
        raise ValueError(f"{directory}: weights do not fit {cls.__name__} (missing or mismatched: {bad[:5]})")
    return model


def load_processor(kind: str, directory: Path) -> Any:
    """The folder's own ``AutoImageProcessor`` / ``AutoFeatureExtractor`` / ``AutoTokenizer``
    (``kind`` "image", "audio", "text"), from local files only."""
    name = {"image": "AutoImageProcessor", "audio": "AutoFeatureExtractor", "text": "AutoTokenizer"}[kind]
    auto = require("transformers", name)
    try:
        with quiet_transformers():
            return auto.from_pretrained(str(directory), local_files_only=True)
    except Exception as e:
        raise ValueError(f"{directory}: no usable {kind} preprocessing ({name}: {e}); a model folder carries its "
                         "processor files (preprocessor_config.json, tokenizer files) beside config.json") from e
