"""One training unit as ``mosaic reproduce`` trains it on a CPU (CY101 features: behaviors of equal
input shapes x 5 folds, at most ``CPU_UNIT_MEMBERS`` members vmapped, one fusion, default settings):
its wall time, and the arithmetic rate that implies, to tell a compute-bound trainer from one losing
time to overhead.

    python benchmarks/bench_unit.py [--data ../shared/data/cy101] [--behaviors tap,push] [--fusion
    attention]
                                    [--threads 1] [--repeats 2] [--compile]
    python benchmarks/bench_unit.py --total

``--total`` counts the training arithmetic of a whole default ``mosaic reproduce`` the same way
(both fusions, every behavior and fold) and the time it needs at the measured rate and at the rate
of the matrix shapes alone: a floor under the training phase that no scheduling can go below.

The rate counts each step as 3 forwards (forward, and a backward of about twice its products) of the
model's ``mosaic.models.flops.sample_flops`` per sample, for every member's batch. ``--compile``
asks what ``torch.compile`` (inductor) of the vmapped step would give: the benchmark wraps the
trainer's ``vmap`` with it (mosaic has no such option; this is the experiment that decides whether
it should). Its first repeat includes the compilation. """

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

import mosaic.training.trainer as trainer
from mosaic.catalog import get_fold, n_folds
from mosaic.config import DatasetConfig, RunConfig, with_overrides
from mosaic.data.loading import dataset_catalog, load_dataset
from mosaic.engines import torch_threads
from mosaic.models.flops import sample_flops
from mosaic.text.encoders import load_text_encoder
from mosaic.training.text_targets import description_bank
from mosaic.training.units import CPU_UNIT_MEMBERS

REPO = Path(__file__).resolve().parents[1]


def _compiled_vmap() -> None:
    vmap = trainer.vmap
    trainer.vmap = lambda fn, **kw: torch.compile(vmap(fn, **kw), dynamic=False)


def _steps(cfg: RunConfig, fit_rows: list[int]) -> tuple[int, int]:
    """(steps, batch) of a unit whose members have ``fit_rows`` training rows: the trainer's full
    batches."""
    batch = min(cfg.train.batch_size, min(fit_rows))
    return cfg.train.epochs * max(1, max(fit_rows) // batch), batch


def reproduce_arithmetic(data_root: str, rates: tuple[float, ...]) -> None:
    """The training arithmetic of a default ``mosaic reproduce`` (both fusions x every behavior x
    every fold, each member counted as if alone) and the time it needs at each rate in ``rates``
    (GFLOP/s, both cores)."""
    cfg = RunConfig(out="unused", dataset=DatasetConfig(root=data_root))
    catalog = dataset_catalog(cfg.dataset)
    data = load_dataset(cfg.dataset, progress=False)
    text_dim = load_text_encoder(cfg.train.text_encoder).dim  # the weights load only to embed
    total = 0.0
    for fusion in ("attention", "concat"):
        model = dataclasses.replace(cfg.train.model, fusion=fusion)
        for bd in data.values():
            per_sample = sample_flops(bd.input_shapes, text_dim, model)
            for k in range(n_folds(catalog)):
                steps, batch = _steps(cfg, [len(bd.rows_of(get_fold(k, catalog).train))])
                total += 3 * per_sample * batch * steps
    print(f"training arithmetic of a default reproduce: {total / 1e12:.2f} TFLOP")
    for rate in rates:
        print(f"  at {rate:.0f} GFLOP/s: {total / rate / 1e9:.1f} s")
    print(json.dumps({"training_tflop": round(total / 1e12, 3)}))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "cy101"))
    ap.add_argument("--behaviors", default="tap,push", help="behaviors of equal input shapes (5 folds each)")
    ap.add_argument("--fusion", default="attention")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (reproduce: one per worker, 2 workers)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--compile", action="store_true", help="torch.compile the vmapped step (an experiment)")
    ap.add_argument("--total", action="store_true", help="the whole reproduce's training arithmetic, and its time "
                    "at 2 cores x the measured 29 GFLOP/s and x the 75 GFLOP/s of the same matrix shapes alone")
    args = ap.parse_args()
    if args.total:
        return reproduce_arithmetic(args.data, (2 * 29.0, 2 * 75.0))
    behaviors = args.behaviors.split(",")
    cfg = with_overrides(RunConfig(out="unused", dataset=DatasetConfig(root=args.data), behaviors=behaviors),
                         {"train.model.fusion": args.fusion})
    catalog = dataset_catalog(cfg.dataset)
    data = load_dataset(cfg.dataset, behaviors, progress=False)
    if len({tuple(data[b].input_shapes.items()) for b in behaviors}) > 1:
        raise SystemExit(f"--behaviors {args.behaviors}: their inputs differ in shape, so they train in separate units")
    banks = description_bank(load_text_encoder(cfg.train.text_encoder), catalog.names, behaviors,
                             cfg.train.n_descriptions, cfg.train.seed, catalog=catalog,
                             recipe=cfg.train.descriptions_recipe)
    members = [trainer.Member(data[b], banks[b], get_fold(k, catalog)) for b in behaviors
               for k in range(n_folds(catalog))][:CPU_UNIT_MEMBERS]
    if args.compile:
        _compiled_vmap()
    steps, batch = _steps(cfg, [len(m.data.rows_of(m.fold.train)) for m in members])
    per_sample = sample_flops(data[behaviors[0]].input_shapes, banks[behaviors[0]].shape[-1], cfg.train.model)
    step_flops = 3 * per_sample * batch * len(members)
    runs = []
    with torch_threads(args.threads):
        for r in range(args.repeats):
            t = time.time()
            results = trainer.train_members(members, catalog.names, cfg.train, catalog)
            runs.append(time.time() - t)
            print(f"repeat {r}: {runs[-1]:.1f} s ({steps} steps of {len(members)} members x {batch} samples; "
                  f"{steps * step_flops / runs[-1] / 1e9:.1f} GFLOP/s)", flush=True)
    checksum = float(np.abs(results[0].reps).sum())
    print(json.dumps({"behaviors": behaviors, "fusion": args.fusion, "members": len(members), "threads": args.threads,
                      "compile": args.compile, "steps": steps, "gflop_per_step": round(step_flops / 1e9, 3),
                      "seconds": [round(x, 2) for x in runs], "reps_checksum": checksum}))


if __name__ == "__main__":
    main()
