"""Per-fold contrastive training: alignment, no test-fold leakage, vectorised folds, early
stopping."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import torch

from mosaic.catalog import Fold, get_fold, load_catalog
from mosaic.config import ModelConfig, TrainConfig
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.transforms import standardize_modalities
from mosaic.registry import MODALITY_ENCODERS
from mosaic.training.trainer import embed, split_holdout, train_behavior, train_folds

CATALOG = load_catalog()
CATEGORIES = CATALOG.categories[:4]
OBJECTS = [o for c in CATEGORIES for o in CATALOG.objects_of(c)]  # 4 categories x 5 real CY101 objects
N_TRIALS = 5
TEXT_DIM = 8
CONFIG = TrainConfig(model=ModelConfig(dim=8, fusion_options={"heads": 2}, hidden=16, dropout=0.0), epochs=6,
                     batch_size=16,
                     lr=3e-3, n_descriptions=3, seed=0, loss="infonce")  # the loss these tests were sized for


def _fold(k: int) -> Fold:
    """The real fold ``k`` restricted to the objects in the synthetic data."""
    f = get_fold(k, CATALOG)
    return Fold(k, tuple(o for o in f.train if o in OBJECTS), tuple(o for o in f.test if o in OBJECTS))


def _data(seed: int = 0) -> BehaviorData:
    """Each category has a direction in both modalities; objects and trials add smaller noise."""
    rng = np.random.default_rng(seed)
    cat_dir = {c: rng.standard_normal(6) * 3 for c in CATEGORIES}
    rows_o, rows_t, audio, haptic = [], [], [], []
    for o in OBJECTS:
        offset = rng.standard_normal(6)
        for t in range(1, N_TRIALS + 1):
            x = cat_dir[CATALOG.category_of(o)] + offset + 0.3 * rng.standard_normal(6)
            rows_o.append(o)
            rows_t.append(t)
            audio.append(x[:4] * 10 + 5)  # scaled and shifted: the standardiser must undo it
            haptic.append(x[4:])
    return BehaviorData("tap", np.array(rows_o), np.array(rows_t),
                        {"audio": np.array(audio, np.float32), "haptic": np.array(haptic, np.float32)})


def _bank(seed: int = 1) -> np.ndarray:
    """``(n_objects, n_descriptions, TEXT_DIM)``: descriptions near their category's direction."""
    rng = np.random.default_rng(seed)
    cat = {c: rng.standard_normal(TEXT_DIM) for c in CATEGORIES}
    bank = np.stack([[cat[CATALOG.category_of(o)] + 0.3 * rng.standard_normal(TEXT_DIM) for _ in range(3)]
                     for o in OBJECTS])
    return (bank / np.linalg.norm(bank, axis=-1, keepdims=True)).astype(np.float32)


def _states_equal(a: torch.nn.Module, b: torch.nn.Module, atol: float = 0.0) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.allclose(sa[k], sb[k], rtol=0, atol=atol) for k in sa)


@pytest.fixture(scope="module")
def data() -> BehaviorData:
    return _data()


@pytest.fixture(scope="module")
def bank() -> np.ndarray:
    return _bank()


@pytest.fixture(scope="module")
def two_folds(data: BehaviorData, bank: np.ndarray) -> list:
    return train_folds(data, [_fold(0), _fold(1)], bank, OBJECTS, CONFIG, CATALOG)


def test_one_result_per_fold_with_aligned_normalised_reps(two_folds: list, data: BehaviorData) -> None:
    assert [r.fold for r in two_folds] == [0, 1]
    for r in two_folds:
        assert r.reps.shape == (len(data), TEXT_DIM)
        np.testing.assert_allclose(np.linalg.norm(r.reps, axis=1), 1.0, rtol=1e-5)
        assert len(r.history) == CONFIG.epochs and r.best_epoch is None and r.holdout == []
        assert r.temperature == pytest.approx(r.history[-1]["temperature"])
        # row i of reps is the model's representation of row i of the data (standardised on the fit
        # rows)
        fit = data.rows_of(_fold(r.fold).train)
        x = standardize_modalities(data.modalities, fit)
        np.testing.assert_allclose(r.reps, embed(r.model, x), rtol=1e-5, atol=1e-6)
        # its fused vectors are what the head maps to those representations
        assert r.fused.shape == (len(data), len(data.modalities) * CONFIG.model.dim)
        with torch.no_grad():
            head = torch.nn.functional.normalize(r.model.head(torch.from_numpy(r.fused)), dim=-1).numpy()
        np.testing.assert_allclose(head, r.reps, rtol=1e-5, atol=1e-6)
        row = 37
        one = embed(r.model, {m: a[row:row + 1] for m, a in x.items()})
        np.testing.assert_allclose(r.reps[row], one[0], rtol=1e-4, atol=1e-5)
    assert not np.allclose(two_folds[0].reps, two_folds[1].reps)


