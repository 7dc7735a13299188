"""The text encoders take a device: MiniLM hands the resolved one to the module that runs it."""

from __future__ import annotations

import numpy as np
import torch

import mosaic.text.encoders as encoders
from mosaic.text.encoders import MiniLMEncoder, create_text_encoder


class Recorder:
    devices: list[str] = []

    def __init__(self, path, batch_size, device) -> None:
        Recorder.devices.append(str(device))

    def encode(self, texts) -> np.ndarray:
        return np.ones((len(texts), 384), np.float32)


def test_minilm_runs_on_the_resolved_device(monkeypatch) -> None:
    monkeypatch.setattr(encoders, "BertSentenceEncoder", Recorder)
    Recorder.devices = []
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    create_text_encoder("minilm", device="auto").encode(["a heavy ball"])
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    MiniLMEncoder(device="cpu").encode(["a heavy ball"])
    assert Recorder.devices == ["cuda", "cpu"]
