"""Category recognition with a probe on the frozen models' features of each trial
(``ProbeConfig.features``: the fused vector before the head, or the unified representation), per
behavior and combined."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.catalog import get_fold
from mosaic.config import ComputeConfig, ProbeConfig, RunConfig
from mosaic.engines import LocalEngine, RayEngine, make_engine, wants_gpu
from mosaic.io import atomic_path
from mosaic.records import CategoryRow
from mosaic.rundir import RunDir, evaluating, method_slug
from mosaic.tasks.probe import fit_probes, predict_proba
from mosaic.tasks.reliability import input_reliability, reliability_weight


@dataclass
class FoldPrediction:
    """One behavior's probe on one fold: test probabilities keyed by (object, trial), and
    accuracies."""

    keys: list[tuple[str, int]]
    proba: np.ndarray  # (n_test, n_classes)
    labels: np.ndarray  # (n_test,)
    train_accuracy: float
    weight: float | None = None  # this behavior's weight when behaviors are combined (None: train_accuracy)

    @property
    def combine_weight(self) -> float:
        return self.train_accuracy if self.weight is None else self.weight

    @property
    def accuracy(self) -> float:
        return float((self.proba.argmax(1) == self.labels).mean()) if len(self.labels) else float("nan")


def probe_folds(
    reps: list[np.ndarray], labels: np.ndarray | list[np.ndarray], keys: list[tuple[str, int]] | list[list],
    train_rows: list[np.ndarray], test_rows: list[np.ndarray], n_classes: int, config: ProbeConfig,
    device: str = "cpu", member_seeds: list[int] | None = None,
) -> list[FoldPrediction]:
    """Fit one probe per fold on its training rows (representations standardised with training
    statistics).

    ``labels`` and ``keys`` describe the rows of ``reps``: one for all folds, or a list with one per
    fold (each fold's representation file has its own rows). ``member_seeds``: each probe's seed
    (default its position; the fold index makes a behavior's probes the same whether fitted alone or
    beside other behaviors')."""
    per_fold = isinstance(labels, list)
    labels_of = labels if per_fold else [labels] * len(reps)
    keys_of = keys if per_fold else [keys] * len(reps)
    xs_train, xs_test = [], []
    for r, tr, te in zip(reps, train_rows, test_rows, strict=True):
        mu, sd = r[tr].mean(0), r[tr].std(0) + 1e-6
        xs_train.append((r[tr] - mu) / sd)
        xs_test.append((r[te] - mu) / sd)
    probe = fit_probes(xs_train, [y[tr] for y, tr in zip(labels_of, train_rows, strict=True)], n_classes, config,
                       device, member_seeds)
    p_train = predict_proba(probe, xs_train)
    p_test = predict_proba(probe, xs_test)
    out = []
    for i, (tr, te) in enumerate(zip(train_rows, test_rows, strict=True)):
        y, k = labels_of[i], keys_of[i]
        out.append(FoldPrediction(
            keys=[k[j] for j in te], proba=p_test[i], labels=y[te],
            train_accuracy=float((p_train[i].argmax(1) == y[tr]).mean()),
        ))
    return out


@dataclass(frozen=True)
class ProbeTask:
    """One method's probes of one kind: one probe per (behavior, fold), a behavior's folds in
    turn."""

    method: str
    kind: str
    folds: tuple[int, ...]
    behaviors: tuple[str, ...]


@dataclass(frozen=True)
class ProbeInputs:
    """``probe_folds``' inputs, one entry per probe: each probe's trial features, labels and
    (object, trial) keys, its fold's training and test rows, and its seed (its fold)."""

    features: list[np.ndarray]
    labels: list[np.ndarray]
    keys: list[list[tuple[str, int]]]
    train_rows: list[np.ndarray]
    test_rows: list[np.ndarray]
    seeds: list[int]

    def __len__(self) -> int:
        return len(self.features)

    def take(self, idx: list[int]) -> ProbeInputs:
        """The probes at ``idx``."""
        return ProbeInputs(*([part[i] for i in idx] for part in (self.features, self.labels, self.keys,
                                                                   self.train_rows, self.test_rows, self.seeds)))


@dataclass(frozen=True)
class ProbeBatch:
    """Probes of one task and one feature width, fitted in one batched call; ``cost`` orders the
    calls."""

    task: int
    probes: list[int]
    cost: float


def probe_inputs(run: RunDir, method: str, folds: tuple[int, ...], behaviors: tuple[str, ...], catalog,
                 features: str = "unified") -> ProbeInputs:
    """The inputs of every (behavior, fold) probe of a method, behaviors in turn, read once for all
    its probe kinds. Each fold's rows come from its own file: one fold's rows are never indexed by
    another's positions."""
    parts = [_behavior_inputs(run, method, folds, b, catalog, features) for b in behaviors]
    return ProbeInputs(*([x for p in parts for x in getattr(p, name)] for name in
                         ("features", "labels", "keys", "train_rows", "test_rows", "seeds")))


def _behavior_inputs(run: RunDir, method: str, folds: tuple[int, ...], behavior: str, catalog,
                     features: str = "unified") -> ProbeInputs:
    loaded = [run.load_unit(method, k, behavior, features) for k in folds]
    keys = [list(zip(o.tolist(), t.tolist(), strict=True)) for o, t, _ in loaded]
    index = {c: i for i, c in enumerate(catalog.categories)}
    labels = [np.array([index[catalog.category_of(o)] for o in x[0]], dtype=int) for x in loaded]
    fl = list(zip([x[0] for x in loaded], [get_fold(k, catalog) for k in folds], strict=True))
    dims = {x[2].shape[1] for x in loaded}
    if len(dims) > 1:
        raise ValueError(f"{run.root} {method} {behavior}: the folds' representations have different "
                         f"dimensions {sorted(dims)}")
    return ProbeInputs([x[2] for x in loaded], labels, keys, [np.flatnonzero(np.isin(o, f.train)) for o, f in fl],
                       [np.flatnonzero(np.isin(o, f.test)) for o, f in fl], list(folds))


def combine_behaviors(preds: dict[str, FoldPrediction]) -> FoldPrediction:
    """Sum each behavior's class probabilities weighted by its ``combine_weight`` (its reliability,
    else its probe's training accuracy: ``mosaic.tasks.reliability``), aligned by (object, trial).

    A test trial counts with whichever behaviors recorded it; labels must agree across behaviors.
    """
    if not preds:
        raise ValueError("no behaviors to combine")
    total: dict[tuple[str, int], np.ndarray] = {}
    label: dict[tuple[str, int], int] = {}
    for p in preds.values():
        for k, pr, y in zip(p.keys, p.proba, p.labels, strict=True):
            total[k] = total.get(k, 0.0) + p.combine_weight * pr
            if label.setdefault(k, int(y)) != int(y):
                raise ValueError(f"trial {k} has different labels across behaviors")
    keys = sorted(total)
    return FoldPrediction(
        keys=keys, proba=np.stack([total[k] for k in keys]), labels=np.array([label[k] for k in keys]),
        train_accuracy=float(np.mean([p.train_accuracy for p in preds.values()])),
    )


def summary_row(method: str, behavior: str, probe: str, accuracies: list[float]) -> dict:
    """A result row in percent: mean and (population) std over folds, and every fold's value."""
    a = np.array(accuracies, dtype=float) * 100
    return {"method": method, "behavior": behavior, "probe": probe, "mean": round(float(a.mean()), 2),
            "std": round(float(a.std()), 2), "folds": [round(float(v), 2) for v in a]}


def evaluate_category(run_path: str | Path, probes: list[str] | None = None,
                      probe_config: ProbeConfig | None = None, compute: ComputeConfig | None = None,
                      engine: LocalEngine | RayEngine | None = None, partial: bool = False) -> list[dict]:
    """Category recognition per behavior and "all" (the interactive behaviors combined), mean +- std
    over the run's folds; written to ``RUN/results/category*.{json,csv}``. The run is locked
    meanwhile.

    Args:
        run_path: a trained run. probes: the probe kinds (default: the run's ``probes``).
        probe_config: the probe settings (default: the run's ``probe``). compute: device and engine
        of the probes (default: the run's): one task per (method, probe kind),
            every behavior's folds trained together, the tasks side by side.
        engine: one already started (e.g. ``reproduce``'s, whose workers trained the models), else
            ``compute``'s own.
        partial: evaluate a run whose planned units are not all trained (its rows say ``"partial":
        true``);
            else such a run is refused (``mosaic.rundir.evaluating``).

    Returns:
        The rows (``mosaic.records.CategoryRow.to_json``), as saved.
    """
    with evaluating(run_path, partial) as (run, cfg):
        rows = _evaluate_category(run, cfg, probes, probe_config, compute, engine)
        if partial:
            rows = [{**r, "partial": True} for r in rows]
        run.write_rows("category", rows)
        return rows


def _evaluate_category(run: RunDir, cfg: RunConfig, probes: list[str] | None, probe_config: ProbeConfig | None,
                       compute: ComputeConfig | None, engine: LocalEngine | RayEngine | None) -> list[dict]:
    compute = compute or cfg.compute
    engine = engine or make_engine(compute)
    catalog = run.catalog()
    probes = probes or cfg.probes
    base = probe_config or cfg.probe
    tasks = []  # in the order of the rows
    for method in run.methods():
        units = run.trained_units(method)
        folds = tuple(sorted(units))
        behaviors = tuple(b for b in catalog.behavior_names if all(b in units[k] for k in folds))
        if folds and behaviors:
            tasks += [ProbeTask(method, kind, folds, behaviors) for kind in probes]
    inputs = {t.method: probe_inputs(run, t.method, t.folds, t.behaviors, catalog, base.features) for t in tasks}
    batches, calls = _probe_calls(tasks, inputs, base, len(catalog.categories), compute.device)
    order = sorted(range(len(calls)), key=lambda c: -batches[c].cost)
    # bit-identical in any process and at any torch thread count (checked), so they run side by side
    weights = _combine_weights(run, cfg, catalog, tasks, base)  # first: a missing input fails before the probes
    done: dict[int, list] = {i: [None] * len(inputs[t.method]) for i, t in enumerate(tasks)}
    for j, out in engine.map(probe_folds, [calls[c] for c in order], gpu=wants_gpu(compute), parallel=True):
        batch = batches[order[j]]
        for i, p in zip(batch.probes, out, strict=True):
            done[batch.task][i] = p
    rows, per_fold = [], []
    for i, task in enumerate(tasks):
        out, n = done[i], len(task.folds)
        preds = {b: out[j * n:(j + 1) * n] for j, b in enumerate(task.behaviors)}
        for b, ps in preds.items():
            for k, p in zip(task.folds, ps, strict=True):
                p.weight = weights.get((b, k))
        rows += _category_rows(task, preds, catalog, base, bool(weights))
        save_predictions(run, task.method, task.kind, list(task.folds), preds)
        per_fold += _fold_rows(task, preds)
    run.write_rows("category_folds", per_fold)
    return [r.to_json() for r in rows]


def _probe_calls(tasks: list[ProbeTask], inputs: dict[str, ProbeInputs], base: ProbeConfig, n_classes: int,
                 device: str) -> tuple[list[ProbeBatch], list[tuple]]:
    """One ``probe_folds`` call per (task, feature width): probes of one width are stacked in one
    batched probe (fused vectors are as wide as their behavior's modalities); each with its batch,
    whose cost orders them."""
    batches, calls = [], []
    for t, task in enumerate(tasks):
        x = inputs[task.method]
        probe = dataclasses.replace(base, kind=task.kind)
        for dim in dict.fromkeys(r.shape[1] for r in x.features):
            idx = [i for i, r in enumerate(x.features) if r.shape[1] == dim]
            batches.append(ProbeBatch(t, idx, len(idx) * dim * (probe.hidden if task.kind == "mlp" else n_classes)))
            part = x.take(idx)
            calls.append((part.features, part.labels, part.keys, part.train_rows, part.test_rows, n_classes, probe,
                          device, part.seeds))
    return batches, calls


def _category_rows(task: ProbeTask, preds: dict[str, list[FoldPrediction]], catalog, base: ProbeConfig,
                   reliability: bool) -> list[CategoryRow]:
    """A task's rows: one per behavior, and "all" of its interactive behaviors combined (naming
    them)."""
    rows = [CategoryRow(**summary_row(task.method, b, task.kind, [p.accuracy for p in preds[b]]),
                        features=base.features) for b in task.behaviors]
    inter = [b for b in task.behaviors if b in catalog.interactive_behaviors]
    if inter:
        combined = [combine_behaviors({b: preds[b][i] for b in inter}) for i in range(len(task.folds))]
        # the rule that weighed them (with fewer than two behaviors, their training accuracies)
        rows.append(CategoryRow(**summary_row(task.method, "all", task.kind, [c.accuracy for c in combined]),
                                features=base.features, combine="reliability" if reliability else "train-accuracy",
                                combine_power=base.reliability_power if reliability else None,
                                combines=tuple(inter)))
    return rows


def _fold_rows(task: ProbeTask, preds: dict[str, list[FoldPrediction]]) -> list[dict]:
    return [{"method": task.method, "behavior": b, "probe": task.kind, "fold": k,
             "accuracy": round(p.accuracy * 100, 2), "train_accuracy": round(p.train_accuracy * 100, 2),
             "weight": round(p.combine_weight, 4)}
            for b, ps in preds.items() for k, p in zip(task.folds, ps, strict=True)]


def _combine_weights(run: RunDir, cfg: RunConfig, catalog, tasks: list[ProbeTask], probe: ProbeConfig
                     ) -> dict[tuple[str, int], float]:
    """``{(behavior, fold): weight}`` of the interactive behaviors "all" combines, by
    ``probe.combine`` (``mosaic.tasks.reliability``); empty where the probes' training accuracies
    weigh them (``train-accuracy``, or fewer than two behaviors to combine)."""
    probe.validate("probe")
    wanted = sorted({(b, k) for t in tasks for b in t.behaviors if b in catalog.interactive_behaviors
                     for k in t.folds})
    if probe.combine != "reliability" or len({b for b, _ in wanted}) < 2:
        return {}
    from mosaic.data.loading import load_dataset

    try:
        data = load_dataset(cfg.dataset, sorted({b for b, _ in wanted}), progress=False, compute=cfg.compute)
    except (FileNotFoundError, OSError) as e:
        raise FileNotFoundError(f"{run.root}: the behaviors' weights (probe.combine: reliability) are estimated "
                                f"from the run's inputs, which could not be read ({e}); make the data available "
                                "or combine by the probes' training accuracy (--combine train-accuracy)") from e
    index = {c: i for i, c in enumerate(catalog.categories)}
    out = {}
    for b, k in wanted:
        d = data[b]
        rows = d.rows_of(get_fold(k, catalog).train)  # the fold's training objects, as the probe's
        x = np.concatenate([a[rows].reshape(len(rows), -1) for a in d.modalities.values()], axis=1)
        labels = np.array([index[catalog.category_of(o)] for o in d.objects[rows]], dtype=int)
        r = input_reliability(x, labels, d.objects[rows], len(catalog.categories), seed=probe.seed * 1000 + k)
        out[(b, k)] = reliability_weight(r, probe.reliability_power)
    return out


def save_predictions(run: RunDir, method: str, probe: str, folds: list[int],
                     preds: dict[str, list[FoldPrediction]]) -> None:
    """Every test trial's class probabilities, per behavior and fold, for reports and behavior
    selection: ``RUN/results/predictions/<method>_<probe>.npz`` (arrays
    ``<behavior>/<fold>/{objects,trials,proba,labels, train_accuracy}``)."""
    arrays = {}
    for b, ps in preds.items():
        for k, p in zip(folds, ps, strict=True):
            arrays[f"{b}/{k}/objects"] = np.array([o for o, _ in p.keys], dtype=str)
            arrays[f"{b}/{k}/trials"] = np.array([t for _, t in p.keys], dtype=np.int64)
            arrays[f"{b}/{k}/proba"] = p.proba.astype(np.float32)
            arrays[f"{b}/{k}/labels"] = p.labels.astype(np.int64)
            arrays[f"{b}/{k}/train_accuracy"] = np.array(p.train_accuracy)
            if p.weight is not None:
                arrays[f"{b}/{k}/weight"] = np.array(p.weight)
    with atomic_path(run.results_dir / "predictions" / f"{method_slug(method)}_{probe}.npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)


def load_predictions(run: RunDir, method: str, probe: str) -> dict[str, dict[int, FoldPrediction]]:
    """``{behavior: {fold: FoldPrediction}}`` as saved by ``evaluate_category``."""
    p = run.results_dir / "predictions" / f"{method_slug(method)}_{probe}.npz"
    if not p.exists():
        raise FileNotFoundError(f"{p} does not exist; run mosaic evaluate category --run {run.root} first")
    out: dict[str, dict[int, FoldPrediction]] = {}
    with np.load(p, allow_pickle=False) as z:
        for name in z.files:
            b, k, field = name.rsplit("/", 2)
            if field != "proba":
                continue
            pre = f"{b}/{k}/"
            keys = list(zip(z[pre + "objects"].tolist(), z[pre + "trials"].tolist(), strict=True))
            weight = float(z[pre + "weight"]) if pre + "weight" in z.files else None  # saved before weights
            out.setdefault(b, {})[int(k)] = FoldPrediction(keys, z[pre + "proba"], z[pre + "labels"],
                                                           float(z[pre + "train_accuracy"]), weight)
    return out
