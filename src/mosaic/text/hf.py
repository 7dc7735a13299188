"""``hf:<repo id or folder>``: a transformers text model as the frozen text encoder (the
``TEXT_ENCODERS`` family ``hf``).

By the folder's ``config.json``: a CLIP text tower (``CLIPTextModelWithProjection``: the projected
``text_embeds``), a CLAP text tower (``ClapTextModelWithProjection``: ``text_embeds``), else any
``AutoModel`` text encoder (BERT, RoBERTa, MiniLM, ...) with its last hidden states averaged over
the attention mask, as a sentence-transformers mean-pooling model embeds. Texts are tokenised by
the folder's own tokenizer (a CLIP folder without tokenizer files gets CLIP's from the BPE file
shipped with mosaic); every embedding is L2-normalised. """

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from mosaic.devices import resolve_device, to_host
from mosaic.encoders.hub import HubModel, load_processor, load_tower, require, resolve_model
from mosaic.text.encoders import normalise

CLIP_TYPES = ("clip", "clip_text_model")
CLAP_TYPES = ("clap", "clap_text_model")
#: models whose positions start after the padding index (RoBERTa's offset of 2)
OFFSET_POSITIONS = ("clap", "clap_text_model", "roberta", "xlm-roberta", "camembert")


def hf_text_encoder(ref: str, revision: str | None = None, cache_dir: str | Path | None = None,
                    allow_download: bool = False, path: str | Path | None = None, batch_size: int = 64,
                    device: str = "cpu") -> HFTextEncoder:
    """The text encoder of ``hf:<ref>``; the arguments as ``mosaic.encoders.frozen.hf``'s."""
    return HFTextEncoder(resolve_model(ref, revision, cache_dir, allow_download, path), batch_size, device)


class HFTextEncoder:
    """Texts -> L2-normalised ``(N, dim)`` float32 embeddings of a transformers text model."""

    def __init__(self, hub: HubModel, batch_size: int = 64, device: str = "cpu") -> None:
        model_type = hub.config().get("model_type")
        self.kind = "clip" if model_type in CLIP_TYPES else "clap" if model_type in CLAP_TYPES else "mean"
        cls = require("transformers", {"clip": "CLIPTextModelWithProjection", "clap": "ClapTextModelWithProjection",
                                       "mean": "AutoModel"}[self.kind])
        self.model = load_tower(cls, hub.directory).eval().requires_grad_(False)
        self.tokenizer = self._tokenizer(hub.directory)
        config = self.model.config
        self.dim = int(config.projection_dim if self.kind != "mean" else config.hidden_size)
        limit = int(getattr(config, "max_position_embeddings", 512))
        limit -= 2 if model_type in OFFSET_POSITIONS else 0
        self.max_length = min(limit, int(getattr(self.tokenizer, "model_max_length", limit) or limit))
        self.id, self.revision, self.weights_hash = hub.portable_id, hub.revision, hub.weights_hash
        self.batch_size = batch_size
        self.device = resolve_device(device)
        self.model.to(self.device)

    def _tokenizer(self, directory: Path):
        if self.kind == "clip" and not any((directory / f).is_file() for f in ("tokenizer.json", "vocab.json")):
            from mosaic.text.clip import load_clip_tokenizer

            return load_clip_tokenizer(directory)
        return load_processor("text", directory)

    def _embed(self, texts: list[str]) -> torch.Tensor:
        tok = self.tokenizer(list(texts), padding=True, truncation=True, max_length=self.max_length,
                             return_tensors="pt")
        ids, mask = tok["input_ids"].to(self.device), tok["attention_mask"].to(self.device)
        if self.kind != "mean":
            return self.model(input_ids=ids, attention_mask=mask).text_embeds
        h = self.model(input_ids=ids, attention_mask=mask).last_hidden_state
        m = mask.unsqueeze(-1).to(h.dtype)
        return (h * m).sum(1) / m.sum(1).clamp(min=1e-9)

    def encode(self, texts: list[str]) -> np.ndarray:
        """``(len(texts), dim)`` float32, L2-normalised, in the order given."""
        if not texts:
            return np.zeros((0, self.dim), np.float32)
        with torch.inference_mode():
            out = [to_host(self._embed(texts[i:i + self.batch_size]).float())
                   for i in range(0, len(texts), self.batch_size)]
        return normalise(np.concatenate(out))
