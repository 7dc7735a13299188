"""The default ``mosaic reproduce``'s headline results over seeds: how much of each number is its
seed.

``--seed S`` seeds the training (initialisation, batches, descriptions), the probes and the fetch
commands. One ``mosaic reproduce --seed S --no-baseline`` per seed (the baseline has no seed), then
each headline row's value per seed and their mean ± std over seeds: category recognition (look, and
all interactive behaviors combined; both methods, both probes) and fetch (interactive condition,
both methods, both wordings; L1-L4 and the L5 types whose seed mean is at or above the paper's). A
seed's run directory that already holds its results is reused, so a stopped benchmark resumes.

``--validation N`` scores validation folds instead (N held-out training objects per category, never
the test objects: ``mosaic reproduce --validation N``), the numbers to choose a setting on; any
further ``reproduce`` flags follow ``--``, e.g. ``-- --descriptions-recipe factored-cat3``. The
paper's columns are only comparable without ``--validation``.

``--probe-features`` also scores category recognition with each choice of ``probe.features`` (the
fused vector before the head, the unified representation) on the same trained models (a copy of each
seed's run directory: the run's own results stay as they are), and prints each row (MLP probe) per
choice and the paired difference fused - unified over seeds: ``--probe-set features=unified
--probe-set features=fused`` for the MLP probe alone.

``--probe-set KEY=VALUE[,KEY=VALUE...]`` (repeatable) scores category recognition again, on a copy
of each seed's run, with each of those probe settings (``ProbeConfig`` fields, e.g. ``epochs=50``):
each row (both probe kinds, every behavior and "all") per setting, the paired difference from the
first setting over seeds, and the seconds each setting's category phase took: a probe setting is
chosen on the same models, without retraining.

    python benchmarks/bench_seeds.py [--seeds 0,1,2] [--validation N] [--runs runs/bench_seeds]
    [--probe-features]
                                     [--probe-set epochs=50 --probe-set epochs=25] [-- FLAGS...]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from mosaic.baselines.published import published_category, published_fetch
from mosaic.rundir import cpu_model

REPO = Path(__file__).resolve().parents[1]
METHODS = ("mosaic", "mosaic-w/o-sa")


def run_seed(data: str, out: Path, seed: int, flags: list[str]) -> dict:
    """The seed's ``reproduce`` results (run now unless its run directory already has them)."""
    done = out / "results" / "reproduce.json"
    if not done.exists():
        print(f"seed {seed}: mosaic reproduce --out {out} {' '.join(flags)}", flush=True)
        proc = subprocess.run([sys.executable, "-m", "mosaic", "reproduce", "--data", data, "--out", str(out),
                               "--seed", str(seed), "--no-baseline", "--json", *flags], env=dict(os.environ),
                              capture_output=True, text=True)
        if proc.returncode:
            sys.stderr.write(proc.stderr[-4000:])
            raise SystemExit(f"seed {seed}: reproduce failed with exit code {proc.returncode}")
    return json.loads(done.read_text())


def _stat(values: list[float]) -> str:
    a = np.array(values, dtype=float)
    return f"{a.mean():.1f} ± {a.std(ddof=1) if len(a) > 1 else 0.0:.1f}"


def category_table(runs: dict[int, dict]) -> tuple[str, dict]:
    pub = published_category()
    seeds = list(runs)
    lines = ["| row | paper | " + " | ".join(f"seed {s}" for s in seeds) + " | mean ± std |",
             "|---|---|" + "---|" * (len(seeds) + 1)]
    summary = {}
    for behavior in ("look", "all"):
        for method in METHODS:
            for probe in ("mlp", "linear"):
                vals = [next(r["mean"] for r in runs[s]["category"] if (r["method"], r["behavior"], r["probe"])
                             == (method, behavior, probe)) for s in seeds]
                paper = pub.get(method, {}).get(behavior)  # (mean, std)
                summary[f"{method}/{behavior}/{probe}"] = float(np.mean(vals))
                lines.append(f"| {method} {behavior} ({probe}) | {'-' if paper is None else f'{paper[0]:.1f}'} | "
                             + " | ".join(f"{v:.1f}" for v in vals) + f" | {_stat(vals)} |")
    return "\n".join(lines), summary


