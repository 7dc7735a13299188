"""Frozen encoders run batched on their device (float16 only on CUDA), return float32 CPU arrays,
and a half-precision encoder's features get their own cache keys."""

from __future__ import annotations

import numpy as np
import torch

from mosaic.data.raw.extract import ExtractOptions, _precision
from mosaic.encoders import batching
from mosaic.encoders.frozen.base import load_frozen_encoder
from mosaic.encoders.frozen.efficientnet import EfficientNetLite0Encoder


def test_run_batched_sends_every_chunk_to_the_device(monkeypatch) -> None:
    seen = []
    monkeypatch.setattr(batching, "to_host", lambda t: np.zeros(t.shape, np.float32))

    def fn(x: torch.Tensor) -> torch.Tensor:
        seen.append((x.device.type, x.dtype, x.shape[0], torch.is_inference_mode_enabled()))
        return x.sum(dim=1, keepdim=True)

    out = batching.run_batched(fn, np.ones((5, 3)), 2, device="meta", half=True)
    assert out.shape == (5, 1) and out.dtype == np.float32
    assert seen == [("meta", torch.float16, n, True) for n in (2, 2, 1)]


def test_run_batched_on_cpu_is_float32_numpy() -> None:
    out = batching.run_batched(lambda x: x * 2, np.arange(6, dtype=np.float64).reshape(3, 2), 2)
    assert out.dtype == np.float32 and out.tolist() == [[0, 2], [4, 6], [8, 10]]


def test_encoder_weights_move_to_the_device() -> None:
    enc = load_frozen_encoder("efficientnet-lite0", "vision", device="meta", half=True)
    assert isinstance(enc, EfficientNetLite0Encoder)
    assert {p.device.type for p in enc.model.parameters()} == {"meta"}
    assert enc.half is False  # float16 is for CUDA only
    cpu = load_frozen_encoder("efficientnet-lite0", "vision", device="cpu", half=True)
    assert cpu.device == torch.device("cpu") and not cpu.half and next(cpu.model.parameters()).dtype == torch.float32


def test_half_precision_features_have_their_own_cache_keys() -> None:
    class Enc:
        half = True

    assert _precision(Enc()) == {"precision": "float16"}
    assert _precision(object()) == {}  # float32 keys are the keys of before
    assert ExtractOptions().device == "cpu"


def test_encoders_registered_without_device_still_load(fake_encoders) -> None:
    name = next(iter(fake_encoders))
    enc = load_frozen_encoder(name, fake_encoders[name].modality, device="cuda", half=True)
    assert enc.dim > 0


def test_conv_encoders_encode_small_chunks_on_a_cpu_and_large_ones_elsewhere() -> None:
    assert batching.chunk_size(None, torch.device("cpu"), cpu=4, accelerator=64) == 4
    assert batching.chunk_size(None, torch.device("meta"), cpu=4, accelerator=64) == 64
    assert batching.chunk_size(32, torch.device("cpu"), cpu=4, accelerator=64) == 32  # asked for: as asked
    assert load_frozen_encoder("efficientnet-lite0", "vision", device="cpu").batch_size == 4
    assert load_frozen_encoder("efficientnet-lite0", "vision", device="meta").batch_size == 64
    assert load_frozen_encoder("aisfx", "audio", device="cpu").batch_size == 4
    assert load_frozen_encoder("aisfx", "audio", device="meta").batch_size == 16
