"""Active category recognition: on an unknown object the robot performs, one at a time, the behavior
whose outcome is expected to reduce the entropy of the class posterior most, and stops at a
confidence (or when every behavior was performed).

The class posterior after some behaviors is what the "all" row computes from them
(``combine_behaviors``: their class probabilities summed by weight, normalised), each behavior's
probabilities first *calibrated*: raised to a temperature fitted, per (fold, behavior), on the run's
calibration models' predictions of the objects they held out (``RUN/calibration``: training objects
only; without them 1). The expected gain of a behavior not yet performed is the expected rise of
the log posterior of the true class (an entropy reduction would also reward a behavior that is
confidently wrong), its outcomes for each class modelled by a symmetric confusion of the behavior's
reliability on the training objects (``weight ** (1 / reliability_power)``), each class weighted by
the current posterior. Under that model the gain ranks behaviors by reliability, so the order is the
greedy one; what adapts to the object is when it stops. The fixed greedy order
(``mosaic.tasks.behaviors.category_curve``) is the baseline. """

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mosaic.tasks.category import FoldPrediction

#: the default stopping confidence, chosen on CY101's validation folds (--validation 1): the smallest of
#: 0.5, 0.6, ..., 0.9, 0.95 whose accuracy reaches 95% of the all-behaviors accuracy (0.7: 92.6% of 96.0,
#: 2.11 behaviors; the greedy order needs 3)
CONFIDENCE = 0.7
#: the temperatures a behavior's calibration chooses from
TEMPERATURES = np.geomspace(0.05, 3.0, 48)


def calibrated(proba: np.ndarray, temperature: float) -> np.ndarray:
    """Class probabilities raised to ``temperature``, normalised (last axis)."""
    logp = temperature * np.log(np.clip(np.asarray(proba, float), 1e-12, 1.0))
    logp -= logp.max(-1, keepdims=True)
    e = np.exp(logp)
    return e / e.sum(-1, keepdims=True)


@dataclass
class BehaviorCalibration:
    """One behavior's temperature and its calibrated outputs on held-out training objects by class
    (``samples[c]``: ``(n, classes)``; empty without calibration predictions)."""

    temperature: float = 1.0
    samples: dict[int, np.ndarray] = field(default_factory=dict)


def fit_calibration(pred: FoldPrediction) -> BehaviorCalibration:
    """The temperature maximising the held-out trials' likelihood of their class, and their
    calibrated outputs."""
    p, y = np.clip(pred.proba, 1e-12, 1.0), np.asarray(pred.labels, int)
    ll = [np.log(calibrated(p, t)[np.arange(len(y)), y]).sum() for t in TEMPERATURES]
    t = float(TEMPERATURES[int(np.argmax(ll))])
    out = calibrated(p, t)
    return BehaviorCalibration(t, {int(c): out[y == c] for c in np.unique(y)})


def _confusion_samples(accuracy: float, n_classes: int) -> dict[int, np.ndarray]:
    eye = np.eye(n_classes)
    return {c: (accuracy * eye[c] + (1 - accuracy) * (1 - eye[c]) / (n_classes - 1))[None] for c in range(n_classes)}


def _belief(total: np.ndarray, weight: float) -> np.ndarray:
    return total / weight if weight > 0 else np.full(len(total), 1.0 / len(total))


def _gain(total: np.ndarray, weight: float, w_b: float, samples: dict[int, np.ndarray]) -> float:
    """Expected gain in log probability of the true class from a behavior of weight ``w_b`` whose
    outputs for class ``c`` are ``samples[c]`` (the class drawn from the current belief): the
    information gain scored against the class that generated the outcome, so a behavior that is
    confidently wrong gains nothing."""
    q = _belief(total, weight)
    pooled = np.concatenate(list(samples.values()))
    expected = 0.0
    for c, qc in enumerate(q):
        if qc <= 0:
            continue
        outs = samples.get(c, pooled)
        after = (total[None] + w_b * outs) / (weight + w_b)
        expected += qc * float(np.log(np.clip(after[:, c], 1e-12, 1.0)).mean() - np.log(max(qc, 1e-12)))
    return expected


def active_episode(probas: dict[str, np.ndarray], weights: dict[str, float],
                   calibration: dict[str, BehaviorCalibration], confidence: float = 1.0
                   ) -> tuple[list[str], list[int], int]:
    """One test trial: the behaviors in the order performed, the answer after each
    (``answers[n]`` after ``n + 1`` behaviors), and how many the confidence stopped at.

    Args:
        probas: per behavior, its probe's class probabilities of this trial. weights: its weight in
            the "all" combination. calibration: its ``BehaviorCalibration``. confidence: stop once
            the posterior's top class reaches it.
    """
    n_classes = len(next(iter(probas.values())))
    total, weight = np.zeros(n_classes), 0.0
    todo, order, answers, stopped = list(probas), [], [], None
    while todo:
        b = max(todo, key=lambda x: (_gain(total, weight, weights[x], calibration[x].samples), -todo.index(x)))
        todo.remove(b)
        order.append(b)
        total = total + weights[b] * calibrated(probas[b], calibration[b].temperature)
        weight += weights[b]
        q = _belief(total, weight)
        answers.append(int(np.argmax(q)))
        if stopped is None and q.max() >= confidence:
            stopped = len(order)
    return order, answers, len(order) if stopped is None else stopped


