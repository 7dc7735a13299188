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

import numpy as np

from mosaic.pipeline import train_calibration
from mosaic.rundir import RunDir, eval_text_cache, load_run_config
from mosaic.tasks.fetch import (
    TargetSide,
    conditions_of,
    evaluate_fetch,
    generated_commands,
    trained_objects,
)
from mosaic.tasks.fetch_calibrated import Scoring, calibrated_outcome
from mosaic.text.commands import WORDINGS, reword
from mosaic.text.encoders import load_text_encoder


def curves(run_path: Path, condition: str = "interactive") -> list[dict]:
    """Accuracy after n interactions per level, order (active, random) and wording."""
    run, cfg = RunDir(run_path), load_run_config(run_path)
    how = Scoring.of(cfg, "calibrated", "all")
    catalog = run.catalog()
    encoder = load_text_encoder(cfg.train.text_encoder, eval_text_cache(cfg), **cfg.train.text_encoder_options)
    seeds = [cfg.fetch_seed + i for i in range(cfg.command_seeds)]
    sets = generated_commands(run_path, cfg, seeds)
    units = run.trained_units(run.methods()[0])
    behaviors = sorted({b for bs in units.values() for b in bs})
    targets = TargetSide(cfg, encoder, trained_objects(run) or catalog.names, behaviors, catalog)
    calibrated = how.calibrated_run(run, cfg, encoder, targets)
    method, cond = run.methods()[0], conditions_of(catalog)[condition]
    out = []
    for wording in WORDINGS:
        for level in sets[seeds[0]]:
            hits: dict[str, list[np.ndarray]] = {"active": [], "random": []}
            for s in seeds:
                for k, cmds in sorted(reword(sets[s][level], wording, s).items()):
                    if k not in units or not cmds:
                        continue
                    emb = dict(zip([c.query for c in cmds], encoder.encode([c.query for c in cmds]), strict=True))
                    model, side = calibrated.model(method, k, units[k]), calibrated.side(method, k, units[k])
                    reps = {b: r for b, r in side.raw.items() if b in cond}
                    _, res = calibrated_outcome(cmds, emb, calibrated, model, side, reps, s + k, how,
                                                curves=("active", "random"))
                    for o in hits:
                        hits[o].append(res.curves[o])
            for o, hs in hits.items():
                width = max(h.shape[1] for h in hs)
                acc = np.concatenate([np.pad(h, ((0, 0), (0, width - h.shape[1])), mode="edge") for h in hs]).mean(0)
                out += [{"wording": wording, "level": level, "order": o, "interactions": n,
                         "target": round(float(a * 100), 2)} for n, a in enumerate(acc)]
    return out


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
           "curves": [] if args.no_curves else curves(work)}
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
