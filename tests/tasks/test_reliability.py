"""Behavior reliability: the inner cross-validation by object that weighs behaviors in "all"."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import Ridge

from mosaic.tasks.reliability import (
    RIDGE,
    _ridge_scores,
    inner_groups,
    input_reliability,
    reliability_weight,
)


def _objects(n_categories: int, per_category: int, trials: int) -> tuple[list[str], np.ndarray]:
    objects = [f"c{c}o{i}" for c in range(n_categories) for i in range(per_category) for _ in range(trials)]
    return objects, np.repeat(np.arange(n_categories), per_category * trials)


def _rows(seed: int, informative: bool, n_categories: int = 5, per_category: int = 4, trials: int = 5):
    """Rows of ``n_categories`` x ``per_category`` objects: category means far apart (informative)
    or none."""
    rng = np.random.default_rng(seed)
    objects, labels = _objects(n_categories, per_category, trials)
    centres = rng.standard_normal((n_categories, 12)) * (4.0 if informative else 0.0)
    own = {o: rng.standard_normal(12) * 0.5 for o in sorted(set(objects))}  # each object's own offset (sorted: the
    # draws must not follow the process's string-hash order)
    x = centres[labels] + np.stack([own[o] for o in objects]) + 0.3 * rng.standard_normal((len(objects), 12))
    return x, labels, objects


def test_each_object_keeps_one_group_and_a_group_holds_one_object_per_category() -> None:
    objects, labels = _objects(3, 4, 5)
    g = inner_groups(objects, labels, 4, seed=0)
    for o in set(objects):
        assert len(set(g[np.array(objects) == o])) == 1  # no object on both sides of an inner fold
    for k in range(4):
        held = {o for o, gi in zip(objects, g, strict=True) if gi == k}
        assert sorted(int(o[1]) for o in held) == [0, 1, 2]  # one object of each category
    assert not np.array_equal(g, inner_groups(objects, labels, 4, seed=1))  # the deal follows the seed
    np.testing.assert_array_equal(g, inner_groups(objects, labels, 4, seed=0))


def test_informative_inputs_are_reliable_and_noise_is_not() -> None:
    x, labels, objects = _rows(0, informative=True)
    assert input_reliability(x, labels, objects, 5) > 0.95
    x, labels, objects = _rows(0, informative=False)
    assert input_reliability(x, labels, objects, 5) < 0.45  # chance is 0.2


def test_objects_seen_only_within_their_fold_cannot_be_memorised() -> None:
    """Every object has its own random code and no category signal: a classifier that saw an
    object's other trials would be right, one that never saw the object is at chance (0.25). One
    draw scores only 16 held-out objects (0.625 in about 1 draw of 200), so the mean over 20 draws
    is what stays near chance."""
    scores = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        objects, labels = _objects(4, 4, 5)
        code = {o: rng.standard_normal(30) * 5 for o in sorted(set(objects))}
        x = np.stack([code[o] for o in objects]) + 0.1 * rng.standard_normal((len(objects), 30))
        scores.append(input_reliability(x, labels, objects, 4))
    assert 0.15 < np.mean(scores) < 0.35
    # the same rows named as if every trial were its own object: the other trials of its object are
    # then in training, and the codes are memorised
    assert input_reliability(x, labels, [f"{o}-{i}" for i, o in enumerate(objects)], 4) > 0.9


def test_primal_and_dual_ridge_give_sklearns_scores() -> None:
    rng = np.random.default_rng(1)
    y = rng.integers(0, 3, 20)
    for d in (5, 60):  # fewer features than rows (primal) and more (dual)
        train, test = rng.standard_normal((20, d)), rng.standard_normal((7, d))
        targets = np.eye(3)[y] - np.eye(3)[y].mean(0)
        ref = Ridge(alpha=RIDGE * 20, fit_intercept=False).fit(train, targets).predict(test)
        np.testing.assert_allclose(_ridge_scores(train, y, test, 3), ref, rtol=1e-6, atol=1e-9)


def test_rows_of_any_shape_and_no_estimate() -> None:
    x, labels, objects = _rows(2, informative=True)
    flat = input_reliability(x, labels, objects, 5)
    assert input_reliability(x.reshape(len(x), 3, 4), labels, objects, 5) == flat
    one_each, lab = _objects(3, 1, 5)  # one object per category: all in one group, nothing to fit the others on
    assert np.isnan(input_reliability(np.random.default_rng(0).standard_normal((15, 2)), lab, one_each, 3))


def test_weight_is_the_reliability_to_the_power_and_one_without_an_estimate() -> None:
    assert reliability_weight(0.5, 4.0) == pytest.approx(0.0625)
    assert reliability_weight(0.5, 0.0) == 1.0
    assert reliability_weight(float("nan"), 4.0) == 1.0


def test_missing_values_are_filled_as_training_fills_them() -> None:
    x, labels, objects = _rows(4, informative=True)
    clean = input_reliability(x, labels, objects, 5)
    holed = x.copy()
    holed[::7, 3] = np.nan
    holed[5, 0] = np.inf
    holed[:, 11] = np.nan  # a feature no row has
    r = input_reliability(holed, labels, objects, 5)
    assert np.isfinite(r) and abs(r - clean) < 0.05
