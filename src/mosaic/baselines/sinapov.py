"""Sinapov et al. (2014) baseline: one RBF-kernel SVM per (behavior, modality) context, combined by
accuracy.

Protocol, per outer object fold:

* every context is standardised with its training rows only (:class:`Standardizer`, NaN -> training
  mean);
* an inner cross-validation over the *training objects* (grouped by object, one object of each
  category per inner fold, seeded) gives out-of-fold one-vs-one decision values; on them one Platt
  sigmoid per class pair is fitted, and pairwise coupling (Wu, Lin & Weng 2004) turns the pairs into
  class probabilities. This is what ``SVC(probability=True)`` does, but calibrated on unseen objects
  and without its extra internal 5-fold refits (3.5x faster; that option is also deprecated since
  scikit-learn 1.9);
* the context's weight is its inner-CV accuracy: that of the SVMs' own (vote) predictions out of
  fold, an honest estimate, unlike the calibrated probabilities, which are fitted on those same
  scores;
* a behavior predicts ``argmax_c sum_m w_m p_m(c)`` over its modalities;
* "all" sums ``w p`` over every context of the combined (interactive) behaviors per test trial,
  aligned by ``(object, trial)``: each test trial present in at least one behavior is scored with
  whichever behaviors have it (the union of trials, not only the trials every behavior has).

Accuracies are percentages over test trials.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from sklearn.svm import SVC

from mosaic.data.behavior_data import BehaviorData
from mosaic.data.transforms import Standardizer

METHOD = "sinapov2014"
PROBE = "svm"
ALL = "all"


@dataclass(frozen=True)
class SinapovConfig:
    """SVM hyper-parameters (fixed a priori, not tuned) and the inner cross-validation."""

    C: float = 1.0
    gamma: str | float = "scale"
    inner_folds: int = 4
    seed: int = 0

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class ContextFit:
    """A trained context: its training-row standardizer, SVM, pairwise calibration and inner-CV
    weight."""

    standardizer: Standardizer
    svm: RBFSVM
    n_classes: int
    calibration: PairwiseSigmoids
    weight: float

    def scores(self, x: np.ndarray) -> np.ndarray:
        """One-vs-one decision values ``(n, P)`` of raw (unstandardised) rows."""
        return pair_scores(self.svm, self.standardizer.transform(x), self.n_classes)

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """Calibrated class probabilities ``(n, n_classes)`` of raw rows."""
        return couple_pairwise(self.calibration.pair_probabilities(self.scores(x)), self.n_classes)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """The SVM's own class predictions (most one-vs-one votes)."""
        return pair_votes(self.scores(x), self.n_classes).argmax(axis=1)


@dataclass
class ContextResult:
    """One context in one fold: its SVM's test accuracy (%) and inner-CV weight (that accuracy, a
    fraction)."""

    accuracy: float
    weight: float


@dataclass
class FoldResult:
    """Everything one outer fold produced; ``all`` is None when no behavior is combined."""

    fold: int
    contexts: dict[str, dict[str, ContextResult]]
    behaviors: dict[str, float]
    all: float | None
    all_behaviors: list[str]
    n_test: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> FoldResult:
        contexts = {b: {m: ContextResult(**c) for m, c in mods.items()} for b, mods in d["contexts"].items()}
        return cls(int(d["fold"]), contexts, {b: float(v) for b, v in d["behaviors"].items()},
                   None if d["all"] is None else float(d["all"]), list(d["all_behaviors"]),
                   {k: int(v) for k, v in d.get("n_test", {}).items()})


def class_pairs(n_classes: int) -> np.ndarray:
    """The one-vs-one pairs ``(i, j), i < j`` in scikit-learn's column order, shape ``(P, 2)``."""
    return np.array([(i, j) for i in range(n_classes) for j in range(i + 1, n_classes)], dtype=np.int64).reshape(-1, 2)


