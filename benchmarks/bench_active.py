"""Calibrated and active fetch against Algorithm 2 on a trained run (issue 36).

Scores the run's generated commands (every fold, its command seeds, both wordings) with the sum
scorer, the calibrated scorer (every interaction) and active fetch at each ``--confidence``, and
the accuracy-versus-interactions curve of the active and a random order (no stopping) for the
interactive condition; writes ``OUT.json`` and ``OUT.csv``. The run is copied first (evaluation
writes into it); its calibration models are trained if missing.

    python benchmarks/bench_active.py RUN --out /tmp/bench_active [--confidence 0.9,0.95]
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import tempfile
import time
from pathlib import Path

from mosaic.pipeline import train_calibration
from mosaic.tasks.fetch import evaluate_fetch
from mosaic.tasks.fetch_curves import interaction_curves


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--out", required=True)
    ap.add_argument("--confidence", default="0.9")
    ap.add_argument("--no-curves", action="store_true")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_active_")) / "run"
    shutil.copytree(args.run, work, ignore=shutil.ignore_patterns("results"))
    t0 = time.time()
    train_calibration(work, progress=False)
    timing = {"calibration_training_s": round(time.time() - t0, 1)}
    rows = []
    for name, kw in [("sum", {"scorer": "sum"}), ("calibrated", {"scorer": "calibrated", "policy": "all"})] + [
            (f"active@{c}", {"scorer": "calibrated", "policy": "active", "confidence": float(c)})
            for c in args.confidence.split(",")]:
        t = time.time()
        rows += [{"setting": name, **r} for r in evaluate_fetch(work, **kw)]
        timing[f"{name}_s"] = round(time.time() - t, 1)
    doc = {"run": str(args.run), "rows": rows, "seconds": timing,
           "curves": [] if args.no_curves else interaction_curves(work)}
    Path(args.out + ".json").write_text(json.dumps(doc, indent=1))
    with open(args.out + ".csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["setting", "wording", "condition", "level", "target", "interval95", "interactions"])
        for r in rows:
            if r["method"] != "text-reference":
                w.writerow([r["setting"], r["wording"], r["condition"], r["level"], r["target"], r["interval95"],
                            r.get("interactions")])
    print(json.dumps(timing))


if __name__ == "__main__":
    main()
