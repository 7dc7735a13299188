"""Fusions of modality tokens ``(B, M, D)`` into one vector, behind one interface.

Registered in ``mosaic.registry.FUSIONS``; a fusion is built as ``cls(n_tokens, dim,
**ModelConfig.fusion_options)`` and exposes ``out_dim``. Register your own with
``FUSIONS.register("name", MyFusion)``. """

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Fusion(nn.Module):
    """Base: ``forward(tokens (B, M, D)) -> (B, out_dim)``."""

    out_dim: int


class ConcatFusion(Fusion):
    """Concatenate the tokens (the paper's MOSAIC w/o self-attention ablation)."""

    def __init__(self, n_tokens: int, dim: int, **_) -> None:
        super().__init__()
        self.out_dim = n_tokens * dim

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return tokens.flatten(1)


class AttentionFusion(Fusion):
    """Multi-head self-attention over the modality tokens with a residual, then concatenation
    (MOSAIC)."""

    def __init__(self, n_tokens: int, dim: int, heads: int = 4, dropout: float = 0.0) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"token dim {dim} is not divisible by {heads} heads")
        self.attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.norm = nn.LayerNorm(dim)
        self.out_dim = n_tokens * dim

    def _attend(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``nn.MultiheadAttention``'s self-attention written out (same parameters, same forward
        values): one packed projection, per-head scaled dot products, softmax, the output
        projection. Written out because under ``torch.func.vmap`` (the trainer's stacked models) the
        module's own path is about 1.5x slower (it repacks q, k and v, and averages the weights),
        and its fused kernel has no batching rule at all."""
        a = self.attn
        b, m, d = tokens.shape
        h = a.num_heads
        q, k, v = F.linear(tokens, a.in_proj_weight, a.in_proj_bias).chunk(3, dim=-1)
        q, k, v = (t.reshape(b, m, h, d // h).transpose(1, 2) for t in (q, k, v))  # (B, heads, M, d / heads)
        w = torch.softmax((q * math.sqrt(1.0 / (d // h))) @ k.transpose(-2, -1), dim=-1)
        out = F.dropout(w, a.dropout, self.training) @ v
        return F.linear(out.transpose(1, 2).reshape(b, m, d), a.out_proj.weight, a.out_proj.bias), w

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        attended, _ = self._attend(tokens)
        return self.norm(tokens + attended).flatten(1)

    @torch.no_grad()
    def attention_weights(self, tokens: torch.Tensor) -> torch.Tensor:
        """``(B, M, M)`` attention of each modality token over the others (averaged over heads)."""
        return self._attend(tokens)[1].mean(1)
