"""A bundle's calibrated score model (``scoring`` in ``bundle.json``, moments in
``scoring.safetensors``) and active fetch with it: ``mosaic.fetch(..., policy="active")`` asks for
the interactions it wants through ``perform(candidate, behavior)`` (a robot performs them) or reads
recorded trials.

Written by ``mosaic export`` when the run has calibration models (``mosaic train --calibration``):
the exported fold's score model (fitted on its cross-fitted calibration objects only), the
temperature of all its behaviors, and per behavior the moments of its training rows (the
standardisation reference) with the mean training target and generic-command mean of the centred
variant. """

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.artifacts.checks import ModelFormatError
from mosaic.tasks.calibration import Moments, reference_stats
from mosaic.tasks.scoring import VARIANTS, BehaviorFit, ScoreModel, asked_types

SCORING_FILE = "scoring.safetensors"


@dataclass
class BundleScoring:
    """What active fetch needs of a bundle: the score model, its temperature, per behavior the
    reference moments (raw, centred) and mean training target, and the generic-command mean."""

    model: ScoreModel
    temperature: float
    moments: dict[str, list[Moments]]
    target_means: dict[str, np.ndarray]
    command_mean: np.ndarray


def export_scoring(run, cfg, method: str, fold: int, encoder, catalog, behaviors: list[str], stage: Path
                   ) -> dict | None:
    """Write ``scoring.safetensors`` into ``stage`` and return ``bundle.json``'s ``scoring`` entry
    (None: the run has no calibration models of ``method``'s ``fold``)."""
    from safetensors.numpy import save_file

    from mosaic.rundir import RunDir
    from mosaic.tasks.fetch import TargetSide, trained_objects
    from mosaic.tasks.fetch_calibrated import Scoring
    from mosaic.tasks.scoring import calibration_dir

    calib = RunDir(calibration_dir(run.root))
    if not calib.config_path.exists() or fold not in calib.trained_units(method):
        return None
    targets = TargetSide(cfg, encoder, trained_objects(run) or catalog.names, behaviors, catalog)
    calibrated = Scoring(scorer="calibrated").calibrated_run(run, cfg, encoder, targets)
    model = calibrated.model(method, fold, behaviors)
    side = calibrated.side(method, fold, behaviors)
    tensors = {}
    for b in behaviors:
        for v, mo in zip(VARIANTS, side.reference[b], strict=True):
            tensors[f"{b}/{v}/mean"] = mo.mean.astype(np.float64)
            tensors[f"{b}/{v}/cov"] = mo.cov.astype(np.float64)
        tensors[f"{b}/target_mean"] = np.asarray(calibrated.target_mean(calibrated_train(calibrated, fold), b),
                                                 np.float64)
    tensors["command_mean"] = np.asarray(calibrated.command_mean, np.float64)
    save_file(tensors, str(stage / SCORING_FILE))
    return {"file": SCORING_FILE, "temperature": model.temperature(behaviors), "fits": model.to_json()}


def calibrated_train(calibrated, fold: int) -> list[str]:
    from mosaic.tasks.calibration import fold_train_objects

    return fold_train_objects(calibrated.catalog, fold, calibrated.all_objects)


def read_scoring(root: Path, doc: dict, dim: int) -> BundleScoring | None:
    """The bundle's ``scoring`` (None: exported without calibration models); a malformed one is a
    ``ModelFormatError`` naming the file."""
    entry = doc.get("scoring")
    if entry is None:
        return None
    top = root / "bundle.json"
    try:
        from safetensors.numpy import load_file

        tensors = load_file(str(root / entry["file"]))
        fits = {b: {tuple(k.split("|")): BehaviorFit(**f) for k, f in per.items()} for b, per in entry["fits"].items()}
        moments = {b: [Moments(tensors[f"{b}/{v}/mean"], tensors[f"{b}/{v}/cov"]) for v in VARIANTS]
                   for b in doc["behaviors"]}
        means = {b: tensors[f"{b}/target_mean"] for b in doc["behaviors"]}
        scoring = BundleScoring(ScoreModel(fits), float(entry["temperature"]), moments, means, tensors["command_mean"])
    except (KeyError, TypeError, ValueError, OSError) as e:
        raise ModelFormatError(f"{top}: malformed scoring ({type(e).__name__}: {e}); export the run again") from e
    bad = [b for b, m in moments.items() if m[0].mean.shape != (dim,) or m[0].cov.shape != (dim, dim)]
    if bad or not all(np.isfinite(t).all() for t in tensors.values()):
        raise ModelFormatError(f"{top}: scoring moments of {', '.join(bad) or 'some behavior'} are not {dim}-d and "
                               "finite; export the run again")
    return scoring


def _unit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, np.float64).reshape(-1)
    return x / max(float(np.linalg.norm(x)), 1e-12)


def active_fetch(command: str, q: np.ndarray, names: list[str], behaviors: list[str], scoring: BundleScoring,
                 catalog, trial: Callable[[str, str], np.ndarray | None], rule=None) -> list[dict]:
    """Active fetch over ``names``: each chosen (candidate, behavior) is asked of ``trial`` (a
    unified representation, or None: it cannot be performed), until ``rule`` stops it
    (``mosaic.tasks.active.StopRule``; None: its defaults).

    Returns:
        ``[{"object", "posterior", "total", "behaviors": {behavior: log ratio}}]``, best first
        (``total``: the summed log ratio times the temperature); the performed interactions are
        each row's ``behaviors``, in order.
    """
    from mosaic.tasks.active import StopRule, run_episode

    key = asked_types(command, catalog)
    q_raw = _unit(q)
    q_c = _unit(q_raw - scoring.command_mean)
    fits = [scoring.model.fit_for(b, key) for b in behaviors]
    sep = np.array([f.weight * f.separation if f else 0.0 for f in fits])
    spread = np.array([max(f.weight * f.spread, 1e-12) if f else 1.0 for f in fits])
    stats = {b: reference_stats(scoring.moments[b], q_raw, q_c) for b in behaviors}
    performed: dict[str, dict[str, float]] = {o: {} for o in names}

    def observe(i: int, j: int) -> float | None:
        b, f = behaviors[j], fits[j]
        rep = trial(names[i], b)
        if rep is None or f is None:
            return None
        r = _unit(rep)
        m, sd = stats[b]
        v = VARIANTS.index(f.variant)
        sim = float(r @ q_raw) if v == 0 else float(_unit(r - scoring.target_means[b]) @ q_c)
        value = float(f.log_ratio((sim - m[0, v]) / sd[0, v]))
        performed[names[i]][b] = round(value, 6)
        return value

    run_episode(observe, len(names), sep, spread, "active", rule or StopRule(), temperature=scoring.temperature,
                stop=True)
    totals = np.array([scoring.temperature * sum(performed[o].values()) for o in names])
    post = np.exp(totals - totals.max())
    post /= post.sum()
    rows = [{"object": o, "posterior": round(float(p), 6), "total": round(float(t), 6), "behaviors": performed[o]}
            for o, p, t in zip(names, post, totals, strict=True)]
    return sorted(rows, key=lambda r: -r["posterior"])
