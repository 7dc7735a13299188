"""``auto`` picks the GPU when torch sees one; explicit devices are checked; CPU results come back
as numpy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mosaic.devices import resolve_device, to_host, uses_half


def test_auto_is_the_gpu_when_present(monkeypatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == torch.device("cuda")
    assert resolve_device("cuda:1") == torch.device("cuda", 1)


def test_auto_is_the_cpu_without_gpu(monkeypatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ValueError, match="no CUDA GPU"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match="unknown device 'gpu'"):
        resolve_device("gpu")


def test_half_only_on_cuda() -> None:
    assert uses_half(torch.device("cuda"), True) and not uses_half(torch.device("cuda"), False)
    assert not uses_half(torch.device("cpu"), True) and not uses_half(torch.device("mps"), True)


def test_to_host_detaches_to_numpy() -> None:
    t = torch.ones(2, requires_grad=True) * 2
    a = to_host(t)
    assert isinstance(a, np.ndarray) and a.tolist() == [2.0, 2.0]
