"""The calibrated scorer's data: a fold's representations in both similarity variants with their
standardisation reference (``FoldSide``), the calibration commands (generated from the catalog over
the calibration objects only), the score model fitted on them (``fit_fold``), and the log ratios of
a fold's commands' drawn trials (``command_log_ratios``).

Which objects enter what: the score model of fold k is fitted on the cross-fitted calibration model
of fold k (``RUN/calibration``): its representations of the objects it held out (fold k's training
objects it never saw) are the observations, its representations of the objects it trained on the
standardisation reference; a command is generated over the held-out objects. Applying it to fold k's
test commands standardises with fold k's own model's training rows. """

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mosaic.catalog import Catalog, get_fold
from mosaic.tasks.scoring import (
    TIE_BREAK,
    VARIANTS,
    Observations,
    ScoreModel,
    _vocabulary,
    asked_types,
    fit_score_model,
)
from mosaic.tasks.trials import ObjectReps, TrialPlan, centre
from mosaic.text.commands import LEVELS, WORDINGS, Command, CommandError, generate_commands, reword
from mosaic.text.encoders import normalise

#: calibration commands per fold and level (both wordings)
CALIBRATION_COMMANDS = 40
#: seeds the calibration commands (apart from the evaluation's command seeds)
CALIBRATION_COMMAND_SEED = 1_000_003


@dataclass
class FoldSide:
    """One model's representations of a fold per behavior, raw and centred (``centred``: without
    the mean training target of the model's training objects), and the rows of its training objects
    (the standardisation reference) in both variants."""

    raw: dict[str, ObjectReps]
    centred: dict[str, ObjectReps]
    reference: dict[str, list[Moments]]

    def stats(self, behavior: str, q_raw: np.ndarray, q_centred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, std)``, each ``(commands, len(VARIANTS))``: each command's similarity to the
        reference rows of ``behavior``."""
        return reference_stats(self.reference[behavior], q_raw, q_centred)


@dataclass
class Moments:
    """The mean and (population) covariance of a behavior's reference rows in one variant: a
    command's similarity to them has mean ``q . mean`` and variance ``q' cov q``."""

    mean: np.ndarray
    cov: np.ndarray

    @classmethod
    def of(cls, rows: np.ndarray) -> Moments:
        x = np.asarray(rows, np.float64)
        mu = x.mean(0)
        return cls(mu, (x - mu).T @ (x - mu) / len(x))


def reference_stats(moments: list[Moments], q_raw: np.ndarray, q_centred: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, std)`` per command and variant of its similarity to the reference rows."""
    ms, sds = [], []
    for q, mo in zip((q_raw, q_centred), moments, strict=True):
        q = np.atleast_2d(np.asarray(q, np.float64))
        ms.append(q @ mo.mean)
        sds.append(np.sqrt(np.maximum(((q @ mo.cov) * q).sum(1), 1e-12)))
    return np.stack(ms, 1), np.stack(sds, 1)


def fold_side(reps: dict[str, ObjectReps], train_objects: list[str], target_mean: Callable[[str], np.ndarray]
              ) -> FoldSide:
    """``FoldSide`` of uncentred ``reps``; ``train_objects`` the model's training objects,
    ``target_mean(behavior)`` their mean training target."""
    centred, reference = {}, {}
    for b, r in reps.items():
        centred[b] = ObjectReps(r.objects, centre(r.reps, target_mean(b)))
        sel = np.isin(np.asarray(r.objects), list(train_objects))
        if not sel.any():
            raise ValueError(f"{b}: no representation of a training object to standardise against")
        reference[b] = [Moments.of(r.reps[sel]), Moments.of(centred[b].reps[sel])]
    return FoldSide(reps, centred, reference)


def calibration_commands(catalog: Catalog, fold: int, seed: int = CALIBRATION_COMMAND_SEED,
                         n: int = CALIBRATION_COMMANDS) -> list[Command]:
    """L1-L4 and L5 per property type over the *test* objects of ``catalog``'s ``fold`` (for a
    calibration catalog: the held-out training objects), as many as exist up to ``n`` per level, in
    every wording."""
    out: list[Command] = []
    for level, ptype in [(lv, None) for lv in LEVELS if lv != 5] + [(5, t) for t in catalog.l5_types]:
        k = n
        while k >= 1:
            try:
                cmds = generate_commands(level, fold, k, seed, ptype, catalog=catalog)
                break
            except CommandError:
                k //= 2
        else:
            continue
        for w in WORDINGS:
            out += reword({fold: cmds}, w, seed)[fold]
    return out