def test_loss_decreases_and_reps_separate_categories(two_folds: list, data: BehaviorData) -> None:
    for r in two_folds:
        losses = [h["train_loss"] for h in r.history]
        assert losses[-1] < 0.6 * losses[0]
        # test objects (never trained on) land nearest their own category's training objects
        f = _fold(r.fold)
        test_rows, train_rows = data.rows_of(f.test), data.rows_of(f.train)
        cats = np.array([CATALOG.category_of(o) for o in data.objects])
        centres = {c: r.reps[train_rows][cats[train_rows] == c].mean(0) for c in CATEGORIES}
        nearest = [max(CATEGORIES, key=lambda c: r.reps[i] @ centres[c]) for i in test_rows]
        assert np.mean(np.array(nearest) == cats[test_rows]) >= 0.8


def test_no_test_fold_leakage(two_folds: list, data: BehaviorData, bank: np.ndarray) -> None:
    """Poisoning the test objects' inputs changes nothing the fold's model learned."""
    test_rows = data.rows_of(_fold(0).test)
    poisoned = {m: a.copy() for m, a in data.modalities.items()}
    poisoned["audio"][test_rows] = 1e4
    poisoned["haptic"][test_rows[::2]] = np.nan
    bad = dataclasses.replace(data, modalities=poisoned)
    again = train_folds(bad, [_fold(0), _fold(1)], bank, OBJECTS, CONFIG, CATALOG)
    assert _states_equal(again[0].model, two_folds[0].model)  # exactly equal: standardiser and batches
    train_rows = data.rows_of(_fold(0).train)
    np.testing.assert_array_equal(again[0].reps[train_rows], two_folds[0].reps[train_rows])
    assert not np.allclose(again[0].reps[test_rows], two_folds[0].reps[test_rows])  # the poison reached them
    assert np.isfinite(again[0].reps).all()
    # fold 0's test objects are fold 1's training objects: fold 1 did change
    assert not _states_equal(again[1].model, two_folds[1].model, atol=1e-4)


def test_vectorised_folds_equal_each_fold_alone(two_folds: list, data: BehaviorData, bank: np.ndarray) -> None:
    """Without dropout, a fold's model is the same whether trained alone or beside others."""
    for k, r in enumerate(two_folds):
        alone = train_behavior(data, _fold(k), bank, OBJECTS, CONFIG, CATALOG)
        assert _states_equal(alone.model, r.model, atol=1e-5)
        np.testing.assert_allclose(alone.reps, r.reps, atol=1e-5)
    reordered = train_folds(data, [_fold(1), _fold(0)], bank, OBJECTS, CONFIG, CATALOG)
    assert [r.fold for r in reordered] == [1, 0]
    assert _states_equal(reordered[1].model, two_folds[0].model, atol=1e-5)


def test_matrices_are_optimised_transposed_with_the_same_values(two_folds: list, data: BehaviorData,
                                                                bank: np.ndarray, monkeypatch) -> None:
    """The vmapped step keeps every stacked matrix as ``(E, in, out)`` (its weight gradient lands in
    place): square ones included, the model sees its own ``(E, out, in)`` values, and training gives
    what the layout of ``nn.Linear`` gives, up to the rounding of another matrix-product kernel (the
    attention's key bias, whose gradient is zero but for rounding, is left out: Adam turns that
    noise into steps)."""
    from mosaic.training import trainer

    stacked = {"w": torch.randn(2, 3, 5), "sq": torch.randn(2, 4, 4), "b": torch.randn(2, 3)}
    leaves, flipped = trainer._matrices_transposed(stacked)
    assert flipped == {"w", "sq"} and leaves["w"].shape == (2, 5, 3) and leaves["w"].is_contiguous()
    assert leaves["b"] is stacked["b"]
    seen = trainer._model_layout(leaves, flipped)
    assert all(torch.equal(seen[k], stacked[k]) for k in stacked)
    with torch.no_grad():
        leaves["sq"].add_(1.0)  # an optimiser's in-place step is what the model sees
    assert torch.equal(trainer._model_layout(leaves, flipped)["sq"], stacked["sq"] + 1.0)

    monkeypatch.setattr(trainer, "_matrices_transposed", lambda s: (s, set()))
    plain = train_folds(data, [_fold(0), _fold(1)], bank, OBJECTS, CONFIG, CATALOG)
    for a, b in zip(two_folds, plain, strict=True):
        sa, sb = a.model.state_dict(), b.model.state_dict()
        assert sa.keys() == sb.keys()
        for k in sa:
            if k != "fusion.attn.in_proj_bias":
                torch.testing.assert_close(sa[k], sb[k], rtol=0, atol=1e-6, msg=k)
        np.testing.assert_allclose(a.reps, b.reps, atol=1e-6)


