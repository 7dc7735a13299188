"""Contrastive losses between unified representations and text embeddings.

Registered in ``mosaic.registry.LOSSES`` with one signature, ``loss(reps, targets, groups, scale) ->
scalar`` (``groups``: an object id per row, for losses with several positives). """

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class LearnableTemperature(nn.Module):
    """``exp(log_scale)`` as the logit scale, clamped to at most 100 (as CLIP); one per model when
    ``n`` is given (the trainer's stacked folds), else a scalar."""

    def __init__(self, init_temperature: float = 0.07, max_scale: float = 100.0, n: int | None = None) -> None:
        super().__init__()
        shape = () if n is None else (n,)
        self.log_scale = nn.Parameter(torch.full(shape, float(math.log(1.0 / init_temperature))))
        self.max_scale = max_scale

    def forward(self) -> torch.Tensor:
        return self.log_scale.exp().clamp(max=self.max_scale)

    def temperature(self) -> list[float] | float:
        """``1 / scale`` as plain floats (per model when stacked)."""
        t = (1.0 / self().detach())
        return t.tolist() if t.ndim else float(t)


def info_nce(x: torch.Tensor, t: torch.Tensor, scale: torch.Tensor | float) -> torch.Tensor:
    """Symmetric InfoNCE: row i of ``x`` matches row i of ``t``, every other row is a negative.

    Inputs need not be normalised; cosine similarities are used.
    """
    logits = scale * F.normalize(x, dim=-1) @ F.normalize(t, dim=-1).T
    target = torch.arange(len(x), device=x.device)
    return 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))


def info_nce_loss(x: torch.Tensor, t: torch.Tensor, groups: torch.Tensor, scale: torch.Tensor | float) -> torch.Tensor:
    """``info_nce`` with the common loss signature (``groups`` unused: only row i of ``t`` is
    positive)."""
    return info_nce(x, t, scale)


def multi_positive_info_nce(
    x: torch.Tensor, t: torch.Tensor, groups: torch.Tensor, scale: torch.Tensor | float
) -> torch.Tensor:
    """Symmetric InfoNCE where pairs with the same ``groups`` id (same object) all count as
    positives.

    Each row's target distribution is uniform over its positives (SupCon-style soft targets); the
    loss is the KL divergence from that target, i.e. the soft cross-entropy less the target's
    entropy ``log(#positives)``, so it is 0 when every row spreads its probability evenly over its
    positives (same-object trials sitting on the same point cost nothing) and equals ``info_nce``
    when every group is distinct. The entropy term is constant: gradients are those of the soft
    cross-entropy. """
    logits = scale * F.normalize(x, dim=-1) @ F.normalize(t, dim=-1).T
    pos = (groups[:, None] == groups[None, :]).to(logits.dtype)
    tgt = pos / pos.sum(1, keepdim=True)  # pos is symmetric, so tgt serves both directions
    neg_entropy = torch.special.xlogy(tgt, tgt).sum(1)
    loss_x = (neg_entropy - (tgt * F.log_softmax(logits, dim=1)).sum(1)).mean()
    loss_t = (neg_entropy - (tgt * F.log_softmax(logits.T, dim=1)).sum(1)).mean()
    return 0.5 * (loss_x + loss_t)

