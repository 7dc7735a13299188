"""Probes run on their device: on ``meta`` (no values; refuses CPU operands) a fit and a prediction
complete."""

from __future__ import annotations

import numpy as np
import torch

from mosaic.config import ProbeConfig
from mosaic.tasks import probe as probe_mod


def _rows(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    y = np.arange(12) % 3
    return (rng.standard_normal((12, 5)) + y[:, None]).astype(np.float32), y


def test_probe_fit_and_predict_on_the_device(monkeypatch) -> None:
    seen = []
    monkeypatch.setattr(probe_mod, "to_host", lambda t: seen.append(t.device.type) or np.zeros(t.shape, np.float32))
    xs, ys = zip(*[_rows(0), _rows(1)], strict=True)
    cfg = ProbeConfig(epochs=2, batch_size=4)
    p = probe_mod.fit_probes(list(xs), list(ys), 3, cfg, device="meta")
    assert {w.device.type for w in p.parameters()} == {"meta"}
    out = probe_mod.predict_proba(p, list(xs))
    assert [o.shape for o in out] == [(12, 3), (12, 3)] and seen == ["meta", "meta"]


def test_probe_on_cpu_unchanged_by_device_argument() -> None:
    xs, ys = zip(*[_rows(0), _rows(1)], strict=True)
    cfg = ProbeConfig(epochs=3, batch_size=4)
    a = probe_mod.predict_proba(probe_mod.fit_probes(list(xs), list(ys), 3, cfg), list(xs))
    b = probe_mod.predict_proba(probe_mod.fit_probes(list(xs), list(ys), 3, cfg, device=torch.device("cpu")), list(xs))
    assert all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))