def _observations(side: FoldSide, b: str, commands: list[Command], q_raw: np.ndarray, q_centred: np.ndarray,
                  keys: list[tuple[str, ...]]) -> tuple[Observations, np.ndarray]:
    """Every trial of every candidate of ``commands`` under behavior ``b``, standardised."""
    m, sd = side.stats(b, q_raw, q_centred)
    index = side.raw[b].index()
    cmd, cand, key, tgt, zs = [], [], [], [], []
    for c, command in enumerate(commands):
        for i, o in enumerate(command.candidates):
            rows = index.get(o)
            if rows is None:
                continue
            z = np.stack([(side.raw[b].reps[rows].astype(np.float64) @ q_raw[c] - m[c, 0]) / sd[c, 0],
                          (side.centred[b].reps[rows].astype(np.float64) @ q_centred[c] - m[c, 1]) / sd[c, 1]], 1)
            zs.append(z)
            cmd += [c] * len(rows)
            cand += [i] * len(rows)
            key += [keys[c]] * len(rows)
            tgt += [i == 0] * len(rows)
    z_all = np.concatenate(zs) if zs else np.zeros((0, len(VARIANTS)))
    return Observations(np.asarray(cmd, np.int64), key, np.asarray(tgt, bool), z_all), np.asarray(cand, np.int64)


def encode_commands(encode: Callable[[list[str]], np.ndarray], commands: list[Command],
                    command_mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The commands' embeddings, raw and centred (without ``command_mean``), normalised."""
    q = normalise(encode([c.query for c in commands])) if commands else np.zeros((0, len(command_mean)))
    return q.astype(np.float64), np.asarray(centre(q, command_mean), np.float64)


def fit_fold(side: FoldSide | list[FoldSide], catalog: Catalog | list[Catalog], fold: int,
             encode: Callable[[list[str]], np.ndarray], command_mean: np.ndarray) -> ScoreModel:
    """The score model of ``fold`` from a calibration model's ``side`` (or several: one per
    calibration repeat, their observations pooled); ``catalog`` is the calibration catalog (its
    fold's test objects: the held-out training objects the commands are generated over)."""
    sides = side if isinstance(side, list) else [side]
    catalogs = catalog if isinstance(catalog, list) else [catalog]
    parts, n_commands, n_cand = [], 0, 1
    for sd, cat in zip(sides, catalogs, strict=True):
        commands = calibration_commands(cat, fold)
        if not commands:
            continue
        vocab = _vocabulary(cat)
        keys = [asked_types(c.query, cat, vocab) for c in commands]
        q_raw, q_centred = encode_commands(encode, commands, command_mean)
        parts.append({b: (*_observations(sd, b, commands, q_raw, q_centred, keys), n_commands) for b in sd.raw})
        n_commands += len(commands)
        n_cand = max(n_cand, max(len(c.candidates) for c in commands))
    if not parts:
        raise ValueError(f"fold {fold}: no calibration command can be generated over its held-out training objects")
    observations, candidates = {}, {}
    for b in parts[0]:
        obs = [p[b] for p in parts if b in p]
        observations[b] = Observations(np.concatenate([o.command + off for o, _, off in obs]),
                                       [k for o, _, _ in obs for k in o.key],
                                       np.concatenate([o.target for o, _, _ in obs]),
                                       np.concatenate([o.z for o, _, _ in obs]))
        candidates[b] = np.concatenate([c for _, c, _ in obs])
    return fit_score_model(observations, n_commands, n_cand, candidates)


def command_log_ratios(model: ScoreModel, side: FoldSide, plan: TrialPlan, commands: list[Command],
                       q_raw: np.ndarray, q_centred: np.ndarray, catalog: Catalog
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per (command, candidate, behavior of the plan) the drawn trial's log ratio (0 where there is
    no trial), and per (command, behavior) the fit's separation and spread in log-ratio units (what
    an active policy predicts from).

    A command whose asked properties no behavior separates (every separation 0) is scored by the
    plain standardised similarity sum, scaled by ``TIE_BREAK``.

    Returns:
        ``(log_ratios, separation, spread)``: ``(commands, candidates, behaviors)``, ``(commands,
        behaviors)`` twice.
    """
    behaviors = list(plan.position)
    sims = (plan.similarities(q_raw, side.raw), plan.similarities(q_centred, side.centred))
    vocab = _vocabulary(catalog)
    keys = [asked_types(c.query, catalog, vocab) for c in commands]
    n_cmd, n_cand, n_b = sims[0].shape
    llr, sep, spread = np.zeros((n_cmd, n_cand, n_b)), np.zeros((n_cmd, n_b)), np.ones((n_cmd, n_b))
    plain = np.zeros((n_cmd, n_cand, n_b))  # the standardised raw similarity: what decides where nothing separates
    for j, b in enumerate(behaviors):
        m, sd = side.stats(b, q_raw, q_centred)
        plain[:, :, j] = np.where(plan.has[:, j], (sims[0][:, :, j] - m[:, :1]) / sd[:, :1], 0.0)
        for c in range(n_cmd):
            f = model.fit_for(b, keys[c])
            if f is None:
                continue
            v = VARIANTS.index(f.variant)
            z = (sims[v][c, :, j] - m[c, v]) / sd[c, v]
            llr[c, :, j] = np.where(plan.has[c, j], f.log_ratio(z), 0.0)
            sep[c, j], spread[c, j] = f.weight * f.separation, max(f.weight * f.spread, 1e-12)
    # a command whose asked properties no behavior separates on the calibration objects: the plain
    # standardised sum decides (a thousandth, so it is only ever a fallback)
    blind = sep.max(1) <= 0
    llr[blind] = TIE_BREAK * plain[blind]
    return llr, sep, spread


def fold_train_objects(catalog: Catalog, fold: int, all_objects: bool = False) -> list[str]:
    """The training objects of a run's ``fold`` (every object for a run trained on all)."""
    return list(catalog.names) if all_objects else list(get_fold(fold, catalog).train)


