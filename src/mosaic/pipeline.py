"""End-to-end runs: train MOSAIC per (fold, behavior), then the tasks, then the tables and figures.

This module only orchestrates: the configs are in ``mosaic.config``, the data in ``mosaic.data``, training in
``mosaic.training``, the evaluations in ``mosaic.tasks`` and the tables and plots in ``mosaic.report``.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import torch
from tqdm.auto import tqdm

from mosaic.catalog import check_behavior, get_fold, load_catalog
from mosaic.config import RunConfig, TrainConfig
from mosaic.data.loading import load_dataset
from mosaic.io import read_json, write_json, write_text
from mosaic.registry import FUSIONS
from mosaic.rundir import RunDir, method_of_fusion, write_run_config
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch
from mosaic.text.encoders import load_text_encoder
from mosaic.training.text_targets import description_bank
from mosaic.training.trainer import train_folds


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _unit_specs(cfg: RunConfig, run: RunDir) -> list[tuple[Path, dict, TrainConfig]]:
    """Per fusion: its method's ``train_config.json``, the settings it must hold (checked on resume) and its
    training config."""
    specs = []
    for fusion in cfg.fusions:
        FUSIONS.get(fusion)  # an unknown fusion is an error naming the known ones, before anything is written
        tc = dataclasses.replace(cfg.train, model=dataclasses.replace(cfg.train.model, fusion=fusion))
        method = method_of_fusion(fusion)
        spec = {"method": method, "train": tc.to_dict(), "dataset": dataclasses.asdict(cfg.dataset)}
        cfg_path = run.method_dir(method) / "train_config.json"
        if cfg_path.exists() and read_json(cfg_path) != spec:
            raise ValueError(f"{cfg_path} was trained with other settings; use another --out, or delete it")
        specs.append((cfg_path, spec, tc))
    return specs


def train_run(cfg: RunConfig, progress: bool = True) -> RunDir:
    """Train every (fusion, fold, behavior) not yet in the run directory; a stopped run resumes here."""
    run = RunDir(cfg.out)
    catalog = load_catalog()
    behaviors = [check_behavior(b) for b in cfg.behaviors]
    folds = [get_fold(k, catalog) for k in cfg.folds]
    specs = _unit_specs(cfg, run)
    todo = []
    for _path, spec, tc in specs:
        for b in behaviors:
            missing = [f for f in folds if not run.has_unit(spec["method"], f.index, b)]
            if missing:
                todo.append((spec["method"], tc, b, missing))
    write_run_config(cfg)  # only once every method's settings agree with what the run directory holds
    for cfg_path, spec, _tc in specs:
        write_json(cfg_path, spec)
    if not todo:
        return run
    needed = sorted({t[2] for t in todo})
    data = load_dataset(cfg.dataset, needed, progress=progress)
    encoder = load_text_encoder(cfg.train.text_encoder, cfg.text_cache, **cfg.train.text_encoder_options)
    banks = description_bank(encoder, catalog.names, needed, cfg.train.n_descriptions, cfg.train.seed, catalog,
                             cfg.train.descriptions_recipe)
    bar = tqdm(todo, desc="training", unit="model set", disable=not progress, file=sys.stderr)
    threads = torch.get_num_threads()
    if cfg.train.threads:
        torch.set_num_threads(cfg.train.threads)
    try:
        for method, tc, b, missing in bar:
            bar.set_postfix_str(f"{method} {b} folds {[f.index for f in missing]}")
            for r in train_folds(data[b], missing, banks[b], catalog.names, tc, catalog):
                info = {"history": r.history, "best_epoch": r.best_epoch, "holdout": r.holdout,
                        "temperature": r.temperature, "modalities": data[b].modality_names}
                run.save_unit(method, r.fold, b, data[b].objects, data[b].trials, r.reps, r.model.state_dict(),
                              info)
    finally:
        torch.set_num_threads(threads)
    return run


def reproduce(cfg: RunConfig, progress: bool = True, sinapov: bool = True) -> dict:
    """Both fusions x folds x behaviors, both tasks, all generated levels, the baseline; tables printed."""
    from mosaic.report.tables import render_tables

    t0 = time.time()
    timing: dict[str, float] = {}
    train_run(cfg, progress)
    timing["train"] = time.time() - t0
    _log(f"trained in {timing['train']:.1f}s; evaluating category recognition")
    t = time.time()
    category = evaluate_category(cfg.out)
    timing["category"] = time.time() - t
    _log("evaluating fetch")
    t = time.time()
    fetch = evaluate_fetch(cfg.out, ceiling=True)
    timing["fetch"] = time.time() - t
    baseline: list[dict] = []
    if sinapov and cfg.dataset.layout == "features":
        t = time.time()
        baseline = _sinapov_rows(cfg)
        timing["baseline"] = time.time() - t
    tables = render_tables(category, fetch, baseline)
    write_text(Path(cfg.out) / "tables.md", tables)
    try:
        from mosaic.report.plots import plot_results

        plot_results(category, fetch, Path(cfg.out))
    except ImportError:  # matplotlib is a dependency; a broken install only loses the figures
        _log("matplotlib not importable: no figures written")
    timing["total"] = time.time() - t0
    write_json(Path(cfg.out) / "results" / "reproduce.json",
               {"category": category, "fetch": fetch, "baseline": baseline,
                "seconds": {k: round(v, 2) for k, v in timing.items()}})
    _log("time (s): " + ", ".join(f"{k} {v:.1f}" for k, v in timing.items()))
    return {"category": category, "fetch": fetch, "baseline": baseline, "tables": tables}


def _sinapov_rows(cfg: RunConfig) -> list[dict]:
    """The reproduced Sinapov 2014 baseline's behavior rows, cached in the run directory."""
    from mosaic.baselines.run import run_sinapov2014

    _log("running the Sinapov 2014 baseline")
    out = run_sinapov2014(cfg.dataset.root, Path(cfg.out) / "baselines" / "sinapov2014", cfg.folds, cfg.behaviors,
                          cfg.train.seed)
    return out["category"]
