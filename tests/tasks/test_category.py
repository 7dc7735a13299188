"""Category recognition: combining behaviors, probing folds, result rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mosaic.config import ProbeConfig
from mosaic.tasks.category import FoldPrediction, combine_behaviors, probe_folds, summary_row


def _pred(keys: list[tuple[str, int]], proba: list[list[float]], labels: list[int], train_acc: float):
    return FoldPrediction(keys=keys, proba=np.array(proba, float), labels=np.array(labels), train_accuracy=train_acc)


def test_accuracy() -> None:
    p = _pred([("a", 1), ("a", 2), ("b", 1)], [[0.9, 0.1], [0.4, 0.6], [0.2, 0.8]], [0, 0, 1], 1.0)
    assert p.accuracy == pytest.approx(2 / 3)
    assert np.isnan(_pred([], np.zeros((0, 2)).tolist(), [], 1.0).accuracy)


def test_weights_are_training_accuracies_and_can_flip_the_decision() -> None:
    keys = [("cup", 1)]
    tap = [[0.3, 0.7]]  # wrong (label 0)
    push = [[0.65, 0.35]]  # right; an unweighted sum [0.95, 1.05] would pick class 1
    out = combine_behaviors({"tap": _pred(keys, tap, [0], 0.2), "push": _pred(keys, push, [0], 0.9)})
    np.testing.assert_allclose(out.proba, [[0.2 * 0.3 + 0.9 * 0.65, 0.2 * 0.7 + 0.9 * 0.35]])  # [0.645, 0.455]
    assert out.accuracy == 1.0
    assert out.train_accuracy == pytest.approx(0.55)
    # the same probabilities with the reliabilities swapped: [0.4, 0.7] -> class 1
    swapped = combine_behaviors({"tap": _pred(keys, tap, [0], 0.9), "push": _pred(keys, push, [0], 0.2)})
    np.testing.assert_allclose(swapped.proba, [[0.4, 0.7]])
    assert swapped.accuracy == 0.0


def test_alignment_by_object_and_trial() -> None:
    tap = _pred([("b", 1), ("a", 2), ("a", 1)], [[0.0, 1.0], [1.0, 0.0], [0.6, 0.4]], [1, 0, 0], 1.0)
    # push lists its trials in another order and lacks ("a", 2)
    push = _pred([("a", 1), ("b", 1)], [[0.1, 0.9], [0.8, 0.2]], [0, 1], 0.5)
    out = combine_behaviors({"tap": tap, "push": push})
    assert out.keys == [("a", 1), ("a", 2), ("b", 1)]
    np.testing.assert_allclose(out.proba, [[0.6 + 0.05, 0.4 + 0.45], [1.0, 0.0], [0.0 + 0.4, 1.0 + 0.1]])
    np.testing.assert_array_equal(out.labels, [0, 0, 1])
    assert out.accuracy == pytest.approx(2 / 3)  # ("a", 1) flips to class 1 with push; ("a", 2) counts via tap


def test_label_disagreement_raises() -> None:
    a = _pred([("a", 1)], [[1.0, 0.0]], [0], 1.0)
    b = _pred([("a", 1)], [[1.0, 0.0]], [1], 1.0)
    with pytest.raises(ValueError, match=r"trial \('a', 1\) has different labels"):
        combine_behaviors({"tap": a, "push": b})
    with pytest.raises(ValueError, match="no behaviors"):
        combine_behaviors({})


def test_summary_row_in_percent_with_population_std() -> None:
    row = summary_row("mosaic", "tap", "mlp", [0.5, 0.75, 1.0])
    assert row == {"method": "mosaic", "behavior": "tap", "probe": "mlp", "mean": 75.0,
                   "std": round(float(np.sqrt((25**2 + 0 + 25**2) / 3)), 2), "folds": [50.0, 75.0, 100.0]}
    assert row["std"] == 20.41  # population (ddof=0); the sample std would be 25.0
    assert summary_row("m", "b", "p", [0.123456])["folds"] == [12.35]


def test_probe_folds_uses_each_folds_rows() -> None:
    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(3), 8)
    keys = [(f"o{i // 2}", i % 2) for i in range(24)]
    centres = np.eye(3, 5) * 5
    reps = [centres[labels] + 0.2 * rng.standard_normal((24, 5)) for _ in range(2)]
    test0 = np.array([0, 1, 8, 9, 16, 17])
    test1 = np.array([2, 3, 10, 11, 18, 19])
    train = [np.setdiff1d(np.arange(24), t) for t in (test0, test1)]
    out = probe_folds(reps, labels, keys, train, [test0, test1], 3,
                      ProbeConfig(kind="linear", epochs=30, lr=1e-2, batch_size=6))
    assert [p.keys for p in out] == [[keys[i] for i in test0], [keys[i] for i in test1]]
    np.testing.assert_array_equal(out[1].labels, labels[test1])
    assert [p.accuracy for p in out] == [1.0, 1.0]
    assert [p.train_accuracy for p in out] == [1.0, 1.0]


def _write_unit(run, fold: int, objects: list[str], trials: list[int], reps: np.ndarray,
                fused: np.ndarray | None = None) -> None:
    p = run.unit("mosaic", fold, "tap").with_suffix(".npz")
    p.parent.mkdir(parents=True, exist_ok=True)
    extra = {} if fused is None else {"fused": fused.astype(np.float32)}
    np.savez(p, objects=np.array(objects), trials=np.array(trials), reps=reps.astype(np.float32), **extra)


def _tap_run(tmp_path: Path, features: str, short_fold: int = 1) -> tuple:
    """A run of tap on folds 0 and 1 whose unit files hold, in the vectors ``features`` names, each
    trial's category exactly (one-hot), and noise in the others; fold ``short_fold`` holds half the
    rows, reversed."""
    from mosaic.catalog import load_catalog
    from mosaic.config import RunConfig
    from mosaic.io import write_json
    from mosaic.rundir import RunDir, write_run_config

    catalog = load_catalog()
    write_run_config(RunConfig(out=str(tmp_path), folds=[0, 1], behaviors=["tap"], probes=["linear"],
                               fusions=["attention"],
                               probe=ProbeConfig(kind="linear", epochs=40, lr=1e-2, batch_size=50, features=features)))
    run = RunDir(tmp_path)
    write_json(run.catalog_path, catalog.to_json())  # a trained run carries its dataset's catalog
    write_json(run.method_dir("mosaic") / "train_config.json", {"method": "mosaic"})
    keys = [(o, t) for o in catalog.names for t in range(1, 6)]
    rng = np.random.default_rng(0)
    for fold in (0, 1):
        ks = keys[::2][::-1] if fold == short_fold else keys  # half the rows, reversed
        onehot = 5 * np.eye(len(catalog.categories))[[catalog.category_index(o) for o, _ in ks]]
        noise = rng.normal(size=onehot.shape)
        reps, fused = (onehot, noise) if features == "unified" else (noise, onehot)
        _write_unit(run, fold, [o for o, _ in ks], [t for _, t in ks], reps, fused)
    return run, catalog


@pytest.mark.parametrize("short_fold", [0, 1])
def test_category_aligns_each_folds_rows_by_object_and_trial(tmp_path: Path, short_fold: int) -> None:
    """Folds whose representation files hold other rows (half of them, another order) are each
    scored on their own rows and labels: vectors that encode the category exactly give 100% on every
    fold."""
    from mosaic.tasks.category import evaluate_category

    _tap_run(tmp_path, "fused", short_fold)
    rows = evaluate_category(tmp_path)
    assert rows[0]["behavior"] == "tap" and rows[0]["folds"] == [100.0, 100.0]


@pytest.mark.parametrize("features", ["fused", "unified"])
def test_category_probes_read_the_vectors_the_probe_config_names(tmp_path: Path, features: str) -> None:
    """The category sits in the vectors named by ``probe.features`` only (noise in the others): 100%
    shows which were read; the rows record it, and the other choice, given on top, scores the
    noise."""
    import dataclasses

    from mosaic.rundir import load_run_config
    from mosaic.tasks.category import evaluate_category

    _tap_run(tmp_path, features)
    rows = evaluate_category(tmp_path)
    assert rows[0]["folds"] == [100.0, 100.0] and rows[0]["features"] == features
    other = "unified" if features == "fused" else "fused"
    probe = dataclasses.replace(load_run_config(tmp_path).probe, features=other)
    rows = evaluate_category(tmp_path, probe_config=probe)
    assert rows[0]["features"] == other and rows[0]["mean"] < 50


def test_a_behaviors_weight_replaces_its_training_accuracy() -> None:
    keys = [("cup", 1)]
    tap = _pred(keys, [[0.3, 0.7]], [0], 1.0)  # wrong
    push = _pred(keys, [[0.65, 0.35]], [0], 1.0)  # right; equal training accuracies: the sum picks class 1
    assert combine_behaviors({"tap": tap, "push": push}).accuracy == 0.0
    tap.weight, push.weight = 0.1, 0.8
    out = combine_behaviors({"tap": tap, "push": push})
    np.testing.assert_allclose(out.proba, [[0.1 * 0.3 + 0.8 * 0.65, 0.1 * 0.7 + 0.8 * 0.35]])
    assert out.accuracy == 1.0 and tap.combine_weight == 0.1
    assert _pred(keys, [[1.0, 0.0]], [0], 0.7).combine_weight == 0.7  # no weight: its training accuracy


def test_saved_predictions_keep_their_weights_and_older_files_read_without(tmp_path: Path) -> None:
    from mosaic.rundir import RunDir
    from mosaic.tasks.category import load_predictions, save_predictions

    run = RunDir(tmp_path)
    weighted = _pred([("cup", 1)], [[0.3, 0.7]], [1], 0.9)
    weighted.weight = 0.25
    save_predictions(run, "mosaic", "mlp", [0], {"tap": [weighted], "push": [_pred([("cup", 1)], [[1, 0]], [1], 0.5)]})
    back = load_predictions(run, "mosaic", "mlp")
    assert (back["tap"][0].weight, back["tap"][0].combine_weight) == (0.25, 0.25)
    assert (back["push"][0].weight, back["push"][0].combine_weight) == (None, 0.5)  # saved without: its accuracy
