"""Trainable encoders of feature vectors: each maps ``(B, d)`` to a ``(B, dim)`` modality token.

Registered in :data:`mosaic.registry.MODALITY_ENCODERS` as ``mlp`` and ``linear``; every factory
there has the signature ``factory(input_shape, dim, **options) -> nn.Module``. """

from __future__ import annotations

from torch import nn


def default_encoder_for(input_shape: tuple[int, ...]) -> str:
    """``mlp`` for vectors, ``resnet18`` for 2-D (time x channel) signals."""
    return "mlp" if len(input_shape) == 1 else "resnet18"


class MLPEncoder(nn.Module):
    """Feature vector -> token: Linear, LayerNorm, GELU, Dropout, Linear."""

    def __init__(self, in_dim: int, dim: int, hidden: int | None = None, dropout: float = 0.1) -> None:
        super().__init__()
        hidden = hidden or dim
        self.net = nn.Sequential(
            nn.Linear(in_dim, hidden), nn.LayerNorm(hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim)
        )

    def forward(self, x):
        return self.net(x)


def _vector_dim(name: str, input_shape: tuple[int, ...]) -> int:
    if len(input_shape) != 1:
        raise ValueError(f"{name} encoder takes vectors, got input shape {input_shape}")
    return input_shape[0]


def mlp_encoder(input_shape: tuple[int, ...], dim: int, hidden: int | None = None, dropout: float = 0.1) -> nn.Module:
    return MLPEncoder(_vector_dim("mlp", input_shape), dim, hidden, dropout)


def linear_encoder(input_shape: tuple[int, ...], dim: int) -> nn.Module:
    return nn.Linear(_vector_dim("linear", input_shape), dim)
