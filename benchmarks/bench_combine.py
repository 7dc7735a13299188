"""How category recognition's "all" depends on the rule that weighs the behaviors
(``probe.combine``).

For run directories that already hold their category results (e.g. ``bench_seeds.py``'s, on
validation folds to choose a setting: ``--validation 1``), the saved test predictions of every
behavior are combined again, without refitting a probe: with equal weights (what the paper's
training-accuracy rule gives when every probe fits its training rows), with the probes' training
accuracies, and with each behavior's reliability (``mosaic.tasks. reliability``) to each power in
``--powers``. Prints "all" per run and rule (mean over folds) and the mean over runs.

    python benchmarks/bench_combine.py RUN [RUN ...] [--probe mlp] [--powers 1,2,4,8,16]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from mosaic.rundir import RunDir, load_run_config
from mosaic.tasks.category import _combine_weights, combine_behaviors, load_predictions


def all_accuracy(preds: dict, inter: list[str], folds: list[int], weights: dict | None) -> float:
    """Mean over folds of "all" (percent) with ``weights`` {(behavior, fold): w} (None: the saved
    weights)."""
    accs = []
    for k in folds:
        fold = {b: dataclasses.replace(preds[b][k], weight=None if weights is None else weights[(b, k)])
                for b in inter}
        accs.append(combine_behaviors(fold).accuracy)
    return 100 * float(np.mean(accs))


def rules_of_run(path: str, probe: str, powers: list[float]) -> dict[str, dict[str, float]]:
    run, cfg = RunDir(path), load_run_config(path)
    catalog = run.catalog()
    out: dict[str, dict[str, float]] = {}
    for method in run.methods():
        preds = load_predictions(run, method, probe)
        inter = [b for b in catalog.interactive_behaviors if b in preds]
        folds = sorted(set.intersection(*(set(preds[b]) for b in inter)))
        tasks = [(method, probe, folds, inter)]
        base = {(b, k): 1.0 for b in inter for k in folds}
        rows = {"equal": all_accuracy(preds, inter, folds, base),
                "train-accuracy": all_accuracy(preds, inter, folds, {(b, k): preds[b][k].train_accuracy
                                                                     for b in inter for k in folds})}
        for p in powers:
            weights = _combine_weights(run, cfg, catalog, tasks, dataclasses.replace(
                cfg.probe, combine="reliability", reliability_power=p))
            rows[f"reliability^{p:g}"] = all_accuracy(preds, inter, folds, weights)
        out[method] = rows
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--probe", default="mlp")
    ap.add_argument("--powers", default="1,2,4,8,16")
    args = ap.parse_args()
    powers = [float(p) for p in args.powers.split(",")]
    results = {r: rules_of_run(r, args.probe, powers) for r in args.runs}
    methods = sorted({m for res in results.values() for m in res})
    rules = list(next(iter(next(iter(results.values())).values())))
    print(f'"all" ({args.probe} probe), mean over folds, per run; last column: mean over runs\n')
    for m in methods:
        print(f"| {m} | " + " | ".join(r.rstrip("/").rsplit("/", 1)[-1] for r in args.runs) + " | mean |")
        print("|---|" + "---|" * (len(args.runs) + 1))
        for rule in rules:
            vals = [results[r][m][rule] for r in args.runs if m in results[r]]
            print(f"| {rule} | " + " | ".join(f"{v:.1f}" for v in vals) + f" | {np.mean(vals):.2f} |")
        print()
    print(json.dumps(results))


if __name__ == "__main__":
    main()