def parse_probe_setting(text: str) -> dict:
    """``"epochs=25,lr=3e-4"`` -> ``{"epochs": 25, "lr": 0.0003}`` (values read as JSON where they
    parse, else as strings), checked against ``ProbeConfig``'s fields."""
    import dataclasses

    from mosaic.config import ProbeConfig

    fields = {f.name for f in dataclasses.fields(ProbeConfig)}
    out = {}
    for part in filter(None, text.split(",")):
        key, sep, value = part.partition("=")
        if not sep or key not in fields:
            raise SystemExit(f"--probe-set {text!r}: {part!r} is not KEY=VALUE of a probe field "
                             f"({', '.join(sorted(fields))})")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def settings_table(run_dirs: dict[int, Path], settings: list[str], probes: list[str] | None = None
                   ) -> tuple[str, dict]:
    """Category recognition per probe setting on each seed's models (a copy of the run), the paired
    difference from the first setting over seeds, and each setting's category phase time (s);
    ``probes``: the probe kinds (default the run's)."""
    import dataclasses
    import time

    from mosaic.rundir import load_run_config
    from mosaic.tasks.category import evaluate_category

    changes = {name: parse_probe_setting(name) for name in settings}
    acc: dict[tuple[str, str, str, str], list[float]] = {}
    seconds: dict[str, list[float]] = {name: [] for name in settings}
    for seed, run in run_dirs.items():
        with tempfile.TemporaryDirectory() as tmp:
            copy = Path(shutil.copytree(run, Path(tmp) / "run"))
            for name, change in changes.items():
                probe = dataclasses.replace(load_run_config(copy).probe, **change)
                start = time.time()
                for r in evaluate_category(copy, probes=probes, probe_config=probe):
                    acc.setdefault((r["method"], r["behavior"], r["probe"], name), []).append(r["mean"])
                seconds[name].append(time.time() - start)
        print(f"seed {seed}: category scored with probe settings {'; '.join(settings)}", flush=True)
    first = settings[0]
    lines = ["| row | " + " | ".join(settings) + " | " + " | ".join(f"{n} - {first}" for n in settings[1:]) + " |",
             "|---|" + "---|" * (2 * len(settings) - 1)]
    summary: dict = {"seconds": {n: float(np.mean(v)) for n, v in seconds.items()}}
    for method, b, kind in dict.fromkeys(k[:3] for k in acc):
        cells = {n: acc[(method, b, kind, n)] for n in settings}
        diffs = {n: list(np.subtract(cells[n], cells[first])) for n in settings[1:]}
        summary[f"{method}/{b}/{kind}"] = {n: float(np.mean(v)) for n, v in cells.items()}
        lines.append(f"| {method} {b} ({kind}) | " + " | ".join(_stat(v) for v in cells.values()) + " | "
                     + " | ".join(_stat(v) for v in diffs.values()) + " |")
    lines.append("| category phase (s) | " + " | ".join(_stat(v) for v in seconds.values()) + " |"
                 + " |" * (len(settings) - 1))
    return "\n".join(lines), summary


