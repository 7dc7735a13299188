"""Fusions of modality tokens ``(B, M, D)`` into one vector, behind one interface.

Registered in ``mosaic.registry.FUSIONS``; a fusion is built as ``cls(n_tokens, dim, **ModelConfig.fusion_options)``
and exposes ``out_dim``. Register your own with ``FUSIONS.register("name", MyFusion)``.
"""

from __future__ import annotations

import torch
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
    """Multi-head self-attention over the modality tokens with a residual, then concatenation (MOSAIC)."""

    def __init__(self, n_tokens: int, dim: int, heads: int = 4, dropout: float = 0.0) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"token dim {dim} is not divisible by {heads} heads")
        self.attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.norm = nn.LayerNorm(dim)
        self.out_dim = n_tokens * dim

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        # need_weights=True keeps the explicit (bmm + softmax) path, which torch.func.vmap batches; the fused
        # scaled_dot_product_attention kernel has no batching rule and falls back to a slow per-model loop.
        attended, _ = self.attn(tokens, tokens, tokens, need_weights=True)
        return self.norm(tokens + attended).flatten(1)

    @torch.no_grad()
    def attention_weights(self, tokens: torch.Tensor) -> torch.Tensor:
        """``(B, M, M)`` attention of each modality token over the others (averaged over heads)."""
        return self.attn(tokens, tokens, tokens, need_weights=True)[1]
