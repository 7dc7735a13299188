"""The trainer honours its device: every tensor of a training step lives there, results come back to
the CPU.

The ``meta`` device holds shapes without values, and torch refuses to mix it with CPU tensors in one
operation, so a run on ``meta`` that completes proves no input, bank row, index, parameter or
temperature was left on the CPU. Only the copies back to the host (``to_host``, ``_host_model``) are
replaced, since meta has no values. """

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from test_trainer import CATALOG, CONFIG, OBJECTS, _bank, _data, _fold

from mosaic.training import trainer


@pytest.fixture()
def meta_host(monkeypatch):
    """``to_host`` / ``_host_model`` that record the device of what they copy and return zeros / the
    model."""
    seen: list[str] = []

    def fake_to_host(t: torch.Tensor) -> np.ndarray:
        seen.append(t.device.type)
        return np.zeros(t.shape, np.float32)

    def fake_host_model(m):
        seen.extend(p.device.type for p in m.parameters())
        return m

    monkeypatch.setattr(trainer, "to_host", fake_to_host)
    monkeypatch.setattr(trainer, "_host_model", fake_host_model)
    return seen


@pytest.mark.parametrize("holdout", [0, 1])
def test_every_training_tensor_is_on_the_device(meta_host, holdout: int) -> None:
    cfg = dataclasses.replace(CONFIG, epochs=2, holdout_per_category=holdout)
    results = trainer.train_folds(_data(), [_fold(0), _fold(1)], _bank(), OBJECTS, cfg, CATALOG, device="meta")
    assert [r.fold for r in results] == [0, 1]
    assert meta_host and set(meta_host) == {"meta"}  # losses, temperatures, reps and parameters all were there
    assert all(p.device.type == "meta" for r in results for p in r.model.parameters())


def test_cpu_results_are_unchanged_by_the_device_argument() -> None:
    cfg = dataclasses.replace(CONFIG, epochs=2)
    a = trainer.train_folds(_data(), [_fold(0)], _bank(), OBJECTS, cfg, CATALOG)
    b = trainer.train_folds(_data(), [_fold(0)], _bank(), OBJECTS, cfg, CATALOG, device="cpu")
    c = trainer.train_folds(_data(), [_fold(0)], _bank(), OBJECTS, cfg, CATALOG, device=torch.device("cpu"))
    assert np.array_equal(a[0].reps, b[0].reps) and np.array_equal(a[0].reps, c[0].reps)
    assert a[0].history == b[0].history
    assert all(p.device.type == "cpu" for p in a[0].model.parameters())
    assert a[0].reps.dtype == np.float32
