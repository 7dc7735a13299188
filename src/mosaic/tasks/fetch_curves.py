"""Active fetch's accuracy against the number of interactions performed: per level and wording,
the active order and a random order of the same interactions (no stopping), over the run's folds x
command seeds, written to ``RUN/results/fetch_curve.{json,csv}`` (the report's figure)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.rundir import RunDir, eval_text_cache, load_run_config
from mosaic.tasks.fetch import TargetSide, conditions_of, generated_commands, trained_objects
from mosaic.tasks.fetch_calibrated import Scoring, calibrated_outcome
from mosaic.text.commands import WORDINGS, reword
from mosaic.text.encoders import load_text_encoder


def interaction_curves(run_path: str | Path, condition: str = "interactive",
                       wordings: list[str] | None = None) -> list[dict]:
    """Accuracy (percent) after n interactions per wording, level and order (``active``,
    ``random``) under the calibrated scorer, with ``condition``'s behaviors, in ``wordings``
    (default: every one); written to
    ``RUN/results/fetch_curve``. Needs the run's calibration models.

    Returns:
        Rows ``{"wording", "level", "order", "interactions", "target"}``.
    """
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
    for wording in wordings or WORDINGS:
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
    out += fixed_subsets(run, method, sets[seeds[0]])
    run.write_rows("fetch_curve", out)
    return out


def fixed_subsets(run: RunDir, method: str, sets: dict) -> list[dict]:
    """``mosaic evaluate behaviors``' fetch curve (Algorithm 2 with each command's k best-matching
    interactive behaviors, chosen before touching a candidate; original wording, first command
    seed) as interactions: k times the command's candidates."""
    from mosaic.tasks.behaviors import fetch_curve

    candidates = {level: max(len(c.candidates) for cmds in by_fold.values() for c in cmds)
                  for level, by_fold in sets.items() if any(by_fold.values())}
    return [{"wording": "original", "level": r["level"], "order": "fixed-subset",
             "interactions": r["behaviors"] * candidates[r["level"]], "target": r["mean"]}
            for r in fetch_curve(run, method, list(candidates))]
