"""Look category recognition by input transform, over several training seeds (issue 10's look target: the
reproduced Sinapov 2014 look, 63.5 on the same features).

For each setting of ``dataset.transforms`` (the colour histogram as raw counts, and the default ``hellinger``):
train look alone (both fusions, 5 folds) for each seed, probe (MLP and linear), and print each fold-mean and the
mean over seeds. Look is the one CY101 behavior with a colour histogram, so the interactive behaviors are not
affected by these settings.

    python benchmarks/bench_look.py [--data ../shared/data/cy101] [--seeds 0,1,2]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from mosaic.config import DatasetConfig, RunConfig
from mosaic.pipeline import train_run
from mosaic.tasks.category import evaluate_category

REPO = Path(__file__).resolve().parents[1]
SETTINGS = {"raw counts": {}, "hellinger (default)": {"color": "hellinger"}}


def look_accuracy(data: str, transforms: dict, seed: int, out: Path) -> dict[tuple[str, str], float]:
    cfg = RunConfig(out=str(out), dataset=DatasetConfig(root=data, transforms=transforms), behaviors=["look"])
    cfg.train.seed = cfg.probe.seed = seed
    train_run(cfg, progress=False)
    return {(r["method"], r["probe"]): r["mean"] for r in evaluate_category(out) if r["behavior"] == "look"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "cy101"))
    ap.add_argument("--seeds", default="0,1,2")
    args = ap.parse_args()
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
