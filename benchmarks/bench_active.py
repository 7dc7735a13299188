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
from mosaic.tasks.fetch import evaluate_fetch
from mosaic.tasks.fetch_curves import interaction_curves


def seed_means(row: dict, seeds: int) -> np.ndarray:
    """A row's mean per command seed (its samples are seed-major: every fold of a seed in turn)."""
    x = np.asarray(row["samples"], float)
    return x.reshape(seeds, -1).mean(1)


def choose_scorer(rows: list[dict], seeds: int, conditions=("interactive", "all")) -> dict:
    """The rule that picks the default scorer: per wording, the calibrated scorer's mean gain over
    the sum's across levels and ``conditions`` and the spread (std) of that gain over the command
    seeds; it wins a wording when the gain exceeds the spread, and is the default when it wins both."""
    by = {(r["setting"], r["wording"], r["condition"], r["level"]): r for r in rows if r["method"] != "text-reference"}
    out = {}
    for w in ("original", "paraphrase"):
        diffs = [seed_means(by[("calibrated", w, c, lv)], seeds) - seed_means(r, seeds)
                 for (st, ww, c, lv), r in by.items() if st == "sum" and ww == w and c in conditions
                 and ("calibrated", w, c, lv) in by]
        per_seed = np.mean(diffs, 0)
        out[w] = {"gain": round(float(per_seed.mean()), 2), "seed_spread": round(float(per_seed.std(ddof=1)), 2),
                  "per_seed": [round(float(x), 2) for x in per_seed], "rows": len(diffs)}
        out[w]["calibrated_wins"] = out[w]["gain"] > out[w]["seed_spread"]
    out["default"] = "calibrated" if all(out[w]["calibrated_wins"] for w in ("original", "paraphrase")) else "sum"
    return out


def level_summary(rows: list[dict], setting: str, condition: str = "interactive") -> list[dict]:
    """Per wording and level (L5: its property types pooled, weighted by their commands): Algorithm
    2's accuracy, ``setting``'s and its mean interactions against every interaction's count, and
    whether it is within 3 points with at most a third of the interactions (issue 36's target)."""
    def group(level: str) -> str:
        return "L5" if level.startswith("L5/") else level

    by: dict[tuple[str, str, str], list[dict]] = {}
    for r in rows:
        if r["condition"] == condition and r["method"] != "text-reference":
            by.setdefault((r["setting"], r["wording"], group(r["level"])), []).append(r)

    def mean(rs: list[dict], key: str) -> float:
        n = [len(r["samples"]) for r in rs]
        return float(np.average([r[key] for r in rs], weights=n))

    out = []
    for (st, w, lv), rs in sorted(by.items()):
        if st != setting or ("sum", w, lv) not in by or ("calibrated", w, lv) not in by:
            continue
        alg2, every = mean(by[("sum", w, lv)], "target"), mean(by[("calibrated", w, lv)], "interactions")
        acc, used = mean(rs, "target"), mean(rs, "interactions")
        out.append({"wording": w, "level": lv, "algorithm2": round(alg2, 2), setting: round(acc, 2),
                    "interactions": round(used, 2), "of": round(every, 1),
                    "within_3_points": acc >= alg2 - 3.0, "at_most_a_third": used <= every / 3 + 1e-9})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--out", required=True)
    ap.add_argument("--confidence", default="0.9")
    ap.add_argument("--budget", type=int, default=None, help="active fetch's budget of interactions (default: none)")
    ap.add_argument("--budget-share", type=float, default=None,
                    help="active fetch's cap, a share of every interaction (default: the run's budget_share)")
    ap.add_argument("--min-gain", type=float, default=None,
                    help="active fetch's min_gain (default: the run's, RunConfig.min_gain)")
    ap.add_argument("--no-curves", action="store_true")
    ap.add_argument("--active-condition", default="interactive",
                    help="the condition active fetch is scored for (sum and calibrated: every condition)")
    ap.add_argument("--curve-wordings", default="original")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_active_")) / "run"
    shutil.copytree(args.run, work, ignore=shutil.ignore_patterns("results"))
    t0 = time.time()
    train_calibration(work, progress=False)
    timing = {"calibration_training_s": round(time.time() - t0, 1)}
    rows = []
    for name, kw in [("sum", {"scorer": "sum"}), ("calibrated", {"scorer": "calibrated", "policy": "all"})] + [
            (f"active@{c}", {"scorer": "calibrated", "policy": "active", "confidence": float(c),
                             "min_gain": args.min_gain, "budget": args.budget, "budget_share": args.budget_share,
                             "condition": args.active_condition})
            for c in args.confidence.split(",")]:
        t = time.time()
        rows += [{"setting": name, **r} for r in evaluate_fetch(work, **kw)]
        timing[f"{name}_s"] = round(time.time() - t, 1)
    seeds = len(rows[0]["samples"]) // len(rows[0]["folds"])
    doc = {"run": str(args.run), "rows": rows, "seconds": timing, "choice": choose_scorer(rows, seeds),
           "levels": {f"active@{c}": level_summary(rows, f"active@{c}") for c in args.confidence.split(",")},
           "curves": [] if args.no_curves else interaction_curves(work, wordings=args.curve_wordings.split(","))}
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
