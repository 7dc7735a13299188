"""The Sinapov 2014 protocol on synthetic data with known answers, and that test folds never reach
fitting."""

from __future__ import annotations

import zlib
from collections.abc import Callable

import numpy as np
import pytest

import mosaic.baselines.sinapov as sinapov
from mosaic.baselines.sinapov import (
    ContextResult,
    FoldResult,
    PairwiseSigmoids,
    SinapovConfig,
    category_rows,
    class_pairs,
    context_rows,
    couple_pairwise,
    inner_fold_of,
    run_fold,
)
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.transforms import Standardizer

N_TRIALS = 5


def _world(n_classes: int, per_class: int = 5) -> tuple[list[str], dict[str, str], list[tuple[list[str], list[str]]]]:
    """Objects ``c<i>_o<j>``, their labels, and object folds (fold k tests the k-th object of each
    class)."""
    objects = [f"c{c}_o{j}" for c in range(n_classes) for j in range(per_class)]
    labels = {o: o.split("_")[0] for o in objects}
    folds = []
    for k in range(per_class):
        test = [o for o in objects if o.endswith(f"_o{k}")]
        folds.append(([o for o in objects if o not in test], test))
    return objects, labels, folds


Feature = Callable[[str, int], np.ndarray]


def _behavior(name: str, objects: list[str], mods: dict[str, Feature], missing: tuple = ()) -> BehaviorData:
    """Rows for every (object, trial) but ``missing``; ``mods[m](object, trial) -> feature
    vector``."""
    keys = [(o, t) for o in objects for t in range(1, N_TRIALS + 1) if (o, t) not in missing]
    arrays = {m: np.stack([f(o, t) for o, t in keys]).astype(np.float32) for m, f in mods.items()}
    return BehaviorData(name, np.array([k[0] for k in keys]), np.array([k[1] for k in keys]), arrays)


def _class_feature(labels: dict[str, str], dim: int, separation: float, seed: int):
    """Class mean (spread ``separation``) + unit trial noise."""
    rng = np.random.default_rng(seed)
    classes = sorted(set(labels.values()))
    means = {c: rng.normal(0, separation, dim) for c in classes}

    def f(o: str, t: int) -> np.ndarray:
        noise = np.random.default_rng([seed, zlib.crc32(o.encode()), t]).normal(0, 1, dim)
        return means[labels[o]] + noise

    return f


def _object_feature(dim: int, seed: int):
    """A per-object mean unrelated to the class, + small trial noise: objects are distinct, classes
    are not."""
    def f(o: str, t: int) -> np.ndarray:
        base = np.random.default_rng([seed, zlib.crc32(o.encode())]).normal(0, 3, dim)
        return base + np.random.default_rng([seed, zlib.crc32(o.encode()), t]).normal(0, 0.3, dim)

    return f


def _run_all(data, labels, folds, combine=()) -> list[FoldResult]:
    return [run_fold(data, tr, te, labels, SinapovConfig(), k, combine) for k, (tr, te) in enumerate(folds)]


def test_separable_classes_give_100_percent_everywhere():
    objects, labels, folds = _world(4)
    data = {
        "tap": _behavior("tap", objects, {"audio": _class_feature(labels, 6, 8.0, 1),
                                          "haptics": _class_feature(labels, 4, 8.0, 2)}),
        "push": _behavior("push", objects, {"audio": _class_feature(labels, 5, 8.0, 3)}),
    }
    results = _run_all(data, labels, folds, combine=["tap", "push"])
    for r in results:
        assert r.behaviors == {"tap": 100.0, "push": 100.0}
        assert r.all == 100.0
        assert all(c.accuracy == 100.0 and c.weight == 1.0 for mods in r.contexts.values() for c in mods.values())
    rows = category_rows(results)
    assert [(r["behavior"], r["mean"], r["std"]) for r in rows] == [
        ("tap", 100.0, 0.0), ("push", 100.0, 0.0), ("all", 100.0, 0.0)]


def test_labels_unrelated_to_features_give_about_chance():
    objects, labels, folds = _world(8)  # chance: 12.5 %
    f = _object_feature(10, 7)
    data = {"shake": _behavior("shake", objects, {"audio": f, "vibro": _object_feature(6, 8)})}
    results = _run_all(data, labels, folds, combine=["shake"])
    behavior = np.mean([r.behaviors["shake"] for r in results])
    weights = [c.weight for r in results for c in r.contexts["shake"].values()]
    assert behavior < 30.0
    assert np.mean(weights) < 0.3
    assert np.mean([r.all for r in results]) == pytest.approx(behavior)  # one behavior: "all" is that behavior


def test_weights_follow_inner_cv_accuracy_so_a_noise_modality_cannot_spoil_the_behavior():
    objects, labels, folds = _world(5)
    data = {"poke": _behavior("poke", objects, {"surf": _class_feature(labels, 6, 8.0, 4),
                                                "flow": _object_feature(6, 5)})}
    for r in _run_all(data, labels, folds):
        assert r.contexts["poke"]["surf"].weight == 1.0
        assert r.contexts["poke"]["flow"].weight < 0.5
        assert r.behaviors["poke"] == 100.0


