"""Look category recognition by input transform, over several training seeds (issue 10's look
target: the reproduced Sinapov 2014 look, 63.5 on the same features).

For each setting of ``dataset.transforms`` (the colour histogram as raw counts, through
``hellinger``, and through the default ``colour-marginals``, the features layout's
``DEFAULT_TRANSFORMS``): train look alone (both fusions, 5 folds) for each seed, probe (MLP and
linear), and print each fold-mean and the mean over seeds. Look is the one CY101 behavior with a
colour histogram, so the interactive behaviors are not affected by these settings.

    python benchmarks/bench_look.py [--data ../shared/data/cy101] [--seeds 0,1,2]

``--inputs`` asks where look's information is lost, on the default setting (``colour-marginals``)
and seed 0: the same probes (the paper's MLP and the linear one) on the standardised raw inputs,
each modality alone and together, beside the learned representation, and the baseline's SVM (one
context, nothing combined) on each of them.

    python benchmarks/bench_look.py --inputs

``--sweep`` trains look with other regularisation (dropout 0.3, weight decay 0.1, 20 epochs) beside
the default, over ``--seeds``, and scores each twice: on the test objects, and on held-out
*training* objects (one per category of each fold, never trained on; the test objects are not used),
the split a choice between settings may be made on.

    python benchmarks/bench_look.py --sweep

``--contexts`` asks what the baseline's combination of contexts gives, on validation folds (one
held-out training object per category, ``--validation 1``; the test objects are not used) over
``--seeds``: per modality (colour histogram, SURF) and for both, the baseline's context SVM on the
raw inputs and on MOSAIC's representation of a model trained on that modality alone
(``dataset.modalities``), MOSAIC's MLP probe on that representation, and the baseline's rule
(calibrated context SVMs weighted by their inner-fold accuracy) over the two single-modality
representations.

    python benchmarks/bench_look.py --contexts

``--cross-fit`` asks whether the probe loses by learning from representations of the very objects
the model was fitted on (a training object's representation sits nearer its target than a new
object's): on validation folds over ``--seeds``, both fusions, the probes fitted on each training
object's *out-of-fold* representation (from one of three inner models, each trained without a third
of the fold's training objects per category) beside the usual in-sample ones; the held-out objects
are embedded by the fold's model, or by the mean of its inner models.

    python benchmarks/bench_look.py --cross-fit

``--ensemble`` asks how much of look's gap is one model's variance: on validation folds over
``--seeds`` (the validation splits and probe seeds), both fusions, five look models per fold trained
with training seeds 100-104, each alone and their representations averaged (3 and 5 of them,
renormalised) or concatenated (3), under the same MLP probe.

    python benchmarks/bench_look.py --ensemble

``--probe-inputs`` asks whether the probe, rather than the representation, holds look back: on
validation folds over ``--seeds``, both fusions, one look model per fold, the MLP probe on its
representations as trained, centred (the fold's mean training representation removed, renormalised)
or standardised per dimension (by the training rows), each with the default probe settings, lr 1e-2,
or 200 epochs.

    python benchmarks/bench_look.py --probe-inputs

``--tokens`` asks whether the baseline's rule (one classifier per context, combined by each
context's reliability) helps inside a model: on validation folds over ``--seeds``, both fusions, one
look model per fold, the MLP probe on its fused vector (the default probe input), on each modality's
token of it alone, and the tokens' probes combined, their probabilities summed with equal weights or
weighted by the reliability of the modality's raw inputs to the power 4
(``mosaic.tasks.reliability``, the fold's fitted objects only).

    python benchmarks/bench_look.py --tokens

``--zero-shot`` asks whether the text space itself recognises look's categories where the probe does
not: on validation folds over ``--seeds``, both fusions, one look model per fold, each trial's
unified representation matched to its nearest category phrase ("a ball", with the catalog's category
synonyms averaged: the category unit of the training targets), raw and centred (each category's mean
similarity over the fold's training rows removed), beside the MLP probe on the fused vector and the
two combined (the probe's log-probabilities plus ``LAMBDA`` times the log-softmax of the centred
similarities at scale ``SCALE``).

    python benchmarks/bench_look.py --zero-shot

``--transforms`` chooses look's colour input transform (``dataset.transforms``) on validation folds
over ``--seeds``: for raw counts, ``hellinger`` and ``colour-marginals`` (the joint 8 x 8 x 8
histogram's three per-channel marginals, Hellinger-mapped), MOSAIC's MLP probe on the fused vector
(the default probe input) and on the unified representation, both fusions, beside the same MLP probe
on the transformed raw inputs and the baseline's rule (one SVM per context, weighted by inner-fold
accuracy) on them, and the MLP probe and the baseline's SVM on the transformed colour histogram
alone.

    python benchmarks/bench_look.py --transforms
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from mosaic.catalog import get_fold, n_folds
from mosaic.config import DatasetConfig, RunConfig
from mosaic.data.loading import load_dataset
from mosaic.pipeline import train_run
from mosaic.rundir import RunDir
from mosaic.tasks.category import _behavior_inputs, evaluate_category, probe_folds

REPO = Path(__file__).resolve().parents[1]
SETTINGS = {"raw counts": {}, "hellinger": {"color": "hellinger"},
            "colour-marginals (default)": {"color": "colour-marginals"}}


def look_accuracy(data: str, transforms: dict, seed: int, out: Path) -> dict[tuple[str, str], float]:
    cfg = RunConfig(out=str(out), dataset=DatasetConfig(root=data, transforms=transforms), behaviors=["look"])
    cfg.train.seed = cfg.probe.seed = seed
    train_run(cfg, progress=False)
    return {(r["method"], r["probe"]): r["mean"] for r in evaluate_category(out) if r["behavior"] == "look"}


def _fold_rows(objects: np.ndarray, catalog) -> tuple[list[np.ndarray], list[np.ndarray]]:
    folds = [get_fold(k, catalog) for k in range(n_folds(catalog))]
    return ([np.flatnonzero(np.isin(objects, f.train)) for f in folds],
            [np.flatnonzero(np.isin(objects, f.test)) for f in folds])


def _svm_accuracy(xs: list[np.ndarray], ys: list[np.ndarray], train: list, test: list) -> float:
    """The baseline's SVM (its standardiser, RBF SVM with its C and gamma rule, one-vs-one votes)
    per fold, as one context with no combination."""
    from mosaic.baselines.sinapov import RBFSVM, SinapovConfig, pair_scores, pair_votes
    from mosaic.data.transforms import Standardizer

    config, accs = SinapovConfig(), []
    for x, y, tr, te in zip(xs, ys, train, test, strict=True):
        st, n = Standardizer.fit(x[tr]), int(y.max()) + 1
        svm = RBFSVM(config.C, config.gamma).fit(st.transform(x[tr]), y[tr])
        accs.append((pair_votes(pair_scores(svm, st.transform(x[te]), n), n).argmax(1) == y[te]).mean())
    return float(np.mean(accs) * 100)


def compare_inputs(data: str, out: Path) -> dict[str, dict[str, float]]:
    """Look accuracy (%, mean over folds) of each classifier on each input: raw modalities and the
    representation."""
    cfg = RunConfig(out=str(out), dataset=DatasetConfig(root=data), behaviors=["look"])
    run = RunDir(train_run(cfg, progress=False).root)
    catalog = run.catalog()
    raw = load_dataset(cfg.dataset, ["look"], progress=False)["look"]
    index = {c: i for i, c in enumerate(catalog.categories)}
    y = np.array([index[catalog.category_of(o)] for o in raw.objects])
    keys = list(zip(raw.objects.tolist(), raw.trials.tolist(), strict=True))
    train, test = _fold_rows(raw.objects, catalog)
    inputs = {"+".join(ms): np.concatenate([np.asarray(raw.modalities[m], np.float64) for m in ms], 1)
              for ms in [list(raw.modalities)] + [[m] for m in raw.modalities]}
    table: dict[str, dict[str, float]] = {}
    for name, x in inputs.items():
        table[f"raw {name}"] = {"svm": _svm_accuracy([x] * len(train), [y] * len(train), train, test)}
        for kind in ("mlp", "linear"):
            preds = probe_folds([x.astype(np.float32)] * len(train), y, keys, train, test, len(catalog.categories),
                                dataclasses.replace(cfg.probe, kind=kind))
            table[f"raw {name}"][kind] = float(np.mean([p.accuracy for p in preds]) * 100)
    category = {(r["method"], r["probe"]): r["mean"] for r in evaluate_category(out) if r["behavior"] == "look"}
    for method in run.methods():  # each fold's own representation file and rows, as the probes read them
        rows = _behavior_inputs(run, method, tuple(sorted(run.trained_units(method))), "look", catalog)
        table[f"representation {method}"] = {"svm": _svm_accuracy(rows.features, rows.labels, rows.train_rows,
                                                                  rows.test_rows),
                                             "mlp": category[(method, "mlp")], "linear": category[(method, "linear")]}
    return table


def _look_setup(data: str, transforms: dict | None = None) -> tuple:
    """The default run config on look alone (its input transforms ``transforms``, else the
    layout's), its catalog, look's rows, their description bank, the rows' category labels and
    (object, trial) keys: what training look's members and probing them take."""
    from mosaic.data.loading import dataset_catalog
    from mosaic.text.encoders import load_text_encoder
    from mosaic.training.text_targets import description_bank

    base = RunConfig(out="unused", dataset=DatasetConfig(root=data, transforms=transforms), behaviors=["look"])
    catalog = dataset_catalog(base.dataset)
    look = load_dataset(base.dataset, ["look"], progress=False)["look"]
    bank = description_bank(load_text_encoder(base.train.text_encoder), catalog.names, ["look"],
                            base.train.n_descriptions, base.train.seed, catalog=catalog,
                            recipe=base.train.descriptions_recipe)["look"]
    index = {c: i for i, c in enumerate(catalog.categories)}
    y = np.array([index[catalog.category_of(o)] for o in look.objects])
    keys = list(zip(look.objects.tolist(), look.trials.tolist(), strict=True))
    return base, catalog, look, bank, y, keys


SWEEP = {"default": {}, "dropout 0.3": {"train.model.dropout": 0.3}, "weight decay 0.1": {"train.weight_decay": 0.1},
         "20 epochs": {"train.epochs": 20}}


def sweep(data: str, seeds: list[int]) -> dict:
    """Per fusion and setting: look accuracy (%, MLP probe) on held-out training objects and on the
    test objects, per seed."""
    from mosaic.catalog import Fold
    from mosaic.config import with_overrides
    from mosaic.training.trainer import Member, split_holdout, train_members

    base, catalog, look, bank, y, keys = _look_setup(data)
    folds = [get_fold(k, catalog) for k in range(n_folds(catalog))]

    def accuracy(fs: list, tc, seed: int) -> float:
        reps = [r.reps for r in train_members([Member(look, bank, f) for f in fs], catalog.names, tc, catalog)]
        train, test = ([np.flatnonzero(np.isin(look.objects, getattr(f, part))) for f in fs]
                       for part in ("train", "test"))
        preds = probe_folds(reps, y, keys, train, test, len(catalog.categories),
                            dataclasses.replace(base.probe, seed=seed), member_seeds=[f.index for f in fs])
        return float(np.mean([p.accuracy for p in preds]) * 100)

    out: dict = {}
    for fusion in base.fusions:
        for name, overrides in SWEEP.items():
            cells = {"validation": [], "test": []}
            for seed in seeds:
                cfg = with_overrides(base, {**overrides, "train.seed": seed, "train.model.fusion": fusion})
                inner = [Fold(f.index, *map(tuple, split_holdout(f.train, 1, 1000 + seed + f.index, catalog)))
                         for f in folds]
                cells["validation"].append(accuracy(inner, cfg.train, seed))
                cells["test"].append(accuracy(folds, cfg.train, seed))
            out[f"{fusion}, {name}"] = cells
            print(f"{fusion}, {name}: " + ", ".join(f"{k} {np.mean(v):.1f} ({', '.join(f'{x:.1f}' for x in v)})"
                                                  for k, v in cells.items()), flush=True)
    return out


def contexts(data: str, seeds: list[int], root: Path) -> dict:
    """Per seed, look accuracy (%, mean over validation folds) of the baseline and of MOSAIC by
    modality: each row is a "behavior" of the baseline's own fold (``sinapov.run_fold``), whose
    modalities are its contexts."""
    from mosaic.baselines.sinapov import SinapovConfig, run_fold
    from mosaic.data.behavior_data import BehaviorData

    config = SinapovConfig()
    raw = load_dataset(DatasetConfig(root=data), ["look"], progress=False)["look"]
    mods = list(raw.modalities)
    both = " + ".join(mods)

    def rows(contexts: dict[str, np.ndarray]) -> BehaviorData:
        return BehaviorData("look", raw.objects, raw.trials, contexts)

    out: dict = {}
    for seed in seeds:
        runs = {}
        for name, chosen in [("both", None)] + [(m, [m]) for m in mods]:
            cfg = RunConfig(out=str(root / f"{seed}-{name}"), dataset=DatasetConfig(root=data, modalities=chosen),
                            behaviors=["look"], fusions=["attention"], validation=1)
            cfg.train.seed = cfg.probe.seed = seed
            train_run(cfg, progress=False)
            runs[name] = RunDir(cfg.out)
            out.setdefault(f"MOSAIC {name}, MLP probe", []).append(
                next(r["mean"] for r in evaluate_category(cfg.out) if r["behavior"] == "look" and r["probe"] == "mlp"))
        catalog = runs["both"].catalog()  # the validation split, the same for every run of this seed
        labels = {o: catalog.category_of(o) for o in catalog.names}
        cells: dict[str, list[float]] = {}
        for k in range(n_folds(catalog)):
            fold = get_fold(k, catalog)
            reps = {}
            for name, run in runs.items():
                objects, _, reps[name] = run.load_unit("mosaic", k, "look")
                assert (objects == raw.objects).all(), "a modality ablation keeps the rows of the full dataset"
            contexts = {f"raw {m}, context SVM": rows({m: np.asarray(raw.modalities[m], np.float64)}) for m in mods}
            contexts |= {f"MOSAIC {name}, context SVM": rows({name: r}) for name, r in reps.items()}
            contexts[f"raw {both}, baseline's combination"] = rows(
                {m: np.asarray(raw.modalities[m], np.float64) for m in mods})
            contexts[f"MOSAIC {both}, baseline's combination"] = rows({m: reps[m] for m in mods})
            result = run_fold(contexts, fold.train, fold.test, labels, config, fold=k)
            for name, acc in result.behaviors.items():
                cells.setdefault(name, []).append(acc)
        for name, v in cells.items():
            out.setdefault(name, []).append(float(np.mean(v)))
        print(f"seed {seed}: " + ", ".join(f"{n} {v[-1]:.1f}" for n, v in out.items()), flush=True)
    return out


def _validation_rows(catalog, look, seed: int) -> tuple[list, list[np.ndarray], list[np.ndarray]]:
    """The validation folds of ``seed`` (one held-out training object per category) and, per fold,
    look's rows of its fitted and its held-out objects."""
    from mosaic.catalog.folds import validation_catalog

    split = validation_catalog(catalog, 1, seed)
    folds = [get_fold(k, split) for k in range(n_folds(split))]
    train, test = ([np.flatnonzero(np.isin(look.objects, getattr(f, part))) for f in folds]
                   for part in ("train", "test"))
    return folds, train, test


def _validation_models(base, catalog, look, bank, seeds: list[int]):
    """For each seed and fusion, one look model per validation fold of that seed, trained with that
    seed: yields ``(seed, folds, train_rows, test_rows, fusion, results)`` (``results``: one
    ``TrainResult`` a fold)."""
    from mosaic.config import with_overrides
    from mosaic.training.trainer import Member, train_members

    for seed in seeds:
        folds, train, test = _validation_rows(catalog, look, seed)
        for fusion in base.fusions:
            tc = with_overrides(base, {"train.seed": seed, "train.model.fusion": fusion}).train
            yield seed, folds, train, test, fusion, train_members([Member(look, bank, f) for f in folds],
                                                                   catalog.names, tc, catalog)
        print(f"seed {seed} done", flush=True)


CROSS_FIT_GROUPS = 3  # inner groups per category: a validation fold trains on 3 objects of most categories


def cross_fit(data: str, seeds: list[int]) -> dict:
    """Per fusion, rule and probe: look accuracy (%, mean over validation folds) per seed."""
    from mosaic.catalog import Fold
    from mosaic.config import with_overrides
    from mosaic.tasks.reliability import inner_groups
    from mosaic.training.trainer import Member, train_members

    base, catalog, look, bank, y, keys = _look_setup(data)
    index = {c: i for i, c in enumerate(catalog.categories)}
    out: dict = {}
    for seed in seeds:
        folds, train, test = _validation_rows(catalog, look, seed)
        for fusion in base.fusions:
            tc = with_overrides(base, {"train.seed": seed, "train.model.fusion": fusion}).train
            fold_models = train_members([Member(look, bank, f) for f in folds], catalog.names, tc, catalog)
            inner = []
            for f in folds:
                objects = np.array(f.train)
                groups = inner_groups(objects, [index[catalog.category_of(o)] for o in objects], CROSS_FIT_GROUPS,
                                      seed * 1000 + f.index)
                inner += [Fold(f.index, tuple(objects[groups != g]), tuple(objects[groups == g]))
                          for g in range(CROSS_FIT_GROUPS)]
            inner_models = train_members([Member(look, bank, f) for f in inner], catalog.names, tc, catalog)
            rules = {"in-sample": [r.reps for r in fold_models], "cross-fit": [], "cross-fit, inner mean": []}
            for i, f in enumerate(folds):
                oof, mean = fold_models[i].reps.copy(), np.zeros_like(fold_models[i].reps)
                for fold, model in zip(inner, inner_models, strict=True):
                    if fold.index == f.index:
                        held = np.isin(look.objects, fold.test)
                        oof[held] = model.reps[held]
                        mean += model.reps
                rules["cross-fit"].append(oof)
                both = oof.copy()
                both[test[i]] = (mean / np.linalg.norm(mean, axis=1, keepdims=True))[test[i]]
                rules["cross-fit, inner mean"].append(both)
            for kind in ("mlp", "linear"):
                probe = dataclasses.replace(base.probe, kind=kind, seed=seed)
                for rule, reps in rules.items():
                    preds = probe_folds(reps, y, keys, train, test, len(catalog.categories), probe,
                                        member_seeds=[f.index for f in folds])
                    out.setdefault(f"{fusion}, {rule}, {kind}", []).append(
                        float(np.mean([p.accuracy for p in preds]) * 100))
        print(f"seed {seed}: " + ", ".join(f"{n} {v[-1]:.1f}" for n, v in out.items()), flush=True)
    return out


ENSEMBLE_SEEDS = (100, 101, 102, 103, 104)  # training seeds apart from the probe and validation seeds


def _mlp_accuracy(reps: list[np.ndarray], labels: np.ndarray, keys: list, train: list, test: list, n_classes: int,
                  probe, folds: list) -> float:
    """Mean accuracy (%) over folds of the probe fitted on each fold's training rows of ``reps``."""
    preds = probe_folds(reps, labels, keys, train, test, n_classes, probe, member_seeds=[f.index for f in folds])
    return float(np.mean([p.accuracy for p in preds]) * 100)


def ensemble(data: str, seeds: list[int]) -> dict:
    """Per fusion and rule: look accuracy (%, MLP probe, mean over validation folds) per validation
    seed."""
    from mosaic.config import with_overrides
    from mosaic.training.trainer import Member, train_members

    base, catalog, look, bank, y, keys = _look_setup(data)
    out: dict = {}
    for seed in seeds:
        folds, train, test = _validation_rows(catalog, look, seed)

        probe = dataclasses.replace(base.probe, seed=seed)
        accuracy = functools.partial(_mlp_accuracy, labels=y, keys=keys, train=train, test=test,
                                     n_classes=len(catalog.categories), probe=probe, folds=folds)
        for fusion in base.fusions:
            models = []  # per training seed, per fold: its representations
            for s in ENSEMBLE_SEEDS:
                tc = with_overrides(base, {"train.seed": s, "train.model.fusion": fusion}).train
                models.append([r.reps for r in train_members([Member(look, bank, f) for f in folds], catalog.names,
                                                             tc, catalog)])
            rules = {"one model (mean of 5)": float(np.mean([accuracy(m) for m in models]))}
            for n in (3, 5):
                mean = [sum(m[k] for m in models[:n]) for k in range(len(folds))]
                rules[f"mean of {n}"] = accuracy([r / np.linalg.norm(r, axis=1, keepdims=True) for r in mean])
            rules["concatenation of 3"] = accuracy([np.concatenate([m[k] for m in models[:3]], 1)
                                                    for k in range(len(folds))])
            for rule, acc in rules.items():
                out.setdefault(f"{fusion}, {rule}", []).append(acc)
        print(f"seed {seed}: " + ", ".join(f"{n} {v[-1]:.1f}" for n, v in out.items()), flush=True)
    return out


PROBE_INPUTS = ("as trained", "centred", "standardised")
PROBE_SETTINGS = {"default": {}, "lr 1e-2": {"lr": 1e-2}, "200 epochs": {"epochs": 200}}


def _probe_input(reps: list[np.ndarray], train: list[np.ndarray], how: str) -> list[np.ndarray]:
    """Each fold's representations as the probe would see them: as trained, without the mean of the
    fold's training rows (renormalised), or standardised per dimension by those rows."""
    if how == "as trained":
        return reps
    out = []
    for r, rows in zip(reps, train, strict=True):
        shifted = r - r[rows].mean(0)
        out.append(shifted / np.linalg.norm(shifted, axis=1, keepdims=True) if how == "centred"
                   else shifted / (r[rows].std(0) + 1e-6))
    return out


def probe_inputs(data: str, seeds: list[int]) -> dict:
    """Per fusion, probe input and probe setting: look accuracy (%, MLP probe, mean over validation
    folds) per seed, from one look model per fold and seed."""
    base, catalog, look, bank, y, keys = _look_setup(data)
    out: dict = {}
    for seed, folds, train, test, fusion, results in _validation_models(base, catalog, look, bank, seeds):
        reps = [r.reps for r in results]
        for how in PROBE_INPUTS:
            for name, change in PROBE_SETTINGS.items():
                probe = dataclasses.replace(base.probe, seed=seed, **change)
                acc = _mlp_accuracy(_probe_input(reps, train, how), y, keys, train, test,
                                    len(catalog.categories), probe, folds)
                out.setdefault(f"{fusion}, {how}, {name}", []).append(acc)
    return out


def tokens(data: str, seeds: list[int]) -> dict:
    """Per fusion and probe input: look accuracy (%, MLP probe, mean over validation folds) per
    seed."""
    from mosaic.tasks.reliability import input_reliability, reliability_weight

    base, catalog, look, bank, y, keys = _look_setup(data)
    mods, n_classes = list(look.modalities), len(catalog.categories)
    out: dict = {}
    for seed, folds, train, test, fusion, results in _validation_models(base, catalog, look, bank, seeds):
        probe = dataclasses.replace(base.probe, seed=seed)
        fused = [r.fused for r in results]
        width = fused[0].shape[1] // len(mods)  # the fused vector holds one block per modality token
        fits = functools.partial(probe_folds, labels=y, keys=keys, train_rows=train, test_rows=test,
                                 n_classes=n_classes, config=probe, member_seeds=[f.index for f in folds])
        out.setdefault(f"{fusion}, fused vector", []).append(np.mean([p.accuracy for p in fits(fused)]) * 100)
        per = {m: fits([x[:, j * width:(j + 1) * width] for x in fused]) for j, m in enumerate(mods)}
        for m, ps in per.items():
            out.setdefault(f"{fusion}, {m} token alone", []).append(np.mean([p.accuracy for p in ps]) * 100)
        for power in (0.0, probe.reliability_power):
            accs = []
            for i, f in enumerate(folds):
                rows = train[i]
                w = {m: reliability_weight(input_reliability(look.modalities[m][rows], y[rows], look.objects[rows],
                                                             n_classes, seed=probe.seed * 1000 + f.index), power)
                     for m in mods}
                total = sum(w[m] * per[m][i].proba for m in mods)
                accs.append(float((total.argmax(1) == per[mods[0]][i].labels).mean()))
            out.setdefault(f"{fusion}, tokens combined (power {power:g})", []).append(np.mean(accs) * 100)
    return out


ZERO_SHOT_MIXES = ((0.5, 10.0), (1.0, 10.0), (0.5, 30.0))  # (LAMBDA, SCALE) of the combination


def category_phrases(catalog, encoder) -> np.ndarray:
    """``(n_categories, dim)``: each category's phrase ("a ball") and its synonyms embedded,
    averaged, normalised (the category unit of the ``factored`` recipes)."""
    from mosaic.text.descriptions import article

    rows = []
    for c in catalog.categories:
        e = encoder.encode([f"{article(w)} {w}" for w in catalog.category_words(c)]).mean(0)
        rows.append(e / np.linalg.norm(e))
    return np.stack(rows)


def zero_shot(data: str, seeds: list[int]) -> dict:
    """Per fusion and rule: look accuracy (%, mean over validation folds) per seed."""
    from scipy.special import log_softmax

    from mosaic.text.encoders import load_text_encoder

    base, catalog, look, bank, y, keys = _look_setup(data)
    phrases = category_phrases(catalog, load_text_encoder(base.train.text_encoder))
    out: dict = {}
    for seed, folds, train, test, fusion, results in _validation_models(base, catalog, look, bank, seeds):
        probe = dataclasses.replace(base.probe, seed=seed)
        preds = probe_folds([r.fused for r in results], y, keys, train, test, len(catalog.categories), probe,
                            member_seeds=[f.index for f in folds])
        cells: dict[str, list[float]] = {}
        for r, p, tr, te in zip(results, preds, train, test, strict=True):
            sim = r.reps[te] @ phrases.T
            centred = sim - (r.reps[tr] @ phrases.T).mean(0)
            cells.setdefault("zero-shot", []).append((sim.argmax(1) == y[te]).mean())
            cells.setdefault("zero-shot, centred", []).append((centred.argmax(1) == y[te]).mean())
            cells.setdefault("MLP probe (fused vector)", []).append(p.accuracy)
            for lam, scale in ZERO_SHOT_MIXES:
                mixed = np.log(p.proba + 1e-12) + lam * log_softmax(scale * centred, axis=1)
                cells.setdefault(f"probe x zero-shot (lambda {lam:g}, scale {scale:g})", []).append(
                    (mixed.argmax(1) == y[te]).mean())
        for name, v in cells.items():
            out.setdefault(f"{fusion}, {name}", []).append(float(np.mean(v)) * 100)
    return out


def colour_transforms(data: str, seeds: list[int]) -> dict:
    """Per transform and classifier: look accuracy (%, mean over validation folds) per seed."""
    from mosaic.baselines.sinapov import SinapovConfig, run_fold
    from mosaic.data.behavior_data import BehaviorData

    out: dict = {}
    for label, chosen in SETTINGS.items():
        base, catalog, look, bank, y, keys = _look_setup(data, chosen)
        labels = {o: catalog.category_of(o) for o in catalog.names}
        inputs = np.concatenate([np.asarray(a, np.float32) for a in look.modalities.values()], 1)
        colour = np.asarray(look.modalities["color"], np.float32)
        raw = {"look": BehaviorData("look", look.objects, look.trials,
                                    {m: np.asarray(a, np.float64) for m, a in look.modalities.items()})}
        for seed, folds, train, test, fusion, results in _validation_models(base, catalog, look, bank, seeds):
            probe = dataclasses.replace(base.probe, seed=seed)
            fits = functools.partial(_mlp_accuracy, labels=y, keys=keys, train=train, test=test,
                                     n_classes=len(catalog.categories), probe=probe, folds=folds)
            out.setdefault(f"{label}: MOSAIC {fusion}, fused vector", []).append(fits([r.fused for r in results]))
            out.setdefault(f"{label}: MOSAIC {fusion}, unified", []).append(fits([r.reps for r in results]))
            if fusion != base.fusions[0]:
                continue  # the raw inputs' classifiers do not depend on the fusion
            out.setdefault(f"{label}: raw inputs, MLP probe", []).append(fits([inputs] * len(folds)))
            out.setdefault(f"{label}: colour alone, MLP probe", []).append(fits([colour] * len(folds)))
            out.setdefault(f"{label}: colour alone, the baseline's SVM", []).append(_svm_accuracy(
                [colour.astype(np.float64)] * len(folds), [y] * len(folds), train, test))
            out.setdefault(f"{label}: raw inputs, baseline's rule", []).append(float(np.mean(
                [run_fold(raw, f.train, f.test, labels, SinapovConfig(), fold=f.index).behaviors["look"]
                 for f in folds])))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "cy101"))
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--inputs", action="store_true", help="compare classifiers on raw inputs and representations")
    ap.add_argument("--sweep", action="store_true", help="regularisation settings, on held-out training objects")
    ap.add_argument("--contexts", action="store_true", help="the baseline's combination of contexts, by modality")
    ap.add_argument("--cross-fit", action="store_true", help="probes fitted on out-of-fold representations")
    ap.add_argument("--ensemble", action="store_true", help="look models of several training seeds combined")
    ap.add_argument("--probe-inputs", action="store_true", help="the probe on centred or standardised "
                    "representations, and with other settings")
    ap.add_argument("--tokens", action="store_true", help="each modality token probed alone, and combined")
    ap.add_argument("--zero-shot", action="store_true", help="nearest category phrase in the text space, and "
                    "combined with the probe")
    ap.add_argument("--transforms", action="store_true", help="look's colour input transform (raw counts, hellinger, "
                    "the default colour-marginals), on validation folds")
    args = ap.parse_args()
    modes = {"cross_fit": cross_fit, "ensemble": ensemble, "probe_inputs": probe_inputs, "tokens": tokens,
             "zero_shot": zero_shot, "transforms": colour_transforms}
    chosen = [fn for name, fn in modes.items() if getattr(args, name)]
    if chosen:
        seeds = [int(s) for s in args.seeds.split(",")]
        run = chosen[0]
        table = run(args.data, seeds)
        print("| look, validation folds | " + " | ".join(f"seed {s}" for s in seeds) + " | mean |\n|---|"
              + "---|" * (len(seeds) + 1))
        for name, v in table.items():
            print(f"| {name} | " + " | ".join(f"{x:.1f}" for x in v) + f" | {np.mean(v):.1f} |")
        print(json.dumps({"seeds": seeds, "look": table}))
        return
    if args.contexts:
        seeds = [int(s) for s in args.seeds.split(",")]
        with tempfile.TemporaryDirectory() as tmp:
            table = contexts(args.data, seeds, Path(tmp))
        print("| look, validation folds | " + " | ".join(f"seed {s}" for s in seeds) + " | mean |\n|---|"
              + "---|" * (len(seeds) + 1))
        for name, v in sorted(table.items()):
            print(f"| {name} | " + " | ".join(f"{x:.1f}" for x in v) + f" | {np.mean(v):.1f} |")
        print(json.dumps({"seeds": seeds, "look": table}))
        return
    if args.sweep:
        print(json.dumps({"seeds": args.seeds, "look": sweep(args.data, [int(s) for s in args.seeds.split(",")])}))
        return
    if args.inputs:
        with tempfile.TemporaryDirectory() as tmp:
            table = compare_inputs(args.data, Path(tmp) / "run")
        print("| input | MLP probe | linear probe | RBF SVM |\n|---|---|---|---|")
        for name, r in table.items():
            print(f"| {name} | {r['mlp']:.1f} | {r['linear']:.1f} | {r['svm']:.1f} |")
        print(json.dumps({"look": table}))
        return
    seeds = [int(s) for s in args.seeds.split(",")]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, transforms in SETTINGS.items():
            t = time.time()
            runs = [look_accuracy(args.data, transforms, s, Path(tmp) / f"{len(results)}-{s}") for s in seeds]
            results[label] = {f"{m} ({p})": [r[(m, p)] for r in runs] for m, p in runs[0]}
            cells = ", ".join(f"{k} {np.mean(v):.1f} (seeds {', '.join(f'{x:.1f}' for x in v)})"
                              for k, v in results[label].items())
            print(f"{label}: {cells}  [{time.time() - t:.0f} s]", flush=True)
    print(json.dumps({"seeds": seeds, "look": results}))


if __name__ == "__main__":
    main()