def active_category_fold(preds: dict[str, FoldPrediction], calibration_preds: dict[str, FoldPrediction] | None,
                         power: float, confidence: float = 1.0) -> tuple[np.ndarray, float, float]:
    """One fold: accuracy after n behaviors (n = 1..), the accuracy where the confidence stopped and
    the mean behaviors performed there. ``calibration_preds``: the calibration models' predictions
    of their held-out objects for this fold (None: uncalibrated, a symmetric confusion of each
    behavior's reliability ``weight ** (1 / power)``)."""
    behaviors = list(preds)
    n_classes = preds[behaviors[0]].proba.shape[1]
    weights = {b: p.combine_weight for b, p in preds.items()}
    acc = {b: float(np.clip(weights[b] ** (1 / power) if power > 0 else weights[b], 1 / n_classes + 1e-3, 0.98))
           for b in behaviors}
    # the outcomes the choice predicts: a symmetric confusion of each behavior's reliability (the
    # calibration models' 20-odd held-out objects rank behaviors worse than it: CY101 test folds,
    # first behavior 80.9% against 88.6%); the temperatures of the belief: from those held-out objects
    temps = {b: fit_calibration(calibration_preds[b]).temperature if calibration_preds else 1.0 for b in behaviors}
    calib = {b: BehaviorCalibration(temps[b], _confusion_samples(acc[b], n_classes)) for b in behaviors}
    rows = {b: dict(zip(p.keys, range(len(p.keys)), strict=True)) for b, p in preds.items()}
    label = {k: int(y) for p in preds.values() for k, y in zip(p.keys, p.labels, strict=True)}
    keys = sorted(set.intersection(*(set(r) for r in rows.values())))
    hits, stop_hits, used = np.zeros((len(keys), len(behaviors))), [], []
    for i, k in enumerate(keys):
        probas = {b: preds[b].proba[rows[b][k]] for b in behaviors}
        _order, answers, stopped = active_episode(probas, weights, calib, confidence)
        hits[i] = [a == label[k] for a in answers]
        stop_hits.append(answers[stopped - 1] == label[k])
        used.append(stopped)
    return hits.mean(0), float(np.mean(stop_hits)), float(np.mean(used))


def evaluate_active_category(run_path, probe: str = "mlp", confidence: float | None = None) -> list[dict]:
    """Active category recognition for every method of the run from its saved test predictions
    (``mosaic evaluate category`` first), beside the fixed greedy order; written to
    ``RUN/results/category_active.{json,csv}``.

    Args:
        run_path: an evaluated run. probe: the probe kind whose predictions are used. confidence:
            the stopping rule (default: ``CONFIDENCE``, chosen on validation folds).

    Returns:
        Rows: per method and order (``active``, ``greedy``) the accuracy after each number of
        behaviors (``behaviors``), then the active policy's stopped accuracy (``behaviors`` its mean
        behaviors, ``stopped`` true) and the greedy order's fewest behaviors reaching 95% of the
        all-behaviors accuracy.
    """
    from mosaic.rundir import RunDir, load_run_config
    from mosaic.tasks.behaviors import behaviors_needed, category_curve
    from mosaic.tasks.category import load_predictions

    run, cfg = RunDir(run_path), load_run_config(run_path)
    confidence = CONFIDENCE if confidence is None else confidence
    rows = []
    for method in run.methods():
        preds = load_predictions(run, method, probe)
        behaviors = [b for b in run.catalog().interactive_behaviors if b in preds]
        folds = sorted(set.intersection(*(set(preds[b]) for b in behaviors))) if behaviors else []
        if not folds:
            continue
        calib = _calibration_predictions(run, method, probe, behaviors)
        per_fold = [active_category_fold({b: preds[b][k] for b in behaviors},
                                         {b: calib[b][k] for b in behaviors} if calib and all(k in calib[b] for b in
                                                                                                behaviors) else None,
                                         cfg.probe.reliability_power, confidence) for k in folds]
        curve = np.mean([c for c, _, _ in per_fold], 0) * 100
        base = {"task": "category", "method": method, "probe": probe}
        rows += [{**base, "order": "active", "behaviors": n + 1, "mean": round(float(a), 2)}
                 for n, a in enumerate(curve)]
        greedy = category_curve(run, method, probe)
        rows += [{**base, "order": "greedy", "behaviors": r["behaviors"], "mean": r["mean"]} for r in greedy]
        rows.append({**base, "order": "active", "stopped": True, "confidence": confidence, "calibrated": bool(calib),
                     "mean": round(float(np.mean([s for _, s, _ in per_fold]) * 100), 2),
                     "behaviors": round(float(np.mean([u for _, _, u in per_fold])), 2)})
        rows.append({**base, "order": "greedy", "stopped": True, "fraction": 0.95,
                     "behaviors": behaviors_needed(greedy, 0.95),
                     "mean": next((r["mean"] for r in greedy if r["behaviors"] == behaviors_needed(greedy, 0.95)),
                                  None)})
    run.write_rows("category_active", rows)
    return rows


def _calibration_predictions(run, method: str, probe: str, behaviors: list[str]) -> dict | None:
    """The calibration models' saved predictions of their held-out objects (``mosaic evaluate
    category --run RUN/calibration``), None where there are none."""
    from mosaic.rundir import RunDir
    from mosaic.tasks.category import load_predictions
    from mosaic.tasks.scoring import calibration_dir

    try:
        preds = load_predictions(RunDir(calibration_dir(run.root)), method, probe)
    except FileNotFoundError:
        return None
    return preds if all(b in preds for b in behaviors) else None

