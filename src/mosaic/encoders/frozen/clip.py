"""CLIP ViT-B/32 image tower (512-d projected embedding) through transformers, from local files
only.

Weights: a Hugging Face-format directory (``config.json`` +
``model.safetensors``/``pytorch_model.bin``; a full ``CLIPModel`` checkpoint such as
``openai/clip-vit-base-patch32`` or a vision-only one), given as ``path=``, or
``$MOSAIC_CLIP_PATH``, else the Hugging Face cache entry of ``model_id`` — always with
``local_files_only``. Preprocessing is CLIP's: shorter side to 224 (bicubic, antialiased), centre
crop 224, CLIP mean/std. """

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch

from mosaic.encoders.batching import image_batch, place, resize_center_crop, run_batched
from mosaic.encoders.weights import sha256_of_files, sha256_of_state_dict

MODEL_ID = "openai/clip-vit-base-patch32"
PATH_ENV = "MOSAIC_CLIP_PATH"
IMAGE_SIZE = 224
M = TypeVar("M")
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


def resolve_clip_dir(path: str | Path | None = None, model_id: str = MODEL_ID,
                     cache_dir: str | Path | None = None) -> Path:
    """The local CLIP directory: ``path``, else ``$MOSAIC_CLIP_PATH``, else ``model_id`` in the HF
    cache."""
    path = path or os.environ.get(PATH_ENV)
    if path:
        p = Path(path)
        if not (p / "config.json").is_file():
            raise FileNotFoundError(
                f"no CLIP weights in {p}: expected a Hugging Face-format directory with config.json and "
                "model.safetensors (or pytorch_model.bin), e.g. a copy of openai/clip-vit-base-patch32"
            )
        return p
    from huggingface_hub import snapshot_download

    try:
        return Path(snapshot_download(model_id, cache_dir=cache_dir, local_files_only=True))
    except Exception as e:  # LocalEntryNotFoundError and friends: the model is not in the local cache
        where = cache_dir or os.environ.get("HF_HUB_CACHE") or "the Hugging Face cache (~/.cache/huggingface/hub)"
        raise FileNotFoundError(
            f"CLIP weights for {model_id!r} not found locally (looked in {where}; nothing is downloaded). "
            f"Put a Hugging Face-format copy of {model_id} (config.json, model.safetensors, tokenizer files) "
            f"in a directory and pass path=DIR or set ${PATH_ENV}=DIR, or place it in the Hugging Face cache "
            f"(e.g. `huggingface-cli download {model_id}` on a machine with internet, then copy the cache)."
        ) from e


def weight_files(directory: Path) -> list[Path]:
    """The weight files transformers loads from ``directory`` (safetensors preferred over
    ``.bin``)."""
    files = sorted(directory.glob("*.safetensors")) or sorted(directory.glob("pytorch_model*.bin"))
    if not files:
        raise FileNotFoundError(f"no model.safetensors or pytorch_model.bin in {directory}")
    return files


@contextmanager
def _quiet_transformers() -> Iterator[None]:
    """Silence transformers' load report and progress bar (the other tower's keys are expected
    extras)."""
    from transformers.utils import logging as hf_logging

    level, bar = hf_logging.get_verbosity(), hf_logging.is_progress_bar_enabled()
    hf_logging.set_verbosity_error()
    hf_logging.disable_progress_bar()
    try:
        yield
    finally:
        hf_logging.set_verbosity(level)
        if bar:
            hf_logging.enable_progress_bar()


def load_pretrained(cls: type[M], directory: Path) -> M:
    """``cls.from_pretrained(directory, local_files_only=True)``, refusing missing or mismatched
    weights.

    A full ``CLIPModel`` directory keeps ``projection_dim`` at its top level; it is copied into the
    tower's config, since transformers would otherwise re-initialise the projection at its default
    size. """
    weight_files(directory)
    try:
        with _quiet_transformers():
            config = cls.config_class.from_pretrained(str(directory), local_files_only=True)
            top = json.loads((directory / "config.json").read_text(encoding="utf-8"))
            if top.get("model_type") == "clip" and "projection_dim" in top:
                config.projection_dim = top["projection_dim"]
            model, info = cls.from_pretrained(str(directory), config=config, local_files_only=True,
                                              output_loading_info=True)
    except Exception as e:
        raise ValueError(f"cannot load {cls.__name__} from {directory} (corrupt or incompatible files?): {e}") from e
    bad = [str(k) for k in info.get("missing_keys", [])] + [str(k) for k in info.get("mismatched_keys", [])]
    if bad:
        raise ValueError(f"{directory}: weights do not fit {cls.__name__} (missing or mismatched: {bad[:5]})")
    return model


class ClipVisionEncoder:
    """Frozen CLIP image tower: RGB frames -> projected image embeddings ``(N, 512)`` (not
    normalised)."""

    id = "clip-vit-b32"
    modality = "vision"
    input_size = IMAGE_SIZE  # frames are decoded to this shorter side (the resize preprocess makes)

    def __init__(self, path: str | Path | None = None, model_id: str = MODEL_ID, cache_dir: str | Path | None = None,
                 random_init: bool = False, seed: int = 0, batch_size: int = 32,
                 device: str = "cpu", half: bool = False) -> None:
        from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

        if random_init:  # tests and demos: the true ViT-B/32 architecture (config defaults), seeded random weights
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                self.model = CLIPVisionModelWithProjection(CLIPVisionConfig())
            self.weights_path = None
            self.weights_hash = sha256_of_state_dict(self.model.state_dict())
        else:
            directory = resolve_clip_dir(path, model_id, cache_dir)
            files = weight_files(directory)
            self.model = load_pretrained(CLIPVisionModelWithProjection, directory)
            self.weights_path = directory
            self.weights_hash = sha256_of_files(files)
        self.model.eval().requires_grad_(False)
        self.device, self.half = place(self.model, device, half)
        self.dim = int(self.model.config.projection_dim)
        self.batch_size = batch_size
        self._mean = torch.tensor(CLIP_MEAN).view(1, 3, 1, 1)
        self._std = torch.tensor(CLIP_STD).view(1, 3, 1, 1)

    def preprocess(self, x: np.ndarray) -> np.ndarray:
        """RGB frames ``(H, W, 3)``/``(N, H, W, 3)`` (uint8, or float 0-1) -> ``(N, 3, 224, 224)``
        float32."""
        t = resize_center_crop(image_batch(x), IMAGE_SIZE, "bicubic")
        return ((t - self._mean) / self._std).numpy().astype(np.float32)

    def _embed(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(pixel_values=x).image_embeds

    def encode(self, batch: np.ndarray) -> np.ndarray:
        """``(N, 3, 224, 224)`` preprocessed frames -> ``(N, 512)`` float32."""
        return run_batched(self._embed, batch, self.batch_size, self.device, self.half)
