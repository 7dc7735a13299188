"""The MOSAIC model: per-modality encoders -> fusion -> projection into the text embedding space."""

from __future__ import annotations

import torch
from torch import nn

from mosaic.config import ModelConfig
from mosaic.encoders.trainable.mlp import default_encoder_for
from mosaic.registry import FUSIONS, MODALITY_ENCODERS


class MosaicModel(nn.Module):
    """Maps ``{modality: (B, *shape)}`` to unified representations ``(B, text_dim)``."""

    def __init__(self, input_shapes: dict[str, tuple[int, ...]], text_dim: int, config: ModelConfig) -> None:
        super().__init__()
        if not input_shapes:
            raise ValueError("a MOSAIC model needs at least one modality")
        self.config = config
        self.modalities = list(input_shapes)
        encoders = {}
        for m, shape in input_shapes.items():
            kind = config.encoders.get(m, default_encoder_for(tuple(shape)))
            # the head's dropout also regularises the feature-vector MLPs (the one encoder that
            # takes it)
            options = ({"dropout": config.dropout} if kind == "mlp" else {}) | config.encoder_options.get(m, {})
            encoders[m] = MODALITY_ENCODERS.create(kind, tuple(shape), config.dim, **options)
        self.encoders = nn.ModuleDict(encoders)
        self.fusion = FUSIONS.create(config.fusion, len(self.modalities), config.dim, **config.fusion_options)
        self.head = nn.Sequential(
            nn.Linear(self.fusion.out_dim, config.hidden), nn.GELU(), nn.Dropout(config.dropout),
            nn.Linear(config.hidden, text_dim),
        )

    def tokens(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        missing = [m for m in self.modalities if m not in inputs]
        if missing:
            raise ValueError(f"missing modalities {missing}; the model takes {self.modalities}")
        return torch.stack([self.encoders[m](inputs[m]) for m in self.modalities], dim=1)

    def fuse(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """``(B, fusion.out_dim)``: the fused multi-sensory vector before the head projects it into
        the text space (what category probes read by default: ``ProbeConfig.features``)."""
        sigma = self.config.input_noise
        if self.training and sigma > 0:  # inputs are standardised by the trainer: sigma is in units of their std
            inputs = {m: x + sigma * torch.randn_like(x) for m, x in inputs.items()}
        tokens = self.tokens(inputs)
        p = self.config.modality_dropout
        if self.training and p > 0 and tokens.shape[1] > 1:
            tokens = tokens * _kept_modalities(tokens, p)
        return self.fusion(tokens)

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.head(self.fuse(inputs))


def _kept_modalities(tokens: torch.Tensor, p: float) -> torch.Tensor:
    """``(B, M, 1)`` mask: each token kept with chance ``1 - p``; a sample that would keep none
    keeps all."""
    keep = torch.rand(tokens.shape[:2], device=tokens.device) >= p
    keep = keep | ~keep.any(1, keepdim=True)
    return keep.unsqueeze(-1).to(tokens.dtype)
