"""Batched probes: several independent classifiers trained at once."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mosaic.config import ProbeConfig
from mosaic.tasks.probe import BatchedProbe, fit_probes, predict_proba


def _separable(n_per_class: int, seed: int, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Three well-separated clusters in 4-D."""
    rng = np.random.default_rng(seed)
    centres = np.array([[4, 0, 0, 0], [0, 4, 0, 0], [0, 0, 4, 0]], np.float32) + shift
    y = np.repeat(np.arange(3), n_per_class)
    x = centres[y] + 0.3 * rng.standard_normal((len(y), 4)).astype(np.float32)
    return x, y


@pytest.mark.parametrize("kind", ["mlp", "linear"])
def test_separable_data_fits_perfectly(kind: str) -> None:
    (x0, y0), (x1, y1) = _separable(10, 0), _separable(12, 1, shift=1.0)
    cfg = ProbeConfig(kind=kind, hidden=16, epochs=40, lr=1e-2, batch_size=8)
    probe = fit_probes([x0, x1], [y0, y1], 3, cfg)
    assert len(probe.weights) == (2 if kind == "mlp" else 1)
    assert probe.weights[0].shape == ((2, 4, 16) if kind == "mlp" else (2, 4, 3))
    xt0, yt0 = _separable(5, 10)
    xt1, yt1 = _separable(5, 11, shift=1.0)
    p0, p1 = predict_proba(probe, [xt0, xt1])
    assert p0.shape == (15, 3) and p1.shape == (15, 3)
    np.testing.assert_allclose(p0.sum(1), 1.0, rtol=1e-5)
    assert (p0.argmax(1) == yt0).all() and (p1.argmax(1) == yt1).all()


def test_forward_matches_per_probe_prediction() -> None:
    torch.manual_seed(0)
    probe = BatchedProbe(3, 4, 5, hidden=6)
    x = torch.randn(3, 7, 4)
    logits = probe(x)
    assert logits.shape == (3, 7, 5)
    probs = predict_proba(probe, [x[i].numpy() for i in range(3)])
    for i in range(3):
        np.testing.assert_allclose(probs[i], torch.softmax(logits[i], -1).detach().numpy(), rtol=1e-5, atol=1e-6)
    # probe i alone, written out: relu(x W1 + b1) W2 + b2
    h = torch.relu(x[1] @ probe.weights[0][1] + probe.biases[0][1])
    torch.testing.assert_close(logits[1], h @ probe.weights[1][1] + probe.biases[1][1])


def test_each_probe_sees_only_its_own_rows() -> None:
    x0, y0 = _separable(10, 0)
    x1, y1 = _separable(10, 1)
    cfg = ProbeConfig(kind="linear", epochs=5, lr=1e-2, batch_size=8)
    a = fit_probes([x0, x1], [y0, y1], 3, cfg)
    # the same seed gives the same initialisation, so different data gives different weights
    assert not torch.allclose(a.weights[0][0], a.weights[0][1])
    # probe 1's data changed (same size): probe 0 is unchanged, probe 1 is not
    x1b, y1b = _separable(10, 2, shift=-2.0)
    b = fit_probes([x0, x1b], [y0, y1b[::-1].copy()], 3, cfg)
    for wa, wb in zip(list(a.weights) + list(a.biases), list(b.weights) + list(b.biases), strict=True):
        torch.testing.assert_close(wa[0], wb[0], rtol=0, atol=0)
        assert not torch.allclose(wa[1], wb[1])


def test_training_is_deterministic_given_the_seed() -> None:
    x, y = _separable(6, 3)
    cfg = ProbeConfig(kind="mlp", hidden=8, epochs=3, batch_size=4)
    a, b = fit_probes([x], [y], 3, cfg), fit_probes([x], [y], 3, cfg)
    torch.testing.assert_close(a.weights[1], b.weights[1], rtol=0, atol=0)
    c = fit_probes([x], [y], 3, ProbeConfig(kind="mlp", hidden=8, epochs=3, batch_size=4, seed=1))
    assert not torch.allclose(a.weights[1], c.weights[1])


def test_unknown_kind_raises() -> None:
    x, y = _separable(2, 0)
    with pytest.raises(ValueError, match="kind: 'svm' is not one of mlp, linear"):
        fit_probes([x], [y], 3, ProbeConfig(kind="svm"))


def test_a_probe_trains_the_same_alone_or_stacked() -> None:
    # each probe's initial weights and batches come from its own seed, its gradient from its own
    # mean loss: evaluate_category fits every behavior's folds in one call and gets each behavior's
    # probes unchanged (up to float rounding: the fused optimizer's vector lanes fall differently on
    # a probe's weights when stacked)
    xs, ys = zip(*(_separable(10, s) for s in range(3)), strict=True)
    cfg = ProbeConfig(kind="mlp", hidden=6, epochs=4, lr=1e-2, batch_size=8)
    stacked = fit_probes(list(xs), list(ys), 3, cfg, member_seeds=[4, 0, 9])
    alone = fit_probes([xs[2]], [ys[2]], 3, cfg, member_seeds=[9])
    for ws, wa in zip(list(stacked.weights) + list(stacked.biases), list(alone.weights) + list(alone.biases),
                      strict=True):
        torch.testing.assert_close(ws[2], wa[0], rtol=1e-5, atol=1e-6)
    other = fit_probes([xs[2]], [ys[2]], 3, cfg, member_seeds=[8])
    assert not torch.allclose(other.weights[0][0], alone.weights[0][0])
    with pytest.raises(ValueError, match="2 member seeds for 3 probes"):
        fit_probes(list(xs), list(ys), 3, cfg, member_seeds=[1, 2])
