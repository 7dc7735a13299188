"""Rank a handful of objects for one command with a run's models (``mosaic fetch``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.catalog import get_fold
from mosaic.rundir import RunDir, eval_text_cache, load_run_config
from mosaic.tasks.fetch import (
    CONDITION_NAMES,
    TargetSide,
    centre,
    check_dims,
    conditions_of,
    fold_reps,
    score_candidates,
    trained_objects,
)
from mosaic.text.encoders import run_text_encoder


def rank_objects(run_path: str | Path, fold: int, objects: list[str], command: str, method: str | None = None,
                 condition: str = "interactive", seed: int = 0, centre_scores: bool | None = None) -> dict:
    """Score ``objects`` for one command with the fold's models: totals and per-behavior
    similarities, scored as ``evaluate_fetch`` scores (centred when the run's ``fetch_centre`` is,
    unless ``centre_scores`` says)."""
    run = RunDir(run_path)
    cfg = load_run_config(run_path)
    if not command.strip():
        raise ValueError("the command is empty; say what to fetch, e.g. \"bring an object that is heavy\"")
    if not objects:
        raise ValueError("no objects to rank (--objects A,B)")
    catalog = run.catalog()
    for o in objects:
        catalog.get(o)
    method = method or (run.methods() or [None])[0]
    if method is None:
        raise FileNotFoundError(f"{run_path} holds no trained model")
    if condition not in CONDITION_NAMES:
        raise ValueError(f"unknown condition {condition!r}; known: {', '.join(CONDITION_NAMES)}")
    reps = fold_reps(run, method, fold, conditions_of(catalog)[condition])
    if not reps:
        raise FileNotFoundError(f"{run_path}: no trained {condition} behaviors for {method} fold {fold}")
    behaviors = list(reps)
    encoder = run_text_encoder(cfg, eval_text_cache(cfg))
    q = encoder.encode([command])[0]
    check_dims(reps, len(q), f"{run_path} {method} fold {fold}")
    centred = cfg.fetch_centre if centre_scores is None else centre_scores
    if centred:
        targets = TargetSide(cfg, encoder, trained_objects(run) or catalog.names, behaviors, catalog)
        reps, q = targets.centred(fold, reps), centre(q, targets.command_mean)
    totals, sims = score_candidates(q, objects, reps, np.random.default_rng(seed))
    test = set(get_fold(fold, catalog).test)
    ranked = sorted(range(len(objects)), key=lambda i: -totals[i])
    return {"command": command, "method": method, "fold": fold, "condition": condition, "centred": bool(centred),
            "ranking": [{"object": objects[i], "total": round(float(totals[i]), 4),
                         "seen_in_training": objects[i] not in test,
                         "behaviors": {b: round(float(sims[i, j]), 4) for j, b in enumerate(behaviors)}}
                        for i in ranked]}
