"""How much to trust each behavior when category recognition combines them ("all behaviors").

Combining behaviors sums each behavior's class probabilities with a weight per (behavior, fold). The
paper's rule (``train-accuracy``) weighs by the probe's training accuracy, but a probe on these
representations fits its training rows perfectly (100% for every behavior of every fold on CY101),
so the weights come out equal. Nor can a cross-validation on the representations of the training
objects rank behaviors: those representations were fitted on the very objects (their inner accuracy
is near 100%; measured on CY101's validation folds, 97.8% on average, correlation 0.35 with the
behaviors' held-out accuracy).

``reliability`` therefore estimates a behavior's weight from its *inputs*, on the fold's training
objects only, the way Sinapov et al. (2014) weigh their contexts: the accuracy of a ridge classifier
on the behavior's standardised model inputs in an inner cross-validation by object (each category's
objects dealt into groups; a group's objects are scored by a classifier fitted on the others),
raised to ``ProbeConfig.reliability_power``. On CY101 it ranks behaviors the way their held-out
accuracy does (correlation 0.62 on validation folds), and the power sharpens the weights (4 was
chosen on validation folds among 1, 2, 4 and 8). Test objects are never used. """

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mosaic.data.transforms import Standardizer

#: inner cross-validation groups per category (CY101: 4 training objects per category, one per
#: group)
INNER_GROUPS = 4
#: ridge penalty per training row, on standardised inputs (a ranking of behaviors, not a tuned
#: classifier)
RIDGE = 1.0


def inner_groups(objects: Sequence[str], categories: Sequence[int], groups: int, seed: int) -> np.ndarray:
    """Each row's inner group: every category's objects, shuffled by ``seed``, dealt in turn into
    ``groups`` groups, so all rows of one object share a group and each group holds about one object
    per category."""
    objects = np.asarray(objects)
    category_of = dict(zip(objects.tolist(), np.asarray(categories).tolist(), strict=True))
    rng = np.random.default_rng(seed)
    group_of: dict[str, int] = {}
    for c in sorted(set(category_of.values())):
        names = sorted(o for o, k in category_of.items() if k == c)
        for i, o in enumerate(rng.permutation(names).tolist()):
            group_of[o] = i % groups
    return np.array([group_of[o] for o in objects.tolist()], dtype=int)


def _ridge_scores(train: np.ndarray, y: np.ndarray, test: np.ndarray, n_classes: int) -> np.ndarray:
    """Class scores of ``test`` from a one-vs-rest ridge fit on ``train`` (both already
    standardised); solved in the smaller of the primal (features) and dual (rows) forms, which give
    the same scores."""
    targets = np.eye(n_classes)[y]
    targets = targets - targets.mean(0)
    lam = RIDGE * len(train)
    if train.shape[1] <= len(train):
        w = np.linalg.solve(train.T @ train + lam * np.eye(train.shape[1]), train.T @ targets)
        return test @ w
    alpha = np.linalg.solve(train @ train.T + lam * np.eye(len(train)), targets)
    return (test @ train.T) @ alpha


def input_reliability(x: np.ndarray, labels: np.ndarray, objects: Sequence[str], n_classes: int,
                      seed: int = 0, groups: int = INNER_GROUPS) -> float:
    """Inner cross-validated accuracy (0..1) of a ridge classifier on ``x`` (rows of training
    objects, any shape per row), by object; NaN when no group can be scored (every category has a
    single object)."""
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    labels = np.asarray(labels, dtype=int)
    g = inner_groups(objects, labels, groups, seed)
    correct = scored = 0
    for k in np.unique(g):
        fit, held = g != k, g == k
        if not fit.any():
            continue
        st = Standardizer.fit(x[fit])  # the inner fold's own statistics; NaN and inf filled as training does
        fit_x, held_x = (st.transform(x[fit]).astype(np.float64), st.transform(x[held]).astype(np.float64))
        scores = _ridge_scores(fit_x, labels[fit], held_x, n_classes)
        correct += int((scores.argmax(1) == labels[held]).sum())
        scored += int(held.sum())
    return correct / scored if scored else float("nan")


def reliability_weight(reliability: float, power: float) -> float:
    """The combination weight of a behavior of this reliability (1.0 where there is no estimate)."""
    return 1.0 if not np.isfinite(reliability) else float(reliability) ** power
