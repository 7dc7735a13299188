"""Fused vectors for unit files saved without them (by a mosaic before category probes read them): recomputed
from each unit's saved model, its training statistics and the run's data, and written into the file only once that
model, run again, reproduces the representations the unit saved."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from mosaic.config import ModelConfig, from_dict
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.loading import load_dataset
from mosaic.data.transforms import Standardizer, apply_standardization
from mosaic.encoders.weights import load_weights_file
from mosaic.io import read_json
from mosaic.models.mosaic import MosaicModel
from mosaic.rundir import RunDir, load_run_config
from mosaic.training.trainer import embed_features

#: how far a unit's model, run again, may land from the representations it saved (on a default CY101 run the same
#: forward gives them bit for bit; the margin is for another BLAS or thread count than training's)
REPRODUCE_ATOL = 1e-4


def add_fused_vectors(run_path: str | Path, progress: bool = False) -> int:
    """Recompute the fused vectors of every unit file saved without them (by a mosaic before they were saved)
    from the unit's saved model, its training statistics and the run's data, and add them to the file; returns
    how many files gained them. A unit is changed only once its model, run again on those inputs, reproduces the
    representations it saved (to ``REPRODUCE_ATOL``): otherwise (the data or the code changed since) a
    ValueError names it, and it and the units after it keep their files as they were."""
    run = RunDir(run_path)
    old = run.units_without("fused")
    if not old:
        return 0
    cfg = load_run_config(run_path)
    method_of = {run.method_dir(m).resolve(): m for m in run.methods()}
    # a folder without its method's train_config.json holds no method the run evaluates
    units = [(method_of[p.parent.parent.resolve()], int(p.parent.name[4:]), p.stem) for p in old
             if p.parent.parent.resolve() in method_of]
    if not units:
        return 0
    data = load_dataset(cfg.dataset, sorted({b for _, _, b in units}), progress=progress, compute=cfg.compute)
    for method, fold, b in units:
        run.add_fused(method, fold, b, _recomputed_fused(run, method, fold, data[b]))
    print(f"{run.root}: added fused vectors to {len(units)} unit file(s) saved without them, recomputed from their "
          "saved models (each reproduced its saved representations)", file=sys.stderr, flush=True)
    return len(units)


def _recomputed_fused(run: RunDir, method: str, fold: int, data: BehaviorData) -> np.ndarray:
    """One unit's fused vectors, rows as in its file, from its saved model run again on ``data`` (checked: the
    same forward reproduces the representations the unit saved)."""
    base = run.unit(method, fold, data.behavior)
    objects, trials, saved = run.load_unit(method, fold, data.behavior)
    info = read_json(base.with_suffix(".json"))
    try:
        stats = {m: Standardizer.from_json(st) for m, st in info["standardisation"].items()}
        shapes = {m: tuple(s) for m, s in info["input_shapes"].items()}
        model = MosaicModel(shapes, saved.shape[1],
                            from_dict(ModelConfig, run.method_config(method)["train"]["model"], "model"))
        model.load_state_dict(load_weights_file(base.with_suffix(".safetensors")))
        modalities, transforms = list(info["modalities"]), dict(info.get("input_transforms", {}))
    except (KeyError, TypeError, AttributeError, RuntimeError) as e:  # saved before these fields, or damaged
        raise ValueError(f"{base}: its saved model or training statistics are incomplete "
                         f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else e})") from e
    index = {k: i for i, k in enumerate(zip(data.objects.tolist(), data.trials.tolist(), strict=True))}
    keys = list(zip(objects.tolist(), trials.tolist(), strict=True))
    missing = [k for k in keys if k not in index]
    if missing:
        raise ValueError(f"{base}.npz: the run's data no longer holds {len(missing)} of the trials it was trained on "
                         f"(e.g. {missing[0]})")
    if transforms != dict(data.report.transformed):
        raise ValueError(f"{base}.npz: its inputs were transformed by {transforms} in training, the run's data now "
                         f"by {dict(data.report.transformed)}")
    rows = np.array([index[k] for k in keys], dtype=int)
    reps, fused = embed_features(model, apply_standardization({m: data.modalities[m][rows] for m in modalities},
                                                              stats))
    worst = float(np.abs(reps - saved).max()) if len(reps) else 0.0
    if not worst <= REPRODUCE_ATOL:
        raise ValueError(f"{base}.npz: its saved model, run again, lands up to {worst:.2g} from the representations "
                         f"it saved (more than {REPRODUCE_ATOL:g}): the data or the code changed since it was trained")
    return fused