def test_all_combines_per_trial_over_the_union_of_trials_present():
    objects, labels, folds = _world(4)
    # tap lacks trial 3 of every object, push lacks trial 4 of c0_o0: "all" scores every test trial
    tap_missing = tuple((o, 3) for o in objects)
    data = {
        "tap": _behavior("tap", objects, {"audio": _class_feature(labels, 6, 8.0, 1)}, tap_missing),
        "push": _behavior("push", objects, {"audio": _class_feature(labels, 6, 8.0, 2)}, (("c0_o0", 4),)),
        "look": _behavior("look", objects, {"color": _object_feature(6, 3)}),
    }
    r = run_fold(data, *folds[0], labels, SinapovConfig(), 0, combine=["tap", "push"])
    assert r.n_test == {"tap": 16, "push": 19, "look": 20, "all": 20}
    assert r.all_behaviors == ["tap", "push"]
    assert r.all == 100.0


def test_no_test_row_reaches_a_standardizer_or_svm_fit(monkeypatch):
    objects, labels, folds = _world(4)
    train, test = folds[2]
    clean = {"tap": _behavior("tap", objects, {"audio": _class_feature(labels, 6, 3.0, 1),
                                               "surf": _class_feature(labels, 4, 1.0, 2)})}
    poisoned = {"tap": BehaviorData("tap", clean["tap"].objects, clean["tap"].trials,
                                   {m: a.copy() for m, a in clean["tap"].modalities.items()})}
    te = poisoned["tap"].rows_of(test)
    for a in poisoned["tap"].modalities.values():
        a[te[::2]] = 1e9
        a[te[1::2]] = np.nan

    seen: list[np.ndarray] = []

    class SpyStandardizer(Standardizer):
        @classmethod
        def fit(cls, x_train):
            seen.append(np.asarray(x_train))
            return super().fit(x_train)

    class SpySVC(sinapov.SVC):
        def fit(self, x, y, sample_weight=None):
            seen.append(np.asarray(x))
            return super().fit(x, y, sample_weight)

    monkeypatch.setattr(sinapov, "Standardizer", SpyStandardizer)
    monkeypatch.setattr(sinapov, "SVC", SpySVC)
    r_poisoned = run_fold(poisoned, train, test, labels, SinapovConfig(), 2, combine=["tap"])
    assert len(seen) == 2 * 2 * (4 + 1)  # 2 contexts x (4 inner folds + final) x (standardizer + SVM)
    assert all(np.isfinite(x).all() and np.abs(x).max() < 1e3 for x in seen)
    # weights (inner CV on training objects) do not change when test features or test labels change
    swapped = dict(labels)
    a, b = sorted(test)[:2]
    swapped[a], swapped[b] = labels[b], labels[a]
    r_clean = run_fold(clean, train, test, swapped, SinapovConfig(), 2, combine=["tap"])
    for m in clean["tap"].modalities:
        assert r_poisoned.contexts["tap"][m].weight == r_clean.contexts["tap"][m].weight


def test_inner_folds_hold_one_object_per_class_and_follow_the_seed():
    objects, labels, folds = _world(3, per_class=5)
    train = folds[0][0]  # 4 objects per class
    label_of = {o: int(c[1:]) for o, c in labels.items()}
    inner = inner_fold_of(train, label_of, 4, seed=0)
    assert set(inner) == set(train)
    for k in range(4):
        members = [o for o in train if inner[o] == k]
        assert sorted(label_of[o] for o in members) == [0, 1, 2]
    assert inner_fold_of(train, label_of, 4, seed=0) == inner
    assert any(inner_fold_of(train, label_of, 4, seed=s) != inner for s in range(1, 5))


def test_pairwise_coupling_recovers_consistent_probabilities():
    rng = np.random.default_rng(0)
    k = 6
    p = rng.dirichlet(np.ones(k), size=7)
    pairs = class_pairs(k)
    r = p[:, pairs[:, 0]] / (p[:, pairs[:, 0]] + p[:, pairs[:, 1]])
    np.testing.assert_allclose(couple_pairwise(r, k), p, atol=1e-6)


def test_pairwise_sigmoids_put_positive_scores_on_the_first_class():
    y = np.array([0] * 20 + [1] * 20)
    scores = np.where(y == 0, 2.0, -2.0)[:, None] + np.random.default_rng(1).normal(0, 0.5, (40, 1))
    sig = PairwiseSigmoids.fit(scores, y, 2)
    r = sig.pair_probabilities(np.array([[3.0], [-3.0], [np.nan]]))
    assert r[0, 0] > 0.9 and r[1, 0] < 0.1 and r[2, 0] == 0.5


def test_rows_report_population_std_over_folds_and_roundtrip_json():
    def fold(k, acc, mod_acc, all_acc):
        return FoldResult(k, {"tap": {"audio": ContextResult(mod_acc, 0.5)}}, {"tap": acc}, all_acc, ["tap"])

    results = [fold(0, 80.0, 60.0, 90.0), fold(1, 90.0, 70.0, 100.0)]
    assert category_rows(results) == [
        {"method": "sinapov2014", "behavior": "tap", "probe": "svm", "mean": 85.0, "std": 5.0, "folds": [80.0, 90.0]},
        {"method": "sinapov2014", "behavior": "all", "probe": "svm", "mean": 95.0, "std": 5.0, "folds": [90.0, 100.0]},
    ]
    assert context_rows(results) == [{"method": "sinapov2014", "behavior": "tap", "modality": "audio",
                                      "mean": 65.0, "std": 5.0, "folds": [60.0, 70.0]}]
    assert [FoldResult.from_json(r.to_json()) for r in results] == results
    no_all = FoldResult(0, {}, {"look": 50.0}, None, [])
    assert [r["behavior"] for r in category_rows([no_all])] == ["look"]
