"""Fetch object, learned MOSAIC vs its ceiling, per level and wording, mean ± 95% interval; and
timings.

For each description recipe: one training run (attention fusion, the 9 interactive behaviors, 5
folds; optionally several training seeds), then ``evaluate_fetch`` with the ceiling (method
``ceiling``: every representation replaced by its object's mean training target), both wordings
(original, paraphrase) over ``--command-seeds`` generated command sets, scored centred (the default)
and, with ``--plain``, without centring; and category recognition (MLP probe, interactive behaviors
combined). Cells: mean over folds x command seeds ± half-width of the 95% t-interval. Commands are
never used for training.

    python benchmarks/bench_fetch.py [--recipes factored-cat2,paper] [--loss multi-positive]
    [--train-seeds 0,1]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from mosaic.baselines.published import published_fetch
from mosaic.catalog import INTERACTIVE_BEHAVIORS
from mosaic.config import DatasetConfig, ProbeConfig, RunConfig, TrainConfig
from mosaic.pipeline import train_run
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch

REPO = Path(__file__).resolve().parents[1]


def table(rows: list[dict], title: str) -> str:
    pub = published_fetch()[("interactive", "mosaic")]
    levels = [lv for lv in pub if any(r["level"] == lv for r in rows)]
    keys = list(dict.fromkeys((r["method"], r["wording"]) for r in rows))
    idx = {(r["method"], r["wording"], r["level"]): r for r in rows}
    lines = [f"\n### {title}", "", "| row | " + " | ".join(lv.replace("L5/", "") for lv in levels) + " | L5 >= paper |",
             "|---|" + "---|" * (len(levels) + 1),
             "| paper MOSAIC | " + " | ".join(f"{pub[lv]:.0f}" for lv in levels) + " | |"]
    for m, w in keys:
        cells, wins = [], 0
        for lv in levels:
            r = idx.get((m, w, lv))
            cells.append(f"{r['target']:.0f}±{r['interval95'] or 0:.0f}" if r else "-")
            wins += bool(r) and lv.startswith("L5") and r["target"] >= pub[lv]
        lines.append(f"| {m} {w} | " + " | ".join(cells) + f" | {wins}/{sum(lv.startswith('L5') for lv in levels)} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "cy101"))
    ap.add_argument("--recipes", default="factored-cat2")
    ap.add_argument("--loss", default=TrainConfig().loss)
    ap.add_argument("--train-seeds", default="0", help="training seeds (category: mean over them)")
    ap.add_argument("--command-seeds", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=TrainConfig().epochs)
    ap.add_argument("--plain", action="store_true", help="also score fetch without centring")
    ap.add_argument("--runs", default=str(REPO / "runs" / "bench_fetch"))
    args = ap.parse_args()
    summary = []
    for recipe in args.recipes.split(","):
        cats = []
        for s in [int(x) for x in args.train_seeds.split(",")]:
            tc = dataclasses.replace(TrainConfig(), descriptions_recipe=recipe, loss=args.loss, epochs=args.epochs,
                                     seed=s)
            out = Path(args.runs) / f"{recipe}_{args.loss}_e{args.epochs}_s{s}"
            cfg = RunConfig(out=str(out), dataset=DatasetConfig(root=args.data), fusions=["attention"],
                            behaviors=list(INTERACTIVE_BEHAVIORS), train=tc, probe=ProbeConfig(seed=s),
                            probes=["mlp"], fetch_seed=0, command_seeds=args.command_seeds)
            t0 = time.time()
            train_run(cfg, progress=False)
            t_train = time.time() - t0
            t0 = time.time()
            cat = next(r for r in evaluate_category(out, probes=["mlp"]) if r["behavior"] == "all")
            t_cat = time.time() - t0
            cats.append(cat["mean"])
            timing = f"train {t_train:.0f}s, category {t_cat:.0f}s"
            for centred in [True] + ([False] if args.plain else []):
                t0 = time.time()
                rows = evaluate_fetch(out, condition="interactive", ceiling=True, centre_scores=centred)
                timing += f", fetch ({'centred' if centred else 'plain'}, with ceiling) {time.time() - t0:.0f}s"
                print(table(rows, f"{recipe} / {args.loss}, train seed {s}, {'centred' if centred else 'plain'}, "
                                  f"{args.command_seeds} command seeds x 5 folds"), flush=True)
            line = f"[{recipe} seed {s}] category all-interactive {cat['mean']:.1f} ± {cat['std']:.1f}; {timing}"
            print(line, file=sys.stderr, flush=True)
            summary.append(line)
        summary.append(f"[{recipe}] category all-interactive, mean over training seeds: {np.mean(cats):.1f}")
    print("\n" + "\n".join(summary))


if __name__ == "__main__":
    main()
