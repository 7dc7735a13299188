"""``hf:<repo id or folder>``: transformers image and audio models as frozen encoders (the
``FROZEN_ENCODERS`` family ``hf``).

The architecture is read from the folder's ``config.json``: a CLIP image tower
(``CLIPVisionModelWithProjection``: the projected ``image_embeds``), a CLAP audio tower
(``ClapAudioModelWithProjection``: ``audio_embeds``), an Audio Spectrogram Transformer
(``ASTModel``: ``pooler_output``), a wav2vec2-style speech model (``AutoModel``: the last hidden
states averaged over time), or any other image backbone (``AutoModel``: ``pooler_output``,
flattened). Each is preprocessed by the folder's own ``AutoImageProcessor`` /
``AutoFeatureExtractor``, at the feature extractor's sampling rate. Weights are read from the
folder, or the Hub cache (``mosaic.encoders.hub.resolve_model``); nothing is downloaded unless
``allow_download``.

Two choices make the features a function of the recording alone: image frames given as floats
(0-1) are rounded to 8 bits before the processor (recordings are 8-bit); a CLAP clip is cut to the
extractor's ``max_length_s`` before it (its random crop and random fusion flag never apply), and
the fusion flag ``is_longer`` is passed as False. """

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from mosaic.encoders.batching import audio_batch, image_batch, place, run_batched
from mosaic.encoders.hub import HubModel, load_processor, load_tower, require, resolve_model

CLIP_TYPES = ("clip", "clip_vision_model")
CLAP_TYPES = ("clap", "clap_audio_model")
AST_TYPES = ("audio-spectrogram-transformer",)
#: speech models whose last hidden states are averaged over time
SPEECH_TYPES = ("wav2vec2", "wav2vec2-conformer", "hubert", "wavlm", "data2vec-audio", "unispeech", "unispeech-sat")


def hf_frozen_encoder(ref: str, revision: str | None = None, cache_dir: str | Path | None = None,
                      allow_download: bool = False, path: str | Path | None = None, batch_size: int = 16,
                      device: str = "cpu", half: bool = False) -> HFImageEncoder | HFAudioEncoder:
    """The frozen encoder of ``hf:<ref>``: an image or an audio encoder, by the folder's model type.

    Args:
        ref: a model folder or a Hub repo id. revision / cache_dir / allow_download / path: as
            ``mosaic.encoders.hub.resolve_model``. batch_size: inputs per forward pass. device /
            half: where it runs (float16 on a CUDA GPU when ``half``)."""
    hub = resolve_model(ref, revision, cache_dir, allow_download, path)
    model_type = hub.config().get("model_type")
    if model_type in CLAP_TYPES + AST_TYPES + SPEECH_TYPES:
        return HFAudioEncoder(hub, model_type, batch_size, device, half)
    return HFImageEncoder(hub, model_type, batch_size, device, half)