def test_training_is_deterministic_given_the_seed(data: BehaviorData, bank: np.ndarray) -> None:
    cfg = dataclasses.replace(CONFIG, epochs=1, model=dataclasses.replace(CONFIG.model, dropout=0.1))
    a = train_behavior(data, _fold(2), bank, OBJECTS, cfg, CATALOG)
    b = train_behavior(data, _fold(2), bank, OBJECTS, cfg, CATALOG)
    assert _states_equal(a.model, b.model)
    c = train_behavior(data, _fold(2), bank, OBJECTS, dataclasses.replace(cfg, seed=1), CATALOG)
    assert not _states_equal(a.model, c.model, atol=1e-4)


def test_holdout_early_stopping(data: BehaviorData, bank: np.ndarray) -> None:
    cfg = dataclasses.replace(CONFIG, epochs=30, holdout_per_category=1, patience=2, lr=2e-2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = train_folds(data, [_fold(0), _fold(3)], bank, OBJECTS, cfg, CATALOG)
    # the eval-mode holdout loss stays on the vmap-batched attention path (no slow per-model
    # fallback)
    assert not [w for w in caught if "batching rule" in str(w.message)]
    for r in results:
        f = _fold(r.fold)
        assert len(r.holdout) == len(CATEGORIES)  # one training object per category
        assert {CATALOG.category_of(o) for o in r.holdout} == set(CATEGORIES)
        assert set(r.holdout) <= set(f.train) and not set(r.holdout) & set(f.test)
        val = [h["val_loss"] for h in r.history]
        assert r.best_epoch == int(np.argmin(val)) + 1
        assert r.temperature == pytest.approx(r.history[r.best_epoch - 1]["temperature"])
    # training stops once every fold has gone `patience` epochs without a better holdout loss
    n = len(results[0].history)
    assert n < cfg.epochs
    assert all(len(r.history) == n for r in results)
    assert all(n - r.best_epoch >= cfg.patience for r in results)
    assert any(n - r.best_epoch == cfg.patience for r in results)


def test_holdout_model_is_the_best_epochs(data: BehaviorData, bank: np.ndarray) -> None:
    """The returned model is the best holdout epoch's: training only up to that epoch gives it
    again."""
    cfg = dataclasses.replace(CONFIG, epochs=12, holdout_per_category=1, patience=100, lr=5e-2)
    full = train_behavior(data, _fold(1), bank, OBJECTS, cfg, CATALOG)
    assert full.best_epoch is not None and full.best_epoch < cfg.epochs  # overfits: holdout loss turns up
    short = train_behavior(data, _fold(1), bank, OBJECTS, dataclasses.replace(cfg, epochs=full.best_epoch), CATALOG)
    assert _states_equal(full.model, short.model, atol=1e-6)


def _linear_batchnorm(input_shape: tuple[int, ...], dim: int) -> torch.nn.Module:
    return torch.nn.Sequential(torch.nn.Linear(input_shape[0], dim), torch.nn.BatchNorm1d(dim))


def test_best_epoch_restores_buffers_too(data: BehaviorData, bank: np.ndarray, register) -> None:
    """BatchNorm running statistics come from the best holdout epoch, like the parameters."""
    register(MODALITY_ENCODERS, "test-linear-batchnorm", _linear_batchnorm)
    model = dataclasses.replace(CONFIG.model, encoders={"audio": "test-linear-batchnorm"})
    cfg = dataclasses.replace(CONFIG, model=model, epochs=12, holdout_per_category=1, patience=100, lr=5e-2)
    full = train_behavior(data, _fold(2), bank, OBJECTS, cfg, CATALOG)
    assert full.best_epoch is not None and full.best_epoch < cfg.epochs
    short = train_behavior(data, _fold(2), bank, OBJECTS, dataclasses.replace(cfg, epochs=full.best_epoch), CATALOG)
    bn = "encoders.audio.1."
    assert int(full.model.state_dict()[bn + "num_batches_tracked"]) == int(
        short.model.state_dict()[bn + "num_batches_tracked"]) > 0
    assert _states_equal(full.model, short.model, atol=1e-6)


def test_split_holdout() -> None:
    train = _fold(0).train
    fit, held = split_holdout(train, 2, seed=3, catalog=CATALOG)
    assert sorted(fit + held) == sorted(train) and not set(fit) & set(held)
    assert len(held) == 2 * len(CATEGORIES)
    assert split_holdout(train, 2, 3, CATALOG) == (fit, held)
    assert split_holdout(train, 0, 3, CATALOG) == (list(train), [])
    assert split_holdout(train, 4, 3, CATALOG)[1] == []  # a category needs more than `per_category` objects


def test_infonce_loss_trains(data: BehaviorData, bank: np.ndarray) -> None:
    r = train_behavior(data, _fold(4), bank, OBJECTS, dataclasses.replace(CONFIG, loss="infonce", epochs=3), CATALOG)
    assert r.history[-1]["train_loss"] < r.history[0]["train_loss"]


def test_signal_modality_with_batchnorm_trains(bank: np.ndarray) -> None:
    """A (T, C) modality (ResNet-18, BatchNorm under vmap): running statistics are trained and
    kept."""
    rng = np.random.default_rng(0)
    objs = np.repeat(OBJECTS, 2)
    d = BehaviorData("tap", objs, np.tile([1, 2], len(OBJECTS)),
                     {"haptic": rng.standard_normal((len(objs), 8, 7)).astype(np.float32)})
    cfg = dataclasses.replace(CONFIG, epochs=1, batch_size=8)
    r = train_behavior(d, _fold(0), bank, OBJECTS, cfg, CATALOG)
    bn = r.model.encoders["haptic"].bn1
    assert int(bn.num_batches_tracked) > 0 and not torch.allclose(bn.running_var, torch.ones_like(bn.running_var))
    assert r.reps.shape == (len(objs), TEXT_DIM) and np.isfinite(r.reps).all()


def test_errors(data: BehaviorData, bank: np.ndarray) -> None:
    with pytest.raises(ValueError, match="unknown loss 'hinge'"):
        train_folds(data, [_fold(0)], bank, OBJECTS, dataclasses.replace(CONFIG, loss="hinge"), CATALOG)
    with pytest.raises(ValueError, match="no descriptions for objects"):
        train_folds(data, [_fold(0)], bank[:-1], OBJECTS[:-1], CONFIG, CATALOG)
    with pytest.raises(ValueError, match="epochs must be at least 1"):
        train_folds(data, [_fold(0)], bank, OBJECTS, dataclasses.replace(CONFIG, epochs=0), CATALOG)
    assert train_folds(data, [], bank, OBJECTS, CONFIG, CATALOG) == []


def test_diverged_training_stops_naming_behavior_fold_and_epoch() -> None:
    """A non-finite loss stops the unit with an error naming where; no result comes back to be
    saved."""
    from mosaic.registry import LOSSES
    from mosaic.training.trainer import TrainingDivergedError

    def nan_after_first_epoch(x, t, g, scale, calls=[0]):  # noqa: B006 - counts the calls
        calls[0] += 1
        loss = (x - t).pow(2).mean()
        return loss * float("nan") if calls[0] > 2 else loss

    LOSSES.register("nan-later", nan_after_first_epoch)
    try:
        with pytest.raises(TrainingDivergedError, match=r"tap fold 1 has a non-finite loss \(nan\) at epoch 2"):
            train_folds(_data(), [_fold(1)], _bank(), OBJECTS,
                        dataclasses.replace(CONFIG, loss="nan-later", batch_size=32), CATALOG)
    finally:
        LOSSES.unregister("nan-later")


def _torque_data(seed: int = 0) -> BehaviorData:
    # 40 x 7 torques: layer4's maps keep 2 rows, so batch-norm statistics are not over so few values
    # that they turn the rounding of two summation orders (vmapped and not) into visible differences
    rng = np.random.default_rng(seed)
    objs = np.repeat(OBJECTS, 2)
    return BehaviorData("tap", objs, np.tile([1, 2], len(OBJECTS)),
                        {"audio": rng.standard_normal((len(objs), 4)).astype(np.float32),
                         "haptic": rng.standard_normal((len(objs), 40, 7)).astype(np.float32)})


def test_convolutional_members_step_one_by_one_on_a_cpu_with_vmaps_semantics(bank: np.ndarray, monkeypatch) -> None:
    from mosaic.models.mosaic import MosaicModel
    from mosaic.training import trainer

    d = _torque_data()
    # one epoch (4 steps): enough to carry dropout masks and BatchNorm statistics across steps,
    # while the rounding of two summation orders (about 1e-6 here) has not yet been amplified by
    # Adam's normalised steps (after a second epoch it reached 7e-4 on an AVX2 CPU); unshared
    # dropout masks move the outputs by 0.2
    cfg = dataclasses.replace(CONFIG, epochs=1, batch_size=8, model=dataclasses.replace(
        CONFIG.model, dropout=0.2, encoder_options={"haptic": {"width": 4}}))
    conv = MosaicModel({"audio": (4,), "haptic": (40, 7)}, TEXT_DIM, cfg.model)
    dense = MosaicModel({"audio": (4,)}, TEXT_DIM, cfg.model)
    assert not trainer.vectorised(conv, torch.device("cpu")) and trainer.vectorised(conv, torch.device("meta"))
    assert trainer.vectorised(dense, torch.device("cpu"))
    stacked = train_folds(d, [_fold(0), _fold(1)], bank, OBJECTS, cfg, CATALOG)
    # one by one, each member computes what it does alone (dropout mask and BatchNorm statistics
    # included), and what one vmapped step over the members computes, up to rounding (the
    # attention's key bias, whose gradient is zero but for rounding, is left out of the comparison
    # of parameters: Adam turns that noise into steps)
    alone = train_behavior(d, _fold(1), bank, OBJECTS, cfg, CATALOG)
    monkeypatch.setattr(trainer, "vectorised", lambda model, device: True)
    vmapped = train_folds(d, [_fold(0), _fold(1)], bank, OBJECTS, cfg, CATALOG)
    pairs = [(alone, stacked[1], 1e-5)] + [(a, b, 1e-4) for a, b in zip(stacked, vmapped, strict=True)]
    for a, b, tol in pairs:
        np.testing.assert_allclose(a.reps, b.reps, atol=tol)
        sa, sb = a.model.state_dict(), b.model.state_dict()
        tracked = "encoders.haptic.bn1.num_batches_tracked"
        assert int(sa[tracked]) == int(sb[tracked]) > 0
        for k in sa:
            if k != "fusion.attn.in_proj_bias":
                torch.testing.assert_close(sa[k], sb[k], rtol=0, atol=tol * 10, msg=k)


def test_cosine_schedule_decays_the_lr_of_every_step_from_lr_to_zero(data: BehaviorData, bank: np.ndarray,
                                                                     monkeypatch) -> None:
    seen: list[float] = []
    step = torch.optim.AdamW.step

    def recording_step(self, *a, **k):
        seen.append(self.param_groups[0]["lr"])
        assert all(g["lr"] == self.param_groups[0]["lr"] for g in self.param_groups)  # the temperature's too
        return step(self, *a, **k)

    monkeypatch.setattr(torch.optim.AdamW, "step", recording_step)
    cfg = dataclasses.replace(CONFIG, epochs=4, lr_schedule="cosine")
    cosine = train_behavior(data, _fold(0), bank, OBJECTS, cfg, CATALOG)
    n = len(seen)
    assert n % 4 == 0 and n >= 8
    np.testing.assert_allclose(seen, [cfg.lr * 0.5 * (1 + np.cos(np.pi * i / n)) for i in range(n)], rtol=1e-12)
    seen.clear()
    constant = train_behavior(data, _fold(0), bank, OBJECTS, dataclasses.replace(cfg, lr_schedule="constant"), CATALOG)
    assert seen == [cfg.lr] * n
    assert not _states_equal(cosine.model, constant.model, atol=1e-4)
    with pytest.raises(ValueError, match="unknown lr schedule 'linear'"):
        train_behavior(data, _fold(0), bank, OBJECTS, dataclasses.replace(cfg, lr_schedule="linear"), CATALOG)


def test_training_needs_the_catalog() -> None:
    """Early-stopping holdouts are drawn per category of the dataset's catalog: it is passed, never
    assumed."""
    with pytest.raises(TypeError):
        train_folds(_data(), [_fold(0)], _bank(), OBJECTS, CONFIG)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        train_behavior(_data(), _fold(0), _bank(), OBJECTS, CONFIG)  # type: ignore[call-arg]
