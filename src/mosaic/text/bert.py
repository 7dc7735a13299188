"""A sentence-transformers BERT folder (e.g. all-MiniLM-L6-v2) run without ``transformers``.

``import transformers`` (which sentence-transformers needs) takes about 6 s of one core before the
first text is embedded, as long as embedding a thousand CY101 descriptions, on every run whose texts
are not all cached yet. This module reads the same folder with ``tokenizers`` and ``safetensors``
and runs the same arithmetic: embeddings, ``num_hidden_layers`` post-LayerNorm encoder layers
(scaled dot-product attention over the unpadded tokens), mean pooling over the attention mask, L2
normalisation. Texts are batched as sentence-transformers batches them (longest first,
``batch_size`` a batch, padded to the batch's longest), and every embedding comes out as
sentence-transformers' to within 1e-6 (tested; 3e-8 at most on 3,000 CY101 texts, less than
sentence- transformers' own embeddings of a text differ between thread counts), so embeddings cached
by either serve the other.

Only folders this describes are read here (``BertFolder.supports``): a ``BertModel`` with absolute
positions, mean pooling, a ``Normalize`` module and no lower-casing by sentence-transformers; any
other folder goes through sentence-transformers itself. """

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mosaic.devices import to_host


def _read(path: Path) -> dict | list:
    return json.loads(path.read_text())