def pair_scores(svm: SVC | RBFSVM, x: np.ndarray, n_classes: int) -> np.ndarray:
    """One-vs-one decision values ``(n, P)`` over all class pairs (positive: the pair's first
    class).

    Pairs the SVM did not train (a class absent from its training rows) are NaN.
    """
    d = svm.decision_function(x).reshape(x.shape[0], -1)
    if len(svm.classes_) == 2:  # binary SVC: positive means classes_[1]
        d = -d
    index = {tuple(p): k for k, p in enumerate(class_pairs(n_classes).tolist())}
    out = np.full((x.shape[0], len(index)), np.nan)
    trained = svm.classes_
    cols = [index[(int(trained[a]), int(trained[b]))] for a, b in class_pairs(len(trained)).tolist()]
    out[:, cols] = d
    return out


@dataclass
class PairwiseSigmoids:
    """Platt sigmoids ``P(first class | pair, f) = 1 / (1 + exp(-(a f + b)))``, one per class
    pair."""

    a: np.ndarray
    b: np.ndarray

    @classmethod
    def fit(cls, scores: np.ndarray, y: np.ndarray, n_classes: int, iterations: int = 50) -> PairwiseSigmoids:
        """Fit on out-of-fold pair scores with Platt's smoothed targets (Newton steps, all pairs at
        once).

        Each pair's sigmoid sees only the rows of its two classes, so the steps run on those rows
        alone, gathered per pair (padded with weight 0): a tenth of the rows of 20 classes."""
        pairs = class_pairs(n_classes)
        by_class = [np.flatnonzero(y == c) for c in range(n_classes)]
        width = max([len(by_class[i]) + len(by_class[j]) for i, j in pairs.tolist()], default=0)
        rows = np.zeros((len(pairs), width), np.int64)
        valid = np.zeros((len(pairs), width), bool)
        first = np.zeros((len(pairs), width), bool)
        for p, (i, j) in enumerate(pairs.tolist()):
            n_i, n = len(by_class[i]), len(by_class[i]) + len(by_class[j])
            rows[p, :n] = np.concatenate([by_class[i], by_class[j]])
            valid[p, :n], first[p, :n_i] = True, True
        f = scores[rows, np.arange(len(pairs))[:, None]]
        mask = valid & np.isfinite(f)
        n_pos, n_neg = (first & mask).sum(1), (~first & mask).sum(1)
        target = np.where(first, ((n_pos + 1.0) / (n_pos + 2.0))[:, None], (1.0 / (n_neg + 2.0))[:, None])
        f = np.where(mask, f, 0.0)
        w = mask.astype(np.float64)
        a = np.zeros(len(pairs))
        b = np.log((n_pos + 1.0) / (n_neg + 1.0))
        ridge = 1e-6
        for _ in range(iterations):
            q = _sigmoid(a[:, None] * f + b[:, None])
            r, h = w * (q - target), w * q * (1.0 - q)
            ga, gb = (r * f).sum(1) + ridge * a, r.sum(1) + ridge * b
            haa, hab, hbb = (h * f * f).sum(1) + ridge, (h * f).sum(1), h.sum(1) + ridge
            det = haa * hbb - hab * hab
            da, db = (hbb * ga - hab * gb) / det, (haa * gb - hab * ga) / det
            a, b = a - np.clip(da, -10, 10), b - np.clip(db, -10, 10)
            if max(np.abs(da).max(initial=0), np.abs(db).max(initial=0)) < 1e-8:
                break
        return cls(a, b)

    def pair_probabilities(self, scores: np.ndarray) -> np.ndarray:
        """``r (n, P)``: probability of each pair's first class; an untrained pair is 0.5."""
        r = _sigmoid(self.a * np.nan_to_num(scores) + self.b)
        return np.where(np.isfinite(scores), r, 0.5)