def fetch_table(runs: dict[int, dict]) -> tuple[str, dict]:
    seeds = list(runs)
    levels = ["L1", "L2", "L3", "L4"]
    lines = ["| row | " + " | ".join(levels) + " | L5 mean | L5 types >= paper (seed means) |", "|---|" + "---|" * 6]
    summary = {}
    for method in METHODS:
        pub = published_fetch()[("interactive", method)]
        lines.append(f"| paper {method} | " + " | ".join(f"{pub[lv]:.0f}" for lv in levels)
                     + f" | {np.mean([v for lv, v in pub.items() if lv.startswith('L5/')]):.1f} | |")
        for wording in ("original", "paraphrase"):
            rows = {s: {r["level"]: r["target"] for r in runs[s]["fetch"] if r["condition"] == "interactive"
                        and r["method"] == method and r.get("wording", "original") == wording} for s in seeds}
            mean = {lv: float(np.mean([rows[s][lv] for s in seeds])) for lv in rows[seeds[0]]}
            l5 = [lv for lv in mean if lv.startswith("L5/")]
            short = [f"{lv[3:]} {mean[lv]:.0f} ({pub[lv]:.0f})" for lv in l5 if mean[lv] < pub[lv]]
            wins = len(l5) - len(short)
            l5_mean = [float(np.mean([rows[s][lv] for lv in l5])) for s in seeds]
            summary[f"{method}/{wording}"] = {**{lv: mean[lv] for lv in levels}, "L5_mean": float(np.mean(l5_mean)),
                                              "L5_at_or_above_paper": wins, "L5_types": len(l5)}
            lines.append(f"| {method} {wording} | " + " | ".join(_stat([rows[s][lv] for s in seeds]) for lv in levels)
                         + f" | {_stat(l5_mean)} | {wins} / {len(l5)}"
                         + (f" (short: {', '.join(short)})" if short else "") + " |")
    return "\n".join(lines), summary


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "cy101"))
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--validation", type=int, default=0, help="score N held-out training objects per category")
    ap.add_argument("--runs", default=str(REPO / "runs" / "bench_seeds"), help="one run directory per seed here")
    ap.add_argument("--probe-features", action="store_true",
                    help="also score category with each probe.features choice on the same models")
    ap.add_argument("--probe-set", action="append", default=[], metavar="KEY=VALUE[,...]",
                    help="also score category with these probe settings on the same models (repeat: one per setting)")
    ap.add_argument("flags", nargs="*", help="after --: more mosaic reproduce flags")
    args = ap.parse_args()
    for setting in args.probe_set:
        parse_probe_setting(setting)  # a typo fails before any training
    seeds = [int(s) for s in args.seeds.split(",")]
    flags = [*(["--validation", str(args.validation)] if args.validation else []), *args.flags]
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; seeds {seeds}; reproduce flags {flags}", flush=True)
    runs = {s: run_seed(args.data, Path(args.runs) / f"seed-{s}", s, flags) for s in seeds}
    cat, cat_summary = category_table(runs)
    fetch, fetch_summary = fetch_table(runs)
    scored = f"validation folds ({args.validation} held-out training objects per category)" if args.validation else \
        "the test folds"
    print(f"\n## Category recognition (%) on {scored}, each seed's mean over 5 folds\n\n" + cat)
    print(f"\n## Fetch object on {scored}, interactive (% target selected), each seed's mean over folds x command "
          "seeds\n\n" + fetch)
    features = {}
    if args.probe_features:
        table, features = settings_table({s: Path(args.runs) / f"seed-{s}" for s in seeds},
                                         ["features=unified", "features=fused"], probes=["mlp"])
        print(f"\n## Category recognition (%, MLP probe) on {scored} by what the probe reads, mean ± std over seeds "
              "(the same models)\n\n" + table)
    settings = {}
    if args.probe_set:
        table, settings = settings_table({s: Path(args.runs) / f"seed-{s}" for s in seeds}, args.probe_set)
        print(f"\n## Category recognition (%) on {scored} by probe setting, mean ± std over seeds (the same models)"
              "\n\n" + table)
    print(json.dumps({"seeds": seeds, "flags": flags, "category": cat_summary, "fetch": fetch_summary,
                      **({"probe_features": features} if features else {}),
                      **({"probe_settings": settings} if settings else {})}))


if __name__ == "__main__":
    main()
