"""``mosaic push``: a bundle uploaded to a Hugging Face Hub model repository with
``HfApi.upload_folder``, exactly its files (``mosaic.artifacts.hub.bundle_files``)."""

from __future__ import annotations

import glob
import tempfile
from pathlib import Path
from typing import Any

from mosaic.artifacts.hub import REPO_ID, bundle_files, save_pretrained
from mosaic.artifacts.model import Model
from mosaic.io import write_text


def push(source: str | Path, repo_id: str, *, api: Any = None, revision: str | None = None,
         private: bool | None = None, commit_message: str | None = None, method: str | None = None,
         fold: int | None = None, token: str | bool | None = None) -> Any:
    """Upload a bundle to the Hub repository ``repo_id``: exactly its files (:func:`bundle_files`).

    Args:
        source: a bundle folder, or a run directory (its ``method``'s models of ``fold`` are exported
            first, as ``mosaic export`` does).
        repo_id: ``user/repo``; created if missing (``private`` as given, else the Hub's default).
        api: an ``huggingface_hub.HfApi`` (None: ``HfApi(token=token)``): anything with its
            ``create_repo``, ``create_branch`` and ``upload_folder``.
        revision: the branch to commit to (created from ``main`` if missing; None: ``main``).
        commit_message: None: "Upload mosaic model METHOD (BEHAVIORS)".

    Returns:
        What ``upload_folder`` returns (a ``CommitInfo``).
    """
    if not REPO_ID.match(repo_id):
        raise ValueError(f"{repo_id!r:.80} is not a Hub repository id (user/repo)")
    src = Path(source)
    with tempfile.TemporaryDirectory(prefix="mosaic-push-") as tmp:
        if (src / "bundle.json").is_file():
            model = Model(src)
        elif (src / "config.json").is_file():
            from mosaic.artifacts.export import export_model

            model = Model(export_model(src, Path(tmp) / "export", method, fold))
        else:
            raise FileNotFoundError(f"{src} is neither a model folder (bundle.json) nor a run directory (config.json)")
        staged = Model(save_pretrained(model, Path(tmp) / "bundle"))
        card = staged.path / "README.md"  # the card's example loads this repository
        text = card.read_text(encoding="utf-8")
        write_text(card, text.replace('load_model("USER/REPO")', f'load_model("{repo_id}")'))
        if api is None:
            from huggingface_hub import HfApi

            api = HfApi(token=token)
        api.create_repo(repo_id, private=private, exist_ok=True, repo_type="model")
        if revision is not None:
            api.create_branch(repo_id, branch=revision, exist_ok=True, repo_type="model")
        message = commit_message or f"Upload mosaic model {model.method} ({', '.join(model.behaviors)})"
        return api.upload_folder(repo_id=repo_id, folder_path=str(staged.path), repo_type="model", revision=revision,
                                 commit_message=message,
                                 allow_patterns=[glob.escape(f) for f in bundle_files(staged)])
