"""The MOSAIC model: per-modality encoders, fusion, projection into the text space."""

from __future__ import annotations

import dataclasses
import logging

import pytest
import torch

from mosaic.config import ModelConfig
from mosaic.encoders.trainable.mlp import MLPEncoder
from mosaic.encoders.trainable.resnet import SignalResNet18
from mosaic.models.fusion import AttentionFusion, ConcatFusion
from mosaic.models.mosaic import MosaicModel

SMALL = ModelConfig(dim=8, fusion_options={"heads": 2}, hidden=16, dropout=0.0)


def _n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_vectors_of_different_dims() -> None:
    torch.manual_seed(0)
    model = MosaicModel({"audio": (5,), "haptic": (3,), "vision": (11,)}, text_dim=6, config=SMALL).eval()
    x = {"audio": torch.randn(4, 5), "haptic": torch.randn(4, 3), "vision": torch.randn(4, 11)}
    assert model.modalities == ["audio", "haptic", "vision"]
    assert all(isinstance(e, MLPEncoder) for e in model.encoders.values())
    assert model.encoders["vision"].net[0].in_features == 11
    assert model.tokens(x).shape == (4, 3, 8)
    out = model(x)
    assert out.shape == (4, 6)
    # rows are independent in eval mode: the first row alone gives the same output
    torch.testing.assert_close(model({m: a[:1] for m, a in x.items()}), out[:1])
    # every modality matters
    x2 = dict(x, haptic=torch.randn(4, 3))
    assert not torch.allclose(model(x2), out)