def pair_votes(scores: np.ndarray, n_classes: int) -> np.ndarray:
    """One-vs-one votes ``(n, K)`` (libsvm's prediction is the first class with the most votes)."""
    pairs = class_pairs(n_classes)
    first = np.zeros((len(pairs), n_classes))  # pair -> its first class (one-hot); counts by a matrix product
    first[np.arange(len(pairs)), pairs[:, 0]] = 1.0
    second = np.zeros((len(pairs), n_classes))
    second[np.arange(len(pairs)), pairs[:, 1]] = 1.0
    return (scores > 0) @ first + (scores < 0) @ second


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def couple_pairwise(r: np.ndarray, n_classes: int) -> np.ndarray:
    """Class probabilities ``(n, K)`` from pairwise ones (Wu, Lin & Weng 2004, method 2, as in
    libsvm)."""
    pairs = class_pairs(n_classes)
    r = np.clip(r, 1e-7, 1 - 1e-7)
    rm = np.zeros((r.shape[0], n_classes, n_classes))  # rm[n, i, j] = P(i | i or j)
    rm[:, pairs[:, 0], pairs[:, 1]] = r
    rm[:, pairs[:, 1], pairs[:, 0]] = 1.0 - r
    rt = np.transpose(rm, (0, 2, 1))  # rt[n, i, j] = r_ji
    q = -rt * rm
    q[:, np.arange(n_classes), np.arange(n_classes)] = (rt**2).sum(axis=2)
    system = np.zeros((r.shape[0], n_classes + 1, n_classes + 1))
    system[:, :n_classes, :n_classes] = q
    system[:, :n_classes, n_classes] = 1.0
    system[:, n_classes, :n_classes] = 1.0
    rhs = np.zeros((r.shape[0], n_classes + 1, 1))
    rhs[:, n_classes] = 1.0
    p = np.clip(np.linalg.solve(system, rhs)[:, :n_classes, 0], 0.0, None)
    return p / p.sum(axis=1, keepdims=True)


def inner_fold_of(objects: Sequence[str], label_of: Mapping[str, int], n_folds: int, seed: int) -> dict[str, int]:
    """Object -> inner fold: the objects of each class, in a seeded order, dealt to the folds in
    turn."""
    rng = np.random.default_rng(seed)
    by_class: dict[int, list[str]] = {}
    for o in sorted(set(objects)):
        by_class.setdefault(label_of[o], []).append(o)
    out = {}
    for c in sorted(by_class):
        members = by_class[c]
        for pos, i in enumerate(rng.permutation(len(members))):
            out[members[i]] = pos % n_folds
    return out


class RBFSVM:
    """scikit-learn's RBF ``SVC`` (same C, same gamma rule, one-vs-one) fed a kernel matrix computed
    with BLAS: the same classifier as ``SVC(kernel="rbf")`` up to rounding, without libsvm's
    row-by-row kernel evaluation (the baseline's 1,200 fits took about half as long again that
    way)."""

    def __init__(self, C: float, gamma: str | float) -> None:
        self.svm = SVC(kernel="precomputed", C=C, decision_function_shape="ovo")
        self.gamma_rule = gamma

    def _kernel(self, a: np.ndarray) -> np.ndarray:
        sq = (a * a).sum(1)[:, None] + self._sq[None, :] - 2.0 * (a @ self._x.T)
        return np.exp(-self.gamma * np.maximum(sq, 0.0))

    def fit(self, x: np.ndarray, y: np.ndarray) -> RBFSVM:
        x = np.asarray(x, np.float64)
        if self.gamma_rule == "scale":  # scikit-learn's rule
            var = x.var()
            self.gamma = 1.0 / (x.shape[1] * var) if var != 0 else 1.0
        elif self.gamma_rule == "auto":
            self.gamma = 1.0 / x.shape[1]
        else:
            self.gamma = float(self.gamma_rule)
        self._x, self._sq = x, (x * x).sum(1)
        self.svm.fit(self._kernel(x), y)
        return self

    @property
    def classes_(self) -> np.ndarray:
        return self.svm.classes_

    def decision_function(self, x: np.ndarray) -> np.ndarray:
        return self.svm.decision_function(self._kernel(np.asarray(x, np.float64)))


def _svm(config: SinapovConfig) -> RBFSVM:
    return RBFSVM(config.C, config.gamma)


