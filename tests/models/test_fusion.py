"""Fusion blocks: concatenation and self-attention over modality tokens."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from mosaic.models.fusion import AttentionFusion, ConcatFusion
from mosaic.registry import FUSIONS


def _tokens(b: int = 3, m: int = 4, d: int = 8, seed: int = 0) -> torch.Tensor:
    return torch.randn(b, m, d, generator=torch.Generator().manual_seed(seed))


def test_concat_equals_flattening() -> None:
    x = _tokens()
    f = ConcatFusion(4, 8)
    out = f(x)
    assert f.out_dim == 32
    assert torch.equal(out, x.reshape(3, 32))
    assert torch.equal(out[1, 8:16], x[1, 1])  # block j is token j


def test_attention_output_shape() -> None:
    f = AttentionFusion(4, 8, heads=2)
    assert f.out_dim == 32
    assert f(_tokens()).shape == (3, 32)


def test_attention_residual_with_zeroed_out_projection_is_layernorm_of_tokens() -> None:
    torch.manual_seed(0)
    f = AttentionFusion(4, 8, heads=2)
    with torch.no_grad():
        f.attn.out_proj.weight.zero_()
        f.attn.out_proj.bias.zero_()
        f.norm.weight.uniform_(0.5, 1.5)  # non-trivial affine LayerNorm parameters
        f.norm.bias.uniform_(-0.5, 0.5)
    x = _tokens()
    expected = nn.functional.layer_norm(x, (8,), f.norm.weight, f.norm.bias).flatten(1)
    torch.testing.assert_close(f(x), expected)
    # and the attention really contributes once the out-projection is not zero
    with torch.no_grad():
        f.attn.out_proj.weight.normal_()
    assert not torch.allclose(f(x), expected, atol=1e-3)


def test_attention_is_permutation_equivariant_over_tokens() -> None:
    torch.manual_seed(1)
    f = AttentionFusion(4, 8, heads=2).eval()
    x = _tokens(m=4)
    perm = torch.tensor([2, 0, 3, 1])
    out = f(x).view(3, 4, 8)
    out_perm = f(x[:, perm]).view(3, 4, 8)
    torch.testing.assert_close(out_perm, out[:, perm])
    # no positional encoding, but the blocks are not all equal: the order of the output does change
    assert not torch.allclose(f(x[:, perm]), f(x))


def test_attention_single_token() -> None:
    torch.manual_seed(2)
    f = AttentionFusion(1, 8, heads=4).eval()
    x = _tokens(m=1)
    out = f(x)
    assert out.shape == (3, 8)
    # one token attends only to itself: attention weight 1, output = LN(x + out_proj(v_proj(x)))
    w = f.attention_weights(x)
    torch.testing.assert_close(w, torch.ones(3, 1, 1))
    v = nn.functional.linear(x, f.attn.in_proj_weight[16:], f.attn.in_proj_bias[16:])
    expected = f.norm(x + f.attn.out_proj(v)).flatten(1)
    torch.testing.assert_close(out, expected)


def test_heads_must_divide_dim() -> None:
    with pytest.raises(ValueError, match="not divisible by 3 heads"):
        AttentionFusion(2, 8, heads=3)


def test_attention_weights_rows_sum_to_one() -> None:
    torch.manual_seed(3)
    f = AttentionFusion(5, 8, heads=2)
    w = f.attention_weights(_tokens(b=2, m=5))
    assert w.shape == (2, 5, 5)
    assert (w >= 0).all()
    torch.testing.assert_close(w.sum(-1), torch.ones(2, 5))
    assert not torch.allclose(w, torch.full_like(w, 0.2))  # not trivially uniform


def test_create_fusion_by_name() -> None:
    assert isinstance(FUSIONS.create("concat", 2, 4), ConcatFusion)
    assert isinstance(FUSIONS.create("attention", 2, 4, heads=2), AttentionFusion)
    with pytest.raises(ValueError, match="unknown fusion 'sum'"):
        FUSIONS.create("sum", 2, 4)


def test_written_out_attention_equals_multihead_attention() -> None:
    # the fusion computes nn.MultiheadAttention's self-attention itself (faster under vmap): same
    # parameters, same outputs and head-averaged weights as the module's own forward, values and
    # gradients
    torch.manual_seed(4)
    f = AttentionFusion(5, 16, heads=4)
    x = _tokens(b=6, m=5, d=16).requires_grad_()
    ours = f(x)
    attended, weights = f.attn(x, x, x, need_weights=True)
    reference = f.norm(x + attended).flatten(1)
    torch.testing.assert_close(ours, reference, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(f.attention_weights(x), weights, rtol=1e-6, atol=1e-6)
    g_ours = torch.autograd.grad(ours.square().sum(), [x, f.attn.in_proj_weight])
    g_ref = torch.autograd.grad(reference.square().sum(), [x, f.attn.in_proj_weight])
    for a, b in zip(g_ours, g_ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


def test_attention_dropout_acts_in_training_only() -> None:
    torch.manual_seed(5)
    f = AttentionFusion(5, 16, heads=4, dropout=0.5)
    x = _tokens(b=4, m=5, d=16)
    f.eval()
    torch.testing.assert_close(f(x), f(x))
    f.train()
    assert not torch.allclose(f(x), f(x))
