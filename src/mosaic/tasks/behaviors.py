"""Behavior selection: how accuracy grows with the number of behaviors the robot performs.

Category recognition adds behaviors greedily by their combination weight (each fold orders its
behaviors by its own weights: their reliability on the training objects, or the probes' training
accuracy; test accuracy never chooses). Fetch orders, per command, the behaviors by how well the
command matches that behavior's representations of the fold's *training* objects (the best cosine
similarity), so the choice is made before the robot touches a candidate. """

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.catalog import get_fold
from mosaic.rundir import RunDir, eval_text_cache, load_run_config
from mosaic.tasks.category import combine_behaviors, load_predictions
from mosaic.tasks.fetch import fold_reps, pick, run_commands, score_commands
from mosaic.text.encoders import run_text_encoder


def category_curve(run: RunDir, method: str, probe: str = "mlp") -> list[dict]:
    """Accuracy of the combination of each fold's k best behaviors (by combination weight), k =
    1..n."""
    preds = load_predictions(run, method, probe)
    behaviors = [b for b in run.catalog().interactive_behaviors if b in preds]
    folds = sorted(set.intersection(*(set(preds[b]) for b in behaviors))) if behaviors else []
    if not folds:
        return []
    acc = np.zeros((len(behaviors), len(folds)))
    orders = []
    for j, k in enumerate(folds):
        order = sorted(behaviors, key=lambda b: -preds[b][k].combine_weight)
        orders.append(order)
        for n in range(1, len(order) + 1):
            acc[n - 1, j] = combine_behaviors({b: preds[b][k] for b in order[:n]}).accuracy
    return [{"task": "category", "method": method, "probe": probe, "behaviors": n,
             "mean": round(float(acc[n - 1].mean() * 100), 2), "folds": [round(float(a * 100), 2) for a in acc[n - 1]],
             "chosen_first_fold": orders[0][:n]} for n in range(1, len(behaviors) + 1)]


def _rank_for_command(q: np.ndarray, train: dict[str, np.ndarray]) -> list[str]:
    """Behaviors by their best match of the command among the training objects' representations."""
    return sorted(train, key=lambda b: -float((train[b] @ q).max()))


def fetch_curve(run: RunDir, method: str, levels: list[str] | None = None, seed: int = 0) -> list[dict]:
    """Fetch target rate with each command's k best-matching behaviors, k = 1..n, per level."""
    cfg = load_run_config(run.root)
    sets = run_commands(run.root, cfg.fetch_seed, cfg.commands_per_fold)
    levels = levels or list(sets)
    encoder = run_text_encoder(cfg, eval_text_cache(cfg))
    units = run.trained_units(method)
    catalog = run.catalog()
    rows = []
    loaded: dict[int, tuple[dict, dict]] = {}  # fold -> its representations and their training rows (read once)
    for level in levels:
        hits: dict[int, list[float]] = {}
        for k, cmds in sorted(sets[level].items()):
            if k not in units or not cmds:
                continue
            if k not in loaded:
                reps = fold_reps(run, method, k, [b for b in catalog.interactive_behaviors if b in units[k]])
                train_objs = list(get_fold(k, catalog).train)
                loaded[k] = reps, {b: r.reps[np.isin(r.objects, train_objs)] for b, r in reps.items()}
            reps, train = loaded[k]
            q = encoder.encode([c.query for c in cmds])
            rng = np.random.default_rng(seed + k)
            ranks = [_rank_for_command(qi, train) for qi in q]  # one ranking per command, cut at every n
            for n in range(1, len(reps) + 1):
                totals = score_commands(q, cmds, reps, rng, [ranked[:n] for ranked in ranks])
                hits.setdefault(n, []).append(sum(pick(t) == 0 for t in totals) / len(cmds))
        rows += [{"task": "fetch", "method": method, "level": level, "behaviors": n,
                  "mean": round(float(np.mean(v) * 100), 2), "folds": [round(x * 100, 2) for x in v]}
                 for n, v in sorted(hits.items())]
    return rows


def behaviors_needed(curve: list[dict], fraction: float = 0.95) -> int | None:
    """The fewest behaviors whose accuracy reaches ``fraction`` of the all-behaviors accuracy."""
    if not curve:
        return None
    full = curve[-1]["mean"]
    return next(r["behaviors"] for r in curve if r["mean"] >= fraction * full)


def evaluate_behaviors(run_path: str | Path, probe: str = "mlp", levels: list[str] | None = None) -> list[dict]:
    """Both curves for every method of the run; written to ``RUN/results/behaviors.{json,csv}``."""
    run = RunDir(run_path)
    rows = []
    for method in run.methods():
        rows += category_curve(run, method, probe)
        rows += fetch_curve(run, method, levels)
    run.write_rows("behaviors", rows)
    return rows

