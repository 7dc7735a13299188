"""Active category recognition (mosaic.tasks.active_category) on synthetic probe outputs."""

from __future__ import annotations

import numpy as np

from mosaic.tasks.active_category import active_category_fold, fit_calibration
from mosaic.tasks.category import FoldPrediction

CLASSES = 4


def _pred(accuracy: float, n: int, seed: int, confident: float = 0.97) -> FoldPrediction:
    """A probe that names the true class with probability ``accuracy``, always ``confident``ly."""
    rng = np.random.default_rng(seed)
    labels = np.arange(n) % CLASSES
    said = np.where(rng.random(n) < accuracy, labels, (labels + rng.integers(1, CLASSES, n)) % CLASSES)
    proba = np.full((n, CLASSES), (1 - confident) / (CLASSES - 1))
    proba[np.arange(n), said] = confident
    keys = [(f"o{i // 5}", i % 5) for i in range(n)]
    return FoldPrediction(keys, proba, labels, 1.0, accuracy ** 4)


def test_an_overconfident_probe_is_tempered() -> None:
    assert fit_calibration(_pred(0.6, 400, 0)).temperature < 0.6
    assert fit_calibration(_pred(0.99, 400, 0, confident=0.9)).temperature > 1.0


def test_a_lower_confidence_stops_sooner_and_the_best_behavior_goes_first() -> None:
    preds = {"weak": _pred(0.5, 200, 1), "strong": _pred(0.95, 200, 2), "middle": _pred(0.8, 200, 3)}
    calib = {b: _pred(a, 200, 10 + i) for i, (b, a) in enumerate((("weak", 0.5), ("strong", 0.95),
                                                                 ("middle", 0.8)))}
    curve_low, acc_low, used_low = active_category_fold(preds, calib, 4.0, confidence=0.6)
    curve_high, acc_high, used_high = active_category_fold(preds, calib, 4.0, confidence=0.99)
    assert used_low < used_high <= 3 and 1 <= used_low
    assert curve_low[0] > 0.9  # the strong behavior first: its accuracy after one behavior
    assert acc_high >= acc_low - 0.05
    np.testing.assert_allclose(curve_low, curve_high)  # the order does not depend on the stopping rule