class _HFEncoder:
    """What the ``hf`` encoders share: identity (portable id, revision, weights hash) and
    inference."""

    modality = ""

    def __init__(self, hub: HubModel, model: torch.nn.Module, batch_size: int, device: str, half: bool) -> None:
        self.id = hub.portable_id
        self.revision = hub.revision
        self.weights_hash = hub.weights_hash
        self.weights_path = hub.directory
        self.model = model.eval().requires_grad_(False)
        self.device, self.half = place(self.model, device, half)
        self.batch_size = batch_size

    def _embed(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def encode(self, batch: np.ndarray) -> np.ndarray:
        """Preprocessed inputs ``(N, ...)`` -> ``(N, dim)`` float32."""
        return run_batched(self._embed, batch, self.batch_size, self.device, self.half)


class HFImageEncoder(_HFEncoder):
    """A transformers image model: RGB frames -> ``(N, dim)`` (CLIP: the projected embedding)."""

    modality = "vision"

    def __init__(self, hub: HubModel, model_type: str | None, batch_size: int = 16, device: str = "cpu",
                 half: bool = False) -> None:
        self.clip = model_type in CLIP_TYPES
        cls = require("transformers", "CLIPVisionModelWithProjection" if self.clip else "AutoModel")
        super().__init__(hub, load_tower(cls, hub.directory), batch_size, device, half)
        self.processor = load_processor("image", hub.directory)
        self.dim = int(self.model.config.projection_dim) if self.clip else self._probe_dim()

    def _probe_dim(self) -> int:
        probe = self.preprocess(np.zeros((1, 32, 32, 3), np.uint8))
        return int(self.encode(probe).shape[1])

    def preprocess(self, x: np.ndarray) -> np.ndarray:
        """RGB frames ``(H, W, 3)``/``(N, H, W, 3)`` (uint8, or float 0-1) -> the processor's
        ``pixel_values`` ``(N, 3, h, w)`` float32."""
        t = image_batch(x)  # checks the shape; (N, 3, H, W) float 0-1
        frames = (t.permute(0, 2, 3, 1).numpy() * 255.0).round().clip(0, 255).astype(np.uint8)
        out = self.processor(images=list(frames), return_tensors="np")["pixel_values"]
        return np.asarray(out, dtype=np.float32)

    def _embed(self, x: torch.Tensor) -> torch.Tensor:
        if self.clip:
            return self.model(pixel_values=x).image_embeds
        out = self.model(pixel_values=x)
        pooled = getattr(out, "pooler_output", None)
        if pooled is None:  # no pooler: the mean of the last hidden states over positions
            h = out.last_hidden_state
            pooled = h.mean(dim=1) if h.ndim == 3 else h.mean(dim=(2, 3))
        return pooled.reshape(pooled.shape[0], -1)


class HFAudioEncoder(_HFEncoder):
    """A transformers audio model: mono waveforms -> ``(N, dim)`` (CLAP: the projected embedding;
    AST: its pooled output; speech models: hidden states averaged over time)."""

    modality = "audio"

    def __init__(self, hub: HubModel, model_type: str, batch_size: int = 16, device: str = "cpu",
                 half: bool = False) -> None:
        self.kind = "clap" if model_type in CLAP_TYPES else "ast" if model_type in AST_TYPES else "speech"
        cls = require("transformers", {"clap": "ClapAudioModelWithProjection", "ast": "ASTModel",
                                       "speech": "AutoModel"}[self.kind])
        super().__init__(hub, load_tower(cls, hub.directory), batch_size, device, half)
        self.extractor = load_processor("audio", hub.directory)
        self.sample_rate = int(self.extractor.sampling_rate)
        self.key = "input_features" if self.kind == "clap" else "input_values"
        self.fusion = bool(getattr(self.model.config, "enable_fusion", False))
        config = self.model.config
        self.dim = int(config.projection_dim if self.kind == "clap" else config.hidden_size)

    def preprocess(self, x: np.ndarray, *, sample_rate: int) -> np.ndarray:
        """Mono ``(S,)``/``(N, S)`` waveforms at ``sample_rate`` Hz -> the feature extractor's
        input at its own rate (CLAP: clips cut to its ``max_length_s`` first)."""
        a = audio_batch(x, sample_rate, self.sample_rate)
        if self.kind == "clap":
            a = a[:, :int(self.extractor.nb_max_samples)]
        out = self.extractor(list(a), sampling_rate=self.sample_rate, return_tensors="np")
        return np.asarray(out[self.key], dtype=np.float32)

    def _embed(self, x: torch.Tensor) -> torch.Tensor:
        if self.kind == "clap":
            longer = torch.zeros((x.shape[0], 1), dtype=torch.bool, device=x.device) if self.fusion else None
            return self.model(input_features=x, is_longer=longer).audio_embeds
        out = self.model(input_values=x)
        return out.pooler_output if self.kind == "ast" else out.last_hidden_state.mean(dim=1)
