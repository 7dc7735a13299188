"""The FLOP count that schedules training units: equal to torch's own counter, by formula where it
is simple."""

from __future__ import annotations

import logging

import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from mosaic.config import ModelConfig
from mosaic.models.flops import forward_flops, sample_flops
from mosaic.models.mosaic import MosaicModel

CASES = [
    ({"audio": (100,), "haptic": (70,), "surf": (128,)}, ModelConfig()),  # CY101's vectors, attention
    ({"audio": (100,), "haptic": (70,)}, ModelConfig(fusion="concat")),
    ({"haptic": (29, 7), "audio": (100,)}, ModelConfig(dim=16, hidden=32, encoder_options={"haptic": {"width": 8}})),
]


@pytest.mark.parametrize(("shapes", "config"), CASES)
def test_forward_flops_equal_torchs_flop_counter(shapes: dict, config: ModelConfig) -> None:
    """Matrix products (F.linear, the written-out attention's @) and the haptic ResNet's
    convolutions: the same total as ``torch.utils.flop_counter``, for a batch of 3."""
    model = MosaicModel(shapes, 24, config).eval()
    x = {m: torch.randn(3, *s) for m, s in shapes.items()}
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        model(x)
    with torch.no_grad():
        assert forward_flops(model, x) == counter.get_total_flops() > 0


def test_sample_flops_by_formula() -> None:
    """Concat fusion, linear encoders: 2 x (sum of in x D over modalities + M D x hidden + hidden x
    text)."""
    config = ModelConfig(dim=8, hidden=16, fusion="concat", encoders={"a": "linear", "b": "linear"})
    assert sample_flops({"a": (10,), "b": (5,)}, 6, config) == 2 * (10 * 8 + 5 * 8 + 16 * 16 + 16 * 6)


def test_sample_flops_leaves_the_random_stream_alone() -> None:
    torch.manual_seed(3)
    expected = torch.rand(4)
    torch.manual_seed(3)
    sample_flops({"a": (10,)}, 6, ModelConfig(dim=8, hidden=16))
    assert torch.equal(torch.rand(4), expected)


def test_counting_a_model_logs_nothing(caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    """The haptic ResNet warns that it starts from random weights where the model is built to train;
    the copy built only to be counted stays quiet, and the logger's level is restored."""
    from mosaic.encoders.trainable import resnet

    monkeypatch.setattr(resnet, "_warned_no_pretrained", False)  # said once per process: not yet in this one
    config = ModelConfig(dim=16, hidden=32, encoder_options={"haptic": {"width": 8}})
    with caplog.at_level(logging.WARNING):
        assert sample_flops({"haptic": (29, 7)}, 24, config) > 0
        assert caplog.records == []
        MosaicModel({"haptic": (29, 7)}, 24, config)
    assert any("no pretrained weights" in r.getMessage() for r in caplog.records)
