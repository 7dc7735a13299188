"""The protocol of frozen pretrained encoders (image, audio); they are registered in
``mosaic.registry``.

A frozen encoder runs once per frame / clip, ahead of training; its outputs are cached on disk keyed
by ``id``, ``weights_hash`` and the preprocessing parameters, so an epoch costs only the trainable
parts. """

from __future__ import annotations

import inspect
from typing import Protocol

import numpy as np


class FrozenEncoder(Protocol):
    """``encode`` maps a batch of preprocessed inputs to ``(N, dim)`` float32 embeddings."""

    id: str  # e.g. "efficientnet-lite0"
    modality: str  # "vision" or "audio"
    dim: int
    weights_hash: str  # sha256 (prefix) of the weights actually loaded

    def preprocess(self, x: np.ndarray, **params) -> np.ndarray: ...

    def encode(self, batch: np.ndarray) -> np.ndarray: ...


def load_frozen_encoder(name: str, modality: str, device: str = "cpu", half: bool = False,
                        hub: dict | None = None, **options) -> FrozenEncoder:
    """The registered frozen encoder ``name`` (a family member such as ``hf:org/name`` included),
    checked to encode ``modality`` ("vision" or "audio").

    ``device`` / ``half`` reach the encoders that take them (every built-in one); an encoder
    registered without them runs where it chooses. ``hub`` (``mosaic.encoders.hub.hub_options``:
    ``allow_download``, the Hub ``cache_dir``) likewise, below ``options``. """
    from mosaic.encoders.hub import with_hub_options
    from mosaic.registry import FROZEN_ENCODERS

    cls = FROZEN_ENCODERS.get(name)
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):  # a builtin or C callable: no signature to read
        params = {}
    placement = {k: v for k, v in (("device", device), ("half", half)) if k in params}
    enc = FROZEN_ENCODERS.create(name, **placement, **with_hub_options(cls, options, hub))
    if enc.modality != modality:
        raise ValueError(f"frozen encoder {name!r} encodes {enc.modality}, not {modality}")
    return enc