def unit_reps(run, method: str, fold: int, behaviors: list[str]) -> dict[str, ObjectReps]:
    """A run's (``mosaic.rundir.RunDir``) representations of ``fold`` for each trained behavior
    among ``behaviors``."""
    return {b: ObjectReps(o, r) for b in behaviors if run.has_unit(method, fold, b)
            for o, _t, r in [run.load_unit(method, fold, b)]}


class CalibratedRun:
    """A run's calibrated scoring, made once per (method, fold): the score model from the run's
    calibration models and the fold side of its own models.

    Args:
        run, calibration: the run and its calibration run, or a list of them (one per repeat)
            (``mosaic.rundir.RunDir``).
        encode: texts -> embeddings (the run's text encoder). command_mean: the centring mean of the
            commands. target_mean: ``(objects, behavior) -> their mean training target``.
        all_objects: the run trained one fold on every object.
    """

    def __init__(self, run, calibration, encode: Callable[[list[str]], np.ndarray], command_mean: np.ndarray,
                 target_mean: Callable[[list[str], str], np.ndarray], all_objects: bool = False) -> None:
        self.run, self.encode = run, encode
        self.calibrations = calibration if isinstance(calibration, list) else [calibration]
        self.command_mean, self.target_mean, self.all_objects = command_mean, target_mean, all_objects
        self.catalog = run.catalog()
        self.calibration_catalogs = [c.catalog() for c in self.calibrations]
        self._models: dict = {}
        self._sides: dict = {}

    def _side(self, run, catalog: Catalog, method: str, fold: int, behaviors: list[str],
              all_objects: bool) -> FoldSide:
        train = fold_train_objects(catalog, fold, all_objects)
        return fold_side(unit_reps(run, method, fold, behaviors), train, lambda b: self.target_mean(train, b))

    def side(self, method: str, fold: int, behaviors: list[str]) -> FoldSide:
        if (method, fold) not in self._sides:
            self._sides[(method, fold)] = self._side(self.run, self.catalog, method, fold, behaviors,
                                                     self.all_objects)
        return self._sides[(method, fold)]

    def model(self, method: str, fold: int, behaviors: list[str]) -> ScoreModel:
        if (method, fold) not in self._models:
            sides = [self._side(c, cat, method, fold, behaviors, False)
                     for c, cat in zip(self.calibrations, self.calibration_catalogs, strict=True)]
            self._models[(method, fold)] = fit_fold(sides, self.calibration_catalogs, fold, self.encode,
                                                    self.command_mean)
        return self._models[(method, fold)]
