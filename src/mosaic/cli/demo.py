"""``mosaic demo``: synthesize a small CY101 and run the raw-sensor pipeline on it (no data, no
network)."""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

from mosaic.cli import emit
from mosaic.cli.options import add_compute_args, add_flags, run_config_from_args
from mosaic.data.synthetic import DEMO_BEHAVIORS, DEMO_CATEGORIES

#: where the demo's defaults differ from the dataclasses' (by option path): a small, fast run on
#: synthetic data
DEMO_DEFAULTS = {"dataset.layout": "binary", "behaviors": DEMO_BEHAVIORS, "train.epochs": 5, "train.batch_size": 32,
                 "train.threads": 2, "train.n_descriptions": 10, "commands_per_fold": 10}
#: the run's options the demo takes flags for
DEMO_FLAGS = ("--vision-encoder", "--audio-encoder", "--folds", "--epochs", "--batch-size", "--descriptions",
              "--commands-per-fold", "--threads", "--seed")


def _demo(args) -> int:
    """Synthesize a small CY101, then train and evaluate MOSAIC on it through the raw pipeline."""
    from mosaic.data.synthetic.synthesize import SynthConfig, choose_objects, parse_size, synthesize
    from mosaic.engines import make_engine
    from mosaic.io import write_text
    from mosaic.pipeline import train_run
    from mosaic.report.tables import render_tables
    from mosaic.rundir import RunDir
    from mosaic.tasks.category import evaluate_category
    from mosaic.tasks.fetch import evaluate_fetch

    t0 = time.time()
    out = Path(args.out or f"mosaic-demo-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    args.out = str(out)
    behaviors = [b.strip() for b in args.behaviors.split(",") if b.strip()]
    w, h = parse_size(args.size)
    if args.objects:
        objects = choose_objects(args.objects)
    else:
        objects = choose_objects(5, categories=[c.strip() for c in args.categories.split(",") if c.strip()])
    tmp = Path(tempfile.mkdtemp(prefix="mosaic-demo-"))
    try:
        data = tmp / "cy101-synthetic"
        cfg = run_config_from_args(args, demo_config(out, data, tmp / "frozen-features"))
        _log(f"[demo] synthesizing {len(objects)} objects x {len(behaviors)} behaviors x 5 trials in {data}")
        synthesize(data, "binary", objects, behaviors,
                   SynthConfig(width=w, height=h, time_scale=args.time_scale, seed=cfg.train.seed), progress=True)
        _log(f"[demo] frozen features ({cfg.dataset.vision_encoder}, {cfg.dataset.audio_encoder}), then training "
             f"{len(cfg.fusions)} fusions x folds {cfg.folds or 'all'} x {len(behaviors)} behaviors")
        engine = make_engine(cfg.compute)
        with engine.started(imports=("mosaic.pipeline", "mosaic.tasks.category")):  # they train, then probe
            train_run(cfg, progress=True, engine=engine)
            _log(f"[demo] trained after {time.time() - t0:.0f}s; category recognition")
            category = evaluate_category(out, compute=cfg.compute, engine=engine)
        _log("[demo] fetch object")
        fetch = evaluate_fetch(out)
    finally:
        if args.keep_data:
            _log(f"[demo] synthetic data kept in {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    tables = render_tables(category, fetch, RunDir(out).catalog(), [], paper=False)  # synthetic: not the paper's
    write_text(out / "tables.md", tables)
    catalog = RunDir(out).catalog()
    n_cats = len({catalog.category_of(o) for o in objects})
    emit({"category": category, "fetch": fetch, "run": str(out), "seconds": round(time.time() - t0, 1)},
         args.json, tables + f"\nSynthetic CY101 ({len(objects)} objects in {n_cats} categories; "
         f"{', '.join(behaviors)}): category chance is {100 / n_cats:.0f}%.\n"
         f"run directory: {out} (tables.md, results/, config.json); {time.time() - t0:.0f}s")
    return 0


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def demo_config(out: Path, data: Path, cache: Path):
    """The demo's defaults (``DEMO_DEFAULTS``) on the synthetic binary set; its flags override
    them."""
    from mosaic.config import DatasetConfig, RunConfig, with_overrides

    base = RunConfig(out=str(out), dataset=DatasetConfig(root=str(data), cache_dir=str(cache)))
    return with_overrides(base, DEMO_DEFAULTS)


def add_parser(sub: argparse._SubParsersAction) -> None:
    d = sub.add_parser("demo", help="synthesize a small CY101 and run the whole raw pipeline on it (no data, "
                       "no network; a few minutes on 2 cores)")
    d.add_argument("--out", help="run directory (default: ./mosaic-demo-<date>-<time>)")
    d.add_argument("--categories", default=DEMO_CATEGORIES, help=f"object categories (default {DEMO_CATEGORIES})")
    d.add_argument("--objects", type=int, help="instead of --categories: N objects as whole categories of 5")
    d.add_argument("--behaviors", default=DEMO_BEHAVIORS, help=f"default {DEMO_BEHAVIORS}")
    d.add_argument("--size", default="32x24", help="frame size (default 32x24)")
    d.add_argument("--time-scale", type=float, default=0.05, help="durations as a fraction of CY101's")
    add_flags(d, lambda f: f.name in DEMO_FLAGS, DEMO_DEFAULTS, aliases={"--commands-per-fold": "--commands"})
    add_compute_args(d)
    d.add_argument("--keep-data", action="store_true", help="keep the synthetic data folder")
    d.add_argument("--json", action="store_true")
    d.set_defaults(func=_demo)