def fit_context(
    x: np.ndarray, y: np.ndarray, inner: np.ndarray, n_classes: int, config: SinapovConfig
) -> ContextFit:
    """Train one context on training rows only; its inner CV (groups ``inner``) gives weight and
    calibration."""
    oof = np.full((len(y), len(class_pairs(n_classes))), np.nan)
    for k in np.unique(inner):
        val = inner == k
        if len(np.unique(y[~val])) < 2:
            raise ValueError("an inner training split has fewer than 2 classes")
        st = Standardizer.fit(x[~val])
        svm = _svm(config).fit(st.transform(x[~val]), y[~val])
        oof[val] = pair_scores(svm, st.transform(x[val]), n_classes)
    calibration = PairwiseSigmoids.fit(oof, y, n_classes)
    weight = float((pair_votes(oof, n_classes).argmax(axis=1) == y).mean())
    st = Standardizer.fit(x)
    svm = _svm(config).fit(st.transform(x), y)
    return ContextFit(st, svm, n_classes, calibration, weight)


def _accuracy(scores: np.ndarray, y: np.ndarray) -> float:
    return round(float((scores.argmax(axis=1) == y).mean() * 100.0), 4)


def run_fold(
    data: Mapping[str, BehaviorData],
    train: Sequence[str],
    test: Sequence[str],
    labels: Mapping[str, str],
    config: SinapovConfig,
    fold: int = 0,
    combine: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> FoldResult:
    """One outer fold: every context of every behavior in ``data``, each behavior, and ``combine``d
    behaviors.

    ``labels`` maps object -> class name; only ``train`` objects' rows are ever used for fitting.
    """
    classes = sorted(set(labels.values()))
    label_of = {o: classes.index(c) for o, c in labels.items()}
    inner_of = inner_fold_of(train, label_of, config.inner_folds, config.seed)
    n_classes = len(classes)
    combine = [b for b in combine if b in data]
    all_scores: dict[tuple[str, int], np.ndarray] = {}
    contexts: dict[str, dict[str, ContextResult]] = {}
    behaviors: dict[str, float] = {}
    n_test: dict[str, int] = {}
    for b, bd in data.items():
        tr, te = bd.rows_of(train), bd.rows_of(test)
        y = np.array([label_of[o] for o in bd.objects])
        inner = np.array([inner_of[o] for o in bd.objects[tr]])
        combined = np.zeros((len(te), n_classes))
        contexts[b] = {}
        for m, a in bd.modalities.items():
            if progress:
                progress(f"fold {fold}: {b}/{m}")
            fit = fit_context(a[tr], y[tr], inner, n_classes, config)
            p = fit.predict_proba(a[te])
            acc = round(float((fit.predict(a[te]) == y[te]).mean() * 100.0), 4)
            contexts[b][m] = ContextResult(acc, round(fit.weight, 6))
            combined += fit.weight * p
        behaviors[b] = _accuracy(combined, y[te])
        n_test[b] = len(te)
        if b in combine:
            keys = bd.keys()
            for i, s in zip(te, combined, strict=True):
                all_scores[keys[i]] = all_scores.get(keys[i], 0.0) + s
    acc_all = None
    if combine:
        keys = sorted(all_scores)
        y_all = np.array([label_of[o] for o, _ in keys])
        acc_all = _accuracy(np.stack([all_scores[k] for k in keys]), y_all)
        n_test[ALL] = len(keys)
    return FoldResult(fold, contexts, behaviors, acc_all, list(combine), n_test)


def _summary(values: list[float]) -> dict:
    v = np.asarray(values, dtype=np.float64)
    return {"mean": round(float(v.mean()), 4), "std": round(float(v.std()), 4), "folds": [float(x) for x in v]}


def category_rows(results: Sequence[FoldResult]) -> list[dict]:
    """Rows ``{method, behavior, probe, mean, std, folds}`` per behavior, then ``all`` (when
    combined)."""
    rows = [{"method": METHOD, "behavior": b, "probe": PROBE, **_summary([r.behaviors[b] for r in results])}
            for b in results[0].behaviors]
    if results[0].all is not None:
        rows.append({"method": METHOD, "behavior": ALL, "probe": PROBE, **_summary([r.all for r in results])})
    return rows


def context_rows(results: Sequence[FoldResult]) -> list[dict]:
    """Rows ``{method, behavior, modality, mean, std, folds}``: each single context's test
    accuracy."""
    return [
        {"method": METHOD, "behavior": b, "modality": m,
         **_summary([r.contexts[b][m].accuracy for r in results])}
        for b, mods in results[0].contexts.items() for m in mods
    ]