class BertFolder:
    """What a sentence-transformers folder declares, and whether this module runs it."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.config = _read(self.path / "config.json")
        self.modules = [m.get("type", "") for m in _read(self.path / "modules.json")]
        st_config = self.path / "sentence_bert_config.json"
        st = _read(st_config) if st_config.exists() else {}
        self.max_seq_length = int(st.get("max_seq_length") or self.config["max_position_embeddings"])
        self.lower_case = bool(st.get("do_lower_case", False))
        pooling = self.path / "1_Pooling" / "config.json"
        self.pooling = _read(pooling) if pooling.exists() else {}

    def supports(self) -> bool:
        c, p = self.config, self.pooling
        mean_only = p.get("pooling_mode_mean_tokens") and not any(
            v for k, v in p.items() if k.startswith("pooling_mode_") and k != "pooling_mode_mean_tokens")
        return (c.get("model_type") == "bert" and c.get("position_embedding_type", "absolute") == "absolute"
                and c.get("hidden_act") == "gelu" and bool(mean_only) and not self.lower_case
                and self.modules == ["sentence_transformers.models.Transformer", "sentence_transformers.models.Pooling",
                                     "sentence_transformers.models.Normalize"]
                and (self.path / "model.safetensors").exists() and (self.path / "tokenizer.json").exists())


class _Layer(nn.Module):
    def __init__(self, d: int, heads: int, ff: int, eps: float) -> None:
        super().__init__()
        self.heads = heads
        self.query, self.key, self.value = nn.Linear(d, d), nn.Linear(d, d), nn.Linear(d, d)
        self.attn_out, self.attn_norm = nn.Linear(d, d), nn.LayerNorm(d, eps=eps)
        self.ff_in, self.ff_out, self.ff_norm = nn.Linear(d, ff), nn.Linear(ff, d), nn.LayerNorm(d, eps=eps)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        b, n, d = x.shape
        h = self.heads
        q, k, v = (f(x).view(b, n, h, d // h).transpose(1, 2) for f in (self.query, self.key, self.value))
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, scale=(d // h) ** -0.5)
        x = self.attn_norm(self.attn_out(a.transpose(1, 2).reshape(b, n, d).contiguous()) + x)
        return self.ff_norm(self.ff_out(F.gelu(self.ff_in(x))) + x)


class BertSentenceModel(nn.Module):
    """BERT's encoder with mean pooling; parameters named as in ``transformers``' ``BertModel``
    (``load``)."""

    def __init__(self, config: dict) -> None:
        super().__init__()
        d, eps = config["hidden_size"], config["layer_norm_eps"]
        self.word = nn.Embedding(config["vocab_size"], d)
        self.position = nn.Embedding(config["max_position_embeddings"], d)
        self.token_type = nn.Embedding(config["type_vocab_size"], d)
        self.norm = nn.LayerNorm(d, eps=eps)
        self.layers = nn.ModuleList(_Layer(d, config["num_attention_heads"], config["intermediate_size"], eps)
                                    for _ in range(config["num_hidden_layers"]))

    def forward(self, ids: torch.Tensor, types: torch.Tensor, attention: torch.Tensor, padded: bool) -> torch.Tensor:
        """``(B, dim)`` mean-pooled token embeddings (not normalised) of ``ids`` ``(B, L)``;
        ``padded``: whether any row of ``attention`` has a 0 (known on the host when the batch is
        built: no device-to-host copy)."""
        n = ids.shape[1]
        x = self.norm(self.word(ids) + self.token_type(types) + self.position.weight[:n])
        # no padding in the batch: no mask (as transformers drops it); else each query sees the
        # unpadded keys
        mask = attention.bool()[:, None, None, :].expand(-1, 1, n, n) if padded else None
        for layer in self.layers:
            x = layer(x, mask)
        m = attention.unsqueeze(-1).to(x.dtype)
        return (x * m).sum(1) / m.sum(1).clamp(min=1e-9)

    def load(self, path: Path) -> BertSentenceModel:
        """Weights from ``model.safetensors`` (tensors only, no code), mapped from ``BertModel``'s
        names."""
        from safetensors.torch import load_file

        raw = load_file(str(path))
        raw = {k.removeprefix("bert."): v for k, v in raw.items()}
        names = {"word.weight": "embeddings.word_embeddings.weight",
                 "position.weight": "embeddings.position_embeddings.weight",
                 "token_type.weight": "embeddings.token_type_embeddings.weight",
                 "norm.weight": "embeddings.LayerNorm.weight", "norm.bias": "embeddings.LayerNorm.bias"}
        parts = {"query": "attention.self.query", "key": "attention.self.key", "value": "attention.self.value",
                 "attn_out": "attention.output.dense", "attn_norm": "attention.output.LayerNorm",
                 "ff_in": "intermediate.dense", "ff_out": "output.dense", "ff_norm": "output.LayerNorm"}
        for i in range(len(self.layers)):
            for ours, theirs in parts.items():
                for p in ("weight", "bias"):
                    names[f"layers.{i}.{ours}.{p}"] = f"encoder.layer.{i}.{theirs}.{p}"
        missing = [theirs for theirs in names.values() if theirs not in raw]
        if missing:
            raise ValueError(f"{path}: not a BERT checkpoint of this shape (no {missing[0]})")
        self.load_state_dict({ours: raw[theirs] for ours, theirs in names.items()})
        return self.eval()


class BertSentenceEncoder:
    """Embeds texts with a ``BertFolder`` that ``supports()`` it, batched as sentence-transformers
    batches them."""

    def __init__(self, path: str | Path, batch_size: int = 256, device: str | torch.device = "cpu") -> None:
        from tokenizers import Tokenizer

        folder = BertFolder(path)
        if not folder.supports():
            raise ValueError(f"{path}: not a BERT + mean pooling + Normalize sentence-transformers folder")
        self.tokenizer = Tokenizer.from_file(str(folder.path / "tokenizer.json"))
        self.tokenizer.no_padding()
        self.tokenizer.enable_truncation(folder.max_seq_length)
        self.pad_id = int(folder.config.get("pad_token_id", 0))
        self.device = torch.device(device)
        self.model = BertSentenceModel(folder.config).load(folder.path / "model.safetensors").to(self.device)
        self.batch_size = batch_size
        self.dim = int(folder.config["hidden_size"])

    def _batch(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, bool]:
        """Token ids, token types and attention mask ``(B, longest)`` on the device, and whether any
        is padded."""
        enc = self.tokenizer.encode_batch(texts)
        lengths = [len(e.ids) for e in enc]
        ids = np.full((len(enc), max(lengths)), self.pad_id, np.int64)
        types, attention = np.zeros_like(ids), np.zeros_like(ids)
        for i, e in enumerate(enc):
            ids[i, :lengths[i]], types[i, :lengths[i]], attention[i, :lengths[i]] = e.ids, e.type_ids, 1
        tensors = (torch.from_numpy(a).to(self.device) for a in (ids, types, attention))
        return (*tensors, min(lengths) < max(lengths))

    @torch.inference_mode()
    def encode(self, texts: list[str]) -> np.ndarray:
        """``(len(texts), dim)`` float32, L2-normalised, in the order given."""
        # longest first, so batches pad little: numpy's default sort, as sentence-transformers sorts
        # (equal lengths then fall into the same batches, with the same padding)
        order = np.argsort([-len(t) for t in texts])
        out = np.zeros((len(texts), self.dim), np.float32)
        for i in range(0, len(texts), self.batch_size):
            idx = order[i:i + self.batch_size]
            emb = F.normalize(self.model(*self._batch([texts[j] for j in idx])), p=2, dim=1)
            out[idx] = to_host(emb)
        return out
