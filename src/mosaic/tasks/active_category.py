"""Active category recognition: on an unknown object the robot performs, one at a time, the behavior
whose outcome is expected to reduce the entropy of the class posterior most, and stops at a
confidence (or when every behavior was performed).

A behavior's outcome is its probe's predicted class; its calibrated likelihood is a symmetric
confusion of accuracy ``a_b`` (the behavior's reliability on the fold's training objects,
``FoldPrediction.weight`` to the power ``1 / reliability_power``: test objects never enter it). The
class posterior after some behaviors is the product of their likelihoods (uniform prior); the answer
is what the "all" row would answer with those behaviors (``combine_behaviors``: their probabilities
summed by weight). The fixed greedy order (``mosaic.tasks.behaviors.category_curve``) is the
baseline. """

from __future__ import annotations

import numpy as np

from mosaic.tasks.active import entropy
from mosaic.tasks.category import FoldPrediction

#: the accuracy assumed of a behavior without a reliability (a probe's training accuracy: 1 on
#: fitted representations, no information)
FLOOR, CEIL = 0.05, 0.98


def behavior_accuracy(pred: FoldPrediction, power: float, n_classes: int) -> float:
    """The calibrated accuracy of a behavior's predicted class, in ``(1 / n_classes, CEIL]``."""
    w = pred.combine_weight
    a = float(w) ** (1.0 / power) if pred.weight is not None and power > 0 else float(w)
    return float(np.clip(a, 1.0 / n_classes + 1e-3, CEIL))


def _log_likelihood(predicted: int, accuracy: float, n_classes: int) -> np.ndarray:
    out = np.full(n_classes, np.log((1 - accuracy) / (n_classes - 1)))
    out[predicted] = np.log(accuracy)
    return out


def _gain(log_post: np.ndarray, accuracy: float) -> float:
    """Expected entropy reduction of the posterior from one behavior of ``accuracy``."""
    c = len(log_post)
    p = np.exp(log_post - log_post.max())
    p /= p.sum()
    conf = np.full((c, c), (1 - accuracy) / (c - 1))  # conf[true, predicted]
    np.fill_diagonal(conf, accuracy)
    p_y = p @ conf  # (predicted,)
    post = p[:, None] * conf  # (true, predicted)
    post /= post.sum(0, keepdims=True)
    return float(entropy(p) - (p_y * entropy(post.T)).sum())


def active_episode(probas: dict[str, np.ndarray], accuracy: dict[str, float], weights: dict[str, float],
                   confidence: float = 1.0) -> tuple[list[str], list[int], int]:
    """One test trial: the behaviors in the order performed, the combined answer after each
    (``answers[n]`` after ``n + 1`` behaviors), and how many the confidence stopped at.

    Args:
        probas: per behavior, its probe's class probabilities of this trial. accuracy: each one's
            calibrated accuracy. weights: its weight in the "all" combination. confidence: stop
            once the posterior's top class reaches it.
    """
    n_classes = len(next(iter(probas.values())))
    log_post, todo, order, answers, stopped = np.zeros(n_classes), list(probas), [], [], None
    total = np.zeros(n_classes)
    while todo:
        b = max(todo, key=lambda x: (_gain(log_post, accuracy[x]), -list(probas).index(x)))
        todo.remove(b)
        order.append(b)
        log_post = log_post + _log_likelihood(int(np.argmax(probas[b])), accuracy[b], n_classes)
        total = total + weights[b] * probas[b]
        answers.append(int(np.argmax(total)))
        p = np.exp(log_post - log_post.max())
        if stopped is None and (p / p.sum()).max() >= confidence:
            stopped = len(order)
    return order, answers, len(order) if stopped is None else stopped


def active_category_fold(preds: dict[str, FoldPrediction], power: float, confidence: float = 1.0
                         ) -> tuple[np.ndarray, float, float]:
    """One fold: accuracy after n behaviors (n = 1..), the accuracy where the confidence stopped and
    the mean behaviors performed there."""
    behaviors = list(preds)
    n_classes = preds[behaviors[0]].proba.shape[1]
    accuracy = {b: behavior_accuracy(p, power, n_classes) for b, p in preds.items()}
    weights = {b: p.combine_weight for b, p in preds.items()}
    rows = {b: dict(zip(p.keys, range(len(p.keys)), strict=True)) for b, p in preds.items()}
    label = {k: int(y) for p in preds.values() for k, y in zip(p.keys, p.labels, strict=True)}
    keys = sorted(set.intersection(*(set(r) for r in rows.values())))
    hits, stop_hits, used = np.zeros((len(keys), len(behaviors))), [], []
    for i, k in enumerate(keys):
        probas = {b: preds[b].proba[rows[b][k]] for b in behaviors}
        _order, answers, stopped = active_episode(probas, accuracy, weights, confidence)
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
            the stopping rule (default: the run's ``confidence``).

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
    confidence = cfg.confidence if confidence is None else confidence
    rows = []
    for method in run.methods():
        preds = load_predictions(run, method, probe)
        behaviors = [b for b in run.catalog().interactive_behaviors if b in preds]
        folds = sorted(set.intersection(*(set(preds[b]) for b in behaviors))) if behaviors else []
        if not folds:
            continue
        per_fold = [active_category_fold({b: preds[b][k] for b in behaviors}, cfg.probe.reliability_power,
                                         confidence) for k in folds]
        curve = np.mean([c for c, _, _ in per_fold], 0) * 100
        base = {"task": "category", "method": method, "probe": probe}
        rows += [{**base, "order": "active", "behaviors": n + 1, "mean": round(float(a), 2)}
                 for n, a in enumerate(curve)]
        greedy = category_curve(run, method, probe)
        rows += [{**base, "order": "greedy", "behaviors": r["behaviors"], "mean": r["mean"]} for r in greedy]
        rows.append({**base, "order": "active", "stopped": True, "confidence": confidence,
                     "mean": round(float(np.mean([s for _, s, _ in per_fold]) * 100), 2),
                     "behaviors": round(float(np.mean([u for _, _, u in per_fold])), 2)})
        rows.append({**base, "order": "greedy", "stopped": True, "fraction": 0.95,
                     "behaviors": behaviors_needed(greedy, 0.95),
                     "mean": next((r["mean"] for r in greedy if r["behaviors"] == behaviors_needed(greedy, 0.95)),
                                  None)})
    run.write_rows("category_active", rows)
    return rows