def test_signal_modality_gets_resnet18(caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    from mosaic.encoders.trainable import resnet

    monkeypatch.setattr(resnet, "_warned_no_pretrained", False)  # said once per process: not yet in this one
    torch.manual_seed(0)
    with caplog.at_level(logging.WARNING):
        model = MosaicModel({"haptic": (16, 7), "audio": (4,)}, text_dim=5, config=SMALL).eval()
    assert isinstance(model.encoders["haptic"], SignalResNet18)
    assert isinstance(model.encoders["audio"], MLPEncoder)
    assert model.encoders["haptic"].fc.out_features == 8
    assert "no pretrained weights" in caplog.text
    out = model({"haptic": torch.randn(3, 16, 7), "audio": torch.randn(3, 4)})
    assert out.shape == (3, 5)
    assert torch.isfinite(out).all()


def test_encoder_override() -> None:
    cfg = ModelConfig(dim=8, fusion_options={"heads": 2}, hidden=16, encoders={"audio": "linear"})
    model = MosaicModel({"audio": (4,), "vision": (3,)}, text_dim=5, config=cfg)
    assert isinstance(model.encoders["audio"], torch.nn.Linear)
    assert isinstance(model.encoders["vision"], MLPEncoder)
    with pytest.raises(ValueError, match="unknown modality encoder 'nope'"):
        MosaicModel({"audio": (4,)}, 5, ModelConfig(dim=8, fusion_options={"heads": 2}, encoders={"audio": "nope"}))


def test_missing_modality_raises() -> None:
    model = MosaicModel({"audio": (4,), "vision": (3,)}, text_dim=5, config=SMALL)
    with pytest.raises(ValueError, match=r"missing modalities \['vision'\]; the model takes \['audio', 'vision'\]"):
        model({"audio": torch.randn(2, 4)})


def test_no_modality_raises() -> None:
    with pytest.raises(ValueError, match="at least one modality"):
        MosaicModel({}, text_dim=5, config=SMALL)


def test_concat_and_attention_differ_by_exactly_the_attention_block() -> None:
    shapes = {"audio": (4,), "vision": (3,), "haptic": (6,)}
    att = MosaicModel(shapes, 5, ModelConfig(dim=8, hidden=16, fusion="attention", fusion_options={"heads": 2}))
    cat = MosaicModel(shapes, 5, ModelConfig(dim=8, fusion_options={"heads": 2}, hidden=16, fusion="concat"))
    assert isinstance(att.fusion, AttentionFusion) and isinstance(cat.fusion, ConcatFusion)
    assert _n_params(cat.fusion) == 0
    d = 8  # in-projection 3 d x d + 3 d, out-projection d x d + d, LayerNorm 2 d
    assert _n_params(att.fusion) == 3 * d * d + 3 * d + d * d + d + 2 * d
    assert _n_params(att) - _n_params(cat) == _n_params(att.fusion)
    assert att.head[0].in_features == cat.head[0].in_features == 3 * 8


def test_encoder_options_reach_the_encoder() -> None:
    narrow = ModelConfig(dim=8, fusion_options={"heads": 2}, hidden=16, encoder_options={"haptic": {"width": 4}})
    wide = ModelConfig(dim=8, fusion_options={"heads": 2}, hidden=16, encoder_options={"haptic": {"width": 8}})
    n_narrow = sum(p.numel() for p in MosaicModel({"haptic": (16, 7)}, 5, narrow).encoders["haptic"].parameters())
    n_wide = sum(p.numel() for p in MosaicModel({"haptic": (16, 7)}, 5, wide).encoders["haptic"].parameters())
    assert n_wide > 3 * n_narrow  # conv weights grow with the square of the width
    mlp = MosaicModel({"audio": (4,)}, 5, ModelConfig(dim=8, fusion_options={"heads": 2},
                                                         encoder_options={"audio": {"hidden": 3}}))
    assert mlp.encoders["audio"].net[0].out_features == 3


def _regularised_and_plain(**regulariser) -> tuple[MosaicModel, MosaicModel, dict[str, torch.Tensor]]:
    """A model with a training-only regulariser, one with the same weights without it, and inputs:
    in eval mode the two are the same function."""
    torch.manual_seed(0)
    model = MosaicModel({"audio": (5,), "haptic": (3,)}, text_dim=6, config=dataclasses.replace(SMALL, **regulariser))
    plain = MosaicModel({"audio": (5,), "haptic": (3,)}, text_dim=6, config=SMALL)
    plain.load_state_dict(model.state_dict())
    x = {"audio": torch.randn(64, 5), "haptic": torch.randn(64, 3)}
    torch.testing.assert_close(model.eval()(x), plain.eval()(x))
    return model, plain, x


def test_modality_dropout_zeroes_whole_tokens_in_training_only() -> None:
    """``modality_dropout``: in training each sample's tokens are zeroed with chance p, never all of
    a sample's; evaluation sees every modality (the same function as without it)."""
    from mosaic.models.mosaic import _kept_modalities

    keep = _kept_modalities(torch.zeros(4000, 3, 8), 0.5)
    assert keep.shape == (4000, 3, 1) and set(keep.unique().tolist()) == {0.0, 1.0}
    assert (keep.sum(1) >= 1).all()  # at least one token a sample
    assert abs(float(keep.mean()) - (0.5 + 0.5 ** 3)) < 0.02  # kept: 1 - p, or (chance p ** M) all were dropped
    model, plain, x = _regularised_and_plain(modality_dropout=0.6)
    model.train()
    torch.manual_seed(1)
    out = model(x)
    torch.manual_seed(1)
    tokens = plain.tokens(x)
    want = plain.head(plain.fusion(tokens * _kept_modalities(tokens, 0.6)))
    torch.testing.assert_close(out, want)
    assert not torch.allclose(out, plain(x))  # some tokens were dropped
    from mosaic.config import ConfigError, RunConfig, TrainConfig

    with pytest.raises(ConfigError, match="modality_dropout"):
        RunConfig(out="x", train=TrainConfig(model=ModelConfig(modality_dropout=1.0))).validate()


def test_input_noise_perturbs_inputs_in_training_only() -> None:
    """``input_noise``: in training the standardised inputs get Gaussian noise of that std (the same
    draw as adding it by hand); evaluation is the same function as without it; a negative std is
    refused."""
    model, plain, x = _regularised_and_plain(input_noise=0.7)
    model.train()
    plain.train()
    torch.manual_seed(1)
    out = model(x)
    torch.manual_seed(1)
    noisy = {m: a + 0.7 * torch.randn_like(a) for m, a in x.items()}
    torch.testing.assert_close(out, plain(noisy))
    assert not torch.allclose(out, plain(x))
    from mosaic.config import ConfigError, RunConfig, TrainConfig

    with pytest.raises(ConfigError, match="input_noise"):
        RunConfig(out="x", train=TrainConfig(model=ModelConfig(input_noise=-0.1))).validate()
