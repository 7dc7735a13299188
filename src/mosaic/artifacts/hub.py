"""Bundles on the Hugging Face Hub: a bundle saved as a folder of exactly its files
(:func:`save_pretrained`) and found by folder or by Hub repository (:func:`resolve_bundle`, through
``huggingface_hub.snapshot_download`` and its cache); ``mosaic.artifacts.publish.push`` uploads one.

Nothing here changes the process environment: offline use is ``local_files_only=True`` (the cache
only), the cache folder ``cache_dir``, both passed to ``huggingface_hub`` as arguments. """

from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Any

from mosaic.artifacts.checks import UNIT_FILES
from mosaic.io import read_json, write_text

#: a Hub repository id: ``user/repo`` (no folder of that name here)
REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*/[A-Za-z0-9_.-]+$")
#: the files of a bundle, as ``snapshot_download``'s ``allow_patterns``
BUNDLE_PATTERNS = ["bundle.json", "README.md", *(f"*/{f}" for f in UNIT_FILES), "*/README.md"]


def _expected(model: Any) -> list[str]:
    return ["bundle.json", "README.md", *(f"{b}/{f}" for b in model.behaviors for f in (*UNIT_FILES, "README.md"))]


def bundle_files(model: Any) -> list[str]:
    """The files of a loaded bundle (``mosaic.artifacts.Model``), relative to its folder:
    ``bundle.json``, the card ``README.md``, and each behavior's unit files and card (those
    there)."""
    return [f for f in _expected(model) if (model.path / f).is_file()]


def _card_of(model: Any) -> str:
    """The bundle's card: its own ``README.md``, else one written from ``bundle.json`` and the unit
    configs (no results: an export of an older mosaic)."""
    own = model.path / "README.md"
    if own.is_file():
        return own.read_text(encoding="utf-8")
    from mosaic.artifacts.card import bundle_card

    return bundle_card(model.doc, {b: read_json(model.path / b / "config.json") for b in model.behaviors}, [])


def save_pretrained(model: Any, out: str | Path) -> Path:
    """Write ``model``'s bundle to the folder ``out``: its files and nothing else (no caches, no
    locks), with a model card ``README.md``; staged beside ``out`` and renamed into place under the
    export lock, as ``mosaic export`` writes (a bundle already at ``out`` is replaced, any other
    folder refused).

    Args:
        model: a loaded bundle (``mosaic.load_model``).
        out: the folder to write; not the bundle's own.

    Returns:
        ``out``; it loads back with ``mosaic.load_model(out)`` (checked before it replaces anything).
    """
    from mosaic.artifacts.export import _export_lock, _replace_folder, _staging

    target = Path(out).absolute()
    if target.resolve() == model.path.resolve():
        raise ValueError(f"{out} is the bundle's own folder; save it to another folder")
    card = _card_of(model)
    with _export_lock(target), _staging(target) as stage:
        write_text(stage / "README.md", card)
        for rel in bundle_files(model):
            if rel != "README.md":
                (stage / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(model.path / rel, stage / rel)
        type(model)(stage)  # the copy is a whole bundle before it replaces anything
        _replace_folder(stage, target)
    return Path(out)


def resolve_bundle(name: str | Path, revision: str | None = None, cache_dir: str | Path | None = None,
                   local_files_only: bool = False, token: str | bool | None = None) -> Path:
    """The folder of the bundle ``name``: a local folder, else the Hub repository ``user/repo``'s
    snapshot (downloaded into the Hub cache unless ``local_files_only``; only the bundle's files).

    Args:
        name: a folder, or a Hub repository id.
        revision: a branch, tag or commit of the repository (None: ``main``); not for a folder.
        cache_dir: the Hub cache (None: ``huggingface_hub``'s default, ``~/.cache/huggingface/hub``).
        local_files_only: use the cache only (offline).
        token: passed to ``huggingface_hub`` (None: its default login).

    Raises:
        FileNotFoundError: neither a folder nor a repository found (the message names both).
    """
    path = Path(name)
    if path.exists():
        if revision is not None:
            raise ValueError(f"{name} is a local folder; revision applies to a Hub repository")
        return path
    if not REPO_ID.match(str(name)):
        raise FileNotFoundError(f"no model folder {name} (nor a Hub repository id: user/repo)")
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError

    where = f"the Hub cache {cache_dir}" if cache_dir else "the Hub cache"
    try:
        return Path(snapshot_download(str(name), revision=revision, cache_dir=cache_dir, token=token,
                                      local_files_only=local_files_only, allow_patterns=BUNDLE_PATTERNS))
    except LocalEntryNotFoundError:
        how = "; allow downloads (local_files_only=False)" if local_files_only else " and the Hub is not reachable"
        raise FileNotFoundError(f"{name}: no folder of that name here, and revision {revision or 'main'} of the Hub "
                                f"repository {name} is not in {where}{how}") from None
    except HfHubHTTPError as e:  # RepositoryNotFoundError, RevisionNotFoundError, gated, ...
        raise FileNotFoundError(f"{name}: no folder of that name here, and the Hub refused the repository "
                                f"(revision {revision or 'main'}): {' '.join(str(e).split())[:200]}") from None
