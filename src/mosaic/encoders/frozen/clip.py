"""CLIP ViT-B/32 image tower (512-d projected embedding) through transformers, from local files
only.

Weights: a Hugging Face-format directory (``config.json`` +
``model.safetensors``/``pytorch_model.bin``; a full ``CLIPModel`` checkpoint such as
``openai/clip-vit-base-patch32`` or a vision-only one), given as ``path=``, or
``$MOSAIC_CLIP_PATH``, else the Hugging Face cache entry of ``model_id`` — always with
``local_files_only``. Preprocessing is transformers' ``CLIPImageProcessor`` (PIL backend, the
checkpoint's defaults), pixel for pixel: shorter side to 224 (PIL bicubic), the centre 224 square
(floored offsets), CLIP mean/std. """

from __future__ import annotations

import os
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch

from mosaic.encoders.batching import pil_resize_center_crop, place, run_batched
from mosaic.encoders.hub import snapshot_of
from mosaic.encoders.weights import sha256_of_state_dict, weights_hash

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
    from mosaic.encoders.hub import require

    snapshot_download = require("huggingface_hub", "snapshot_download")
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


def load_pretrained(cls: type[M], directory: Path) -> M:
    """``cls.from_pretrained(directory, local_files_only=True)``, refusing missing or mismatched
    weights (``mosaic.encoders.hub.load_tower``: a full ``CLIPModel`` folder's top-level
    ``projection_dim`` is copied into the tower's config)."""
    from mosaic.encoders.hub import load_tower

    return load_tower(cls, directory)


class ClipVisionEncoder:
    """Frozen CLIP image tower: RGB frames -> projected image embeddings ``(N, 512)`` (not
    normalised)."""

    id = "clip-vit-b32"
    modality = "vision"
    front_end = "pil-bicubic-floor-crop"  # in the feature cache keys: features of another front end are not reused
    input_size = IMAGE_SIZE  # frames are decoded to this shorter side (the resize preprocess makes)

    def __init__(self, path: str | Path | None = None, model_id: str = MODEL_ID, cache_dir: str | Path | None = None,
                 random_init: bool = False, seed: int = 0, batch_size: int = 32,
                 device: str = "cpu", half: bool = False) -> None:
        from mosaic.encoders.hub import require

        transformers = require("transformers")
        CLIPVisionConfig, CLIPVisionModelWithProjection = (transformers.CLIPVisionConfig,  # noqa: N806
                                                           transformers.CLIPVisionModelWithProjection)
        if random_init:  # tests and demos: the true ViT-B/32 architecture (config defaults), seeded random weights
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                self.model = CLIPVisionModelWithProjection(CLIPVisionConfig())
            self.weights_path = None
            self.revision = None
            self.weights_hash = sha256_of_state_dict(self.model.state_dict())
        else:
            directory = resolve_clip_dir(path, model_id, cache_dir)
            files = weight_files(directory)
            self.model = load_pretrained(CLIPVisionModelWithProjection, directory)
            self.weights_path = directory
            self.revision = snapshot_of(directory)[1]  # the commit, when read from the Hub cache
            self.weights_hash = weights_hash(files)
        self.model.eval().requires_grad_(False)
        self.device, self.half = place(self.model, device, half)
        self.dim = int(self.model.config.projection_dim)
        self.batch_size = batch_size
        self._mean = torch.tensor(CLIP_MEAN).view(1, 3, 1, 1)
        self._std = torch.tensor(CLIP_STD).view(1, 3, 1, 1)

    def preprocess(self, x: np.ndarray) -> np.ndarray:
        """RGB frames ``(H, W, 3)``/``(N, H, W, 3)`` (uint8, or float 0-1) -> ``(N, 3, 224, 224)``
        float32."""
        t = pil_resize_center_crop(x, IMAGE_SIZE, "bicubic", crop="floor")
        return ((t - self._mean) / self._std).numpy().astype(np.float32)

    def _embed(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(pixel_values=x).image_embeds

    def encode(self, batch: np.ndarray) -> np.ndarray:
        """``(N, 3, 224, 224)`` preprocessed frames -> ``(N, 512)`` float32."""
        return run_batched(self._embed, batch, self.batch_size, self.device, self.half)
