"""Zero-shot fetch object (the paper's Algorithm 2): sum of cosine similarities over behaviors.

Besides the learned methods, ``evaluate_fetch`` can score the *text reference* (method
``text-reference``, called ``ceiling`` by older runs: every representation replaced by the normalised
mean embedding of its object's training targets, per behavior: what a model that fits its targets
exactly outputs; a reference, not an upper bound: learned models beat it on some levels), both
command wordings (``original``
and ``paraphrase``), over several generated command sets (``RunConfig.command_seeds``), optionally
*centred* (``RunConfig.fetch_centre``: the fold's mean training target is removed from the
representations and the mean of ``generic_commands()`` from the commands; no test object and no test
command enters a mean), with Algorithm 2's sum or the calibrated scorer (``RunConfig.fetch_scorer``,
``mosaic.tasks.fetch_calibrated``; it fits its own centring per behavior and property type) and
every or the active policy's interactions. Commands are never used for training. """

from __future__ import annotations

import dataclasses
import sys
from functools import partial
from pathlib import Path

import numpy as np

from mosaic.catalog import Catalog, get_fold
from mosaic.catalog.objects import CONDITION_NAMES
from mosaic.config import RunConfig
from mosaic.records import FetchRow
from mosaic.rundir import RunDir, eval_text_cache, evaluating
from mosaic.tasks.fetch_calibrated import TEXT_REFERENCE, Scoring, score_level_calibrated
from mosaic.tasks.trials import (  # noqa: F401  (re-exported: the fetch API)
    FetchOutcome,
    ObjectReps,
    _score_matrix,
    centre,
    pick,
    score_candidates,
    score_commands,
)
from mosaic.text.commands import (
    WORDINGS,
    Command,
    generate_for_objects,
    generic_commands,
    load_commands,
    reword,
)
from mosaic.text.encoders import CachedTextEncoder, normalise, run_text_encoder
from mosaic.training.text_targets import description_bank


def ceiling_reps(bank: np.ndarray) -> np.ndarray:
    """Perfect-perception representations: a ``(n_objects, n_texts, dim)`` target bank ->
    ``(n_objects, dim)``, each object's normalised mean target."""
    return normalise(np.asarray(bank).mean(axis=1))


def evaluate_fold(
    commands: list[Command], query_embeddings: np.ndarray, behaviors: dict[str, ObjectReps], seed: int = 0
) -> FetchOutcome:
    """Selection rates of target and each distractor over one fold's commands."""
    if not commands:
        return FetchOutcome(target=0.0, distractors=[], n=0)
    n, n_d = len(commands), max(len(c.distractors) for c in commands)
    totals, _ = _score_matrix(query_embeddings, commands, behaviors, np.random.default_rng(seed), None)
    # pick() for every command at once: the highest total wins, a tie for the top picks none
    top = totals == totals.max(1, keepdims=True)
    won = np.where(top.sum(1) == 1, top.argmax(1), -1)
    picked = np.array([(won == d + 1).sum() for d in range(n_d)], dtype=float)
    return FetchOutcome(target=float((won == 0).sum()) / n, distractors=(picked / n).tolist(), n=n)


def interval95(values: list[float]) -> float | None:
    """Half-width of the 95% t-interval of the mean over ``values`` (None for fewer than two)."""
    from scipy.special import (
        stdtrit,  # t.ppf's own function, without importing scipy.stats (about 0.6 s more)
    )

    v = np.asarray(values, float)
    if len(v) < 2:
        return None
    return float(stdtrit(len(v) - 1, 0.975) * v.std(ddof=1) / np.sqrt(len(v)))


def fetch_row(method: str, condition: str, level: str, outcomes: list[FetchOutcome], folds: list[int] | None = None,
              *, wording: str = "original", centred: bool = False, behaviors: tuple[str, ...] = (),
              scoring=None) -> FetchRow:
    """Mean over every (fold, command seed) outcome, in percent. ``folds`` (the fold of each
    outcome; default: one outcome per fold) groups them: the row's ``folds`` is the mean per fold,
    ``samples`` every outcome, and ``interval95`` the half-width of the 95% t-interval over the
    samples."""
    folds = list(range(len(outcomes))) if folds is None else folds
    samples = [o.target * 100 for o in outcomes]
    n_d = max(len(o.distractors) for o in outcomes)
    d = [np.mean([o.distractors[i] for o in outcomes if len(o.distractors) > i]) * 100 for i in range(n_d)]
    per_fold = {k: [x for f, x in zip(folds, samples, strict=True) if f == k] for k in dict.fromkeys(folds)}
    ci = interval95(samples)
    return FetchRow(method=method, condition=condition, level=level, wording=wording,
                    target=round(float(np.mean(samples)), 2), interval95=None if ci is None else round(ci, 2),
                    distractors=tuple(round(float(x), 2) for x in d),
                    folds=tuple(round(float(np.mean(v)), 2) for v in per_fold.values()),
                    samples=tuple(round(x, 2) for x in samples), centred=centred, behaviors=tuple(behaviors),
                    **({} if scoring is None else scoring.row_fields(outcomes)))


#: the conditions the paper reports ("both")
PAPER_CONDITIONS = ("look", "interactive")


def conditions_of(catalog: Catalog) -> dict[str, list[str]]:
    """The behaviors of each condition (:data:`CONDITION_NAMES`) for a dataset: ``look`` (those that
    do not touch the object), ``interactive`` (the catalog's interactive behaviors), ``all``."""
    inter = catalog.interactive_behaviors
    return dict(zip(CONDITION_NAMES, ([b for b in catalog.behavior_names if b not in inter], inter,
                                      catalog.behavior_names), strict=True))


def check_condition(condition: str | None, catalog: Catalog) -> list[str]:
    """The conditions ``condition`` names (None: every one the dataset has behaviors for; "both":
    the paper's two; a behavior of the dataset: that behavior alone); a condition of no behavior of
    the dataset is an error naming the dataset's."""
    have = {c: bs for c, bs in conditions_of(catalog).items() if bs}
    if condition is None:
        return list(have)
    conds = list(PAPER_CONDITIONS) if condition == "both" else [condition]
    if condition not in CONDITION_NAMES and condition in catalog.behavior_names:
        return conds  # one behavior alone (the Python API's; rows name it as their condition)
    for c in conds:
        if c not in CONDITION_NAMES:
            raise ValueError(f"unknown condition {c!r}; known: {', '.join(CONDITION_NAMES)}, both")
        if c not in have:
            raise ValueError(f"condition {c!r} holds no behavior of the {catalog.name} dataset (its conditions: "
                             f"{', '.join(f'{k} ({len(v)} behaviors)' for k, v in have.items())})")
    return conds


def fold_reps(run: RunDir, method: str, fold: int, behaviors: list[str]) -> dict[str, ObjectReps]:
    """The fold's representations of each trained behavior among ``behaviors``."""
    return {b: ObjectReps(o, r) for b in behaviors if run.has_unit(method, fold, b)
            for o, _t, r in [run.load_unit(method, fold, b)]}


def check_dims(reps: dict[str, ObjectReps], dim: int, where: str) -> None:
    """Representations must live in the text encoder's space: a wrong dimension is named, not a
    matmul error."""
    for b, r in reps.items():
        if r.reps.shape[1] != dim:
            raise ValueError(f"{where} {b}: representations of dimension {r.reps.shape[1]}, but the run's text "
                             f"encoder embeds commands in {dim}; the representation file is not from this run")


def _untrained_folds(sets: dict[str, dict[int, list[Command]]], run: RunDir) -> None:
    """A command file's folds must be trained folds of the run: none trained is an error, some a
    note."""
    trained = {k for m in run.methods() for k in run.trained_units(m)}
    for name, by_fold in sets.items():
        missing = sorted(set(by_fold) - trained)
        if missing and len(missing) == len(by_fold):
            raise ValueError(f"{name}: commands for folds {missing}, but {run.root} trained folds {sorted(trained)}")
        if missing:
            print(f"{name}: folds {missing} not trained in {run.root}; skipped", file=sys.stderr, flush=True)


def trained_objects(run: RunDir) -> list[str]:
    """Objects that have representations in the run (all CY101 objects for the features layout)."""
    for method in run.methods():
        for k, behaviors in sorted(run.trained_units(method).items()):
            return sorted(set(run.load_unit(method, k, behaviors[0])[0].tolist()))
    return []


def run_commands(run_path: str | Path, seed: int = 0, n: int = 20,
                 folder: str | Path | None = None) -> dict[str, dict[int, list[Command]]]:
    """The run's generated L1-L5 commands over its objects, made once into ``folder`` (default
    ``RUN/commands``)."""
    run = RunDir(run_path)
    catalog = run.catalog()
    objects = trained_objects(run) or catalog.names
    sets, notes = generate_for_objects(Path(folder) if folder else run.commands_dir, objects, seed, n,
                                       catalog=catalog)
    if notes:
        print(f"fetch commands over {len(objects)} objects, too few distinct commands: {'; '.join(notes)}",
              file=sys.stderr, flush=True)
    return sets


def command_files(commands: str | Path, catalog: Catalog) -> dict[str, dict[int, list[Command]]]:
    """A command file, or every ``*.yaml`` under a folder, by name."""
    p = Path(commands)
    if p.is_dir():
        files = sorted(list(p.rglob("*.yaml")) + list(p.rglob("*.yml")))
        if not files:
            raise FileNotFoundError(f"no command files (*.yaml) in {p}")
        return {str(f.relative_to(p)): load_commands(f, catalog) for f in files}
    if not p.exists():
        raise FileNotFoundError(f"command file {p} does not exist")
    return {p.name: load_commands(p, catalog)}


class TargetSide:
    """The run's training targets: the ceiling representations and the centring means (never test
    objects')."""

    def __init__(self, cfg: RunConfig, encoder: CachedTextEncoder, objects: list[str], behaviors: list[str],
                 catalog: Catalog) -> None:
        self.catalog = catalog
        self.objects = np.asarray(objects)
        bank = description_bank(encoder, objects, behaviors, cfg.train.n_descriptions, cfg.train.seed,
                                catalog=catalog, recipe=cfg.train.descriptions_recipe)
        self.reps = {b: ceiling_reps(bank[b]) for b in behaviors}
        self.command_mean = normalise(encoder.encode(generic_commands())).mean(0)
        self.all_objects = cfg.all_objects  # one fold trained on every object (deployment)

    def ceiling(self, behaviors: list[str]) -> dict[str, ObjectReps]:
        return {b: ObjectReps(self.objects, self.reps[b]) for b in behaviors if b in self.reps}

    def train_mean(self, fold: int, behavior: str) -> np.ndarray:
        """Mean training target of the fold's *training* objects."""
        train = set(self.catalog.names if self.all_objects else get_fold(fold, self.catalog).train)
        return self.reps[behavior][[o in train for o in self.objects.tolist()]].mean(0)

    def centred(self, fold: int, reps: dict[str, ObjectReps]) -> dict[str, ObjectReps]:
        """``reps`` without each behavior's mean training target of ``fold``, renormalised."""
        return {b: ObjectReps(r.objects, centre(r.reps, self.train_mean(fold, b))) for b, r in reps.items()}


def generated_commands(run_path: str | Path, cfg: RunConfig, seeds: list[int]) -> dict[int, dict]:
    """``{seed: command sets}``: the first seed's in ``RUN/commands``, the others' in
    ``RUN/commands/seed_<s>``."""
    run = RunDir(run_path)
    return {s: run_commands(run_path, s, cfg.commands_per_fold,
                            None if i == 0 else run.commands_dir / f"seed_{s}") for i, s in enumerate(seeds)}


def evaluate_fetch(run_path: str | Path, commands: str | Path | None = None, condition: str | None = None,
                   seed: int | None = None, ceiling: bool = False, centre_scores: bool | None = None,
                   command_seeds: int | None = None, partial: bool = False, *, scorer: str | None = None,
                   policy: str | None = None, budget: int | None = None,
                   confidence: float | None = None, min_gain: float | None = None,
                   budget_share: float | None = None) -> list[dict]:
    """Target and distractor selection rates per wording, method, condition and level (command set),
    mean over folds x command seeds; written to ``RUN/results/fetch*.{json,csv}``. The run is locked
    meanwhile.

    Args:
        run_path: a trained run. commands: a command file or folder of them (default: the run's
        generated L1-L5 commands over its
            objects, ``command_seeds`` sets seeded ``seed``, ``seed + 1``, ...; a given file is the
            same for every seed, the seed then only draws the trials).
        condition: one of the dataset's conditions, "both", or one of its behaviors (that
            behavior alone) (default: every condition); the saved rows of the others are kept.
        seed: the first command seed (default: the run's ``fetch_seed``). ceiling: add method
        ``text-reference`` (each representation replaced by its object's mean training target; a
        reference, not an upper bound).
        centre_scores: score centred (default: the run's ``fetch_centre``). command_seeds: how many
        generated command sets (default: the run's). partial: evaluate a run whose planned units are
        not all trained (its rows say ``"partial": true``);
            else such a run is refused (``mosaic.rundir.evaluating``).
        scorer, policy, budget, confidence, min_gain, budget_share: ``sum`` or ``calibrated``;
            ``all`` or ``active`` (the calibrated scorer's interactions by expected information gain
            until ``confidence``, ``budget`` interactions or ``budget_share`` of every one, or no
            interaction is expected to raise the top posterior by ``min_gain``,
            ``mosaic.tasks.active.StopRule``); default: the run's. The calibrated scorer needs the run's
            calibration models (``mosaic.pipeline.train_calibration``).

    Returns:
        The rows (``mosaic.records.FetchRow.to_json``), as saved.
    """
    with evaluating(run_path, partial) as (run, cfg):
        how = Scoring.of(cfg, scorer, policy, budget, confidence, min_gain, budget_share)
        rows = _evaluate_fetch(run, cfg, commands, condition, seed, ceiling, centre_scores, command_seeds, how)
        if partial:
            rows = [{**r, "partial": True} for r in rows]
        name = "fetch" if not commands else "fetch_" + Path(commands).stem
        run.write_rows(name, rows if condition is None else _kept_rows(run.read_rows(name), rows))
        return rows


def _evaluate_fetch(run: RunDir, cfg: RunConfig, commands: str | Path | None, condition: str | None,
                    seed: int | None, ceiling: bool, centre_scores: bool | None,
                    command_seeds: int | None, how: Scoring | None = None) -> list[dict]:
    run_path = run.root
    catalog = run.catalog()
    conditions = {**{b: [b] for b in catalog.behavior_names}, **conditions_of(catalog)}
    seed = cfg.fetch_seed if seed is None else seed
    n_seeds = cfg.command_seeds if command_seeds is None else command_seeds
    dataclasses.replace(cfg, command_seeds=n_seeds).validate()  # 0 or -5 refused naming it (was used as 1)
    seeds = [seed + i for i in range(n_seeds)]
    centred = cfg.fetch_centre if centre_scores is None else centre_scores
    sets_by_seed = ({s: command_files(commands, catalog) for s in seeds} if commands
                    else generated_commands(run_path, cfg, seeds))
    conds = check_condition(condition, catalog)
    if commands:
        _untrained_folds(sets_by_seed[seeds[0]], run)
    encoder = run_text_encoder(cfg, eval_text_cache(cfg))
    worded = {(w, s): {name: reword(by_fold, w, s) for name, by_fold in sets_by_seed[s].items()}
              for w in WORDINGS for s in seeds}
    queries = sorted({c.query for sets in worded.values() for by_fold in sets.values() for cmds in by_fold.values()
                      for c in cmds})
    emb = dict(zip(queries, encoder.encode(queries), strict=True)) if queries else {}
    units = {m: run.trained_units(m) for m in run.methods()}
    targets = None
    how = how or Scoring()
    if ceiling or centred or how.scorer == "calibrated":
        objects = trained_objects(run) or catalog.names
        behaviors = sorted({b for u in units.values() for bs in u.values() for b in bs} | set(cfg.behaviors))
        targets = TargetSide(cfg, encoder, objects, behaviors, catalog)
    if ceiling:
        units[TEXT_REFERENCE] = {k: [b for b in cfg.behaviors if b in targets.reps] for k in cfg.folds}
    cache: dict[tuple[str, int], dict[str, ObjectReps]] = {}

    def reps_of(method: str, k: int) -> dict[str, ObjectReps]:
        if (method, k) not in cache:
            reps = (targets.ceiling(units[method][k]) if method == TEXT_REFERENCE
                    else fold_reps(run, method, k, units[method][k]))
            check_dims(reps, encoder.dim, f"{run.root} {method} fold {k}")
            if centred:
                reps = targets.centred(k, reps)
            cache[(method, k)] = reps
        return cache[(method, k)]

    names = list(dict.fromkeys(n for sets in sets_by_seed.values() for n in sets))
    calibrated = how.calibrated_run(run, cfg, encoder, targets) if how.scorer == "calibrated" else None
    rows = []
    for wording in WORDINGS:
        for method, method_units in units.items():
            for cond in conds:
                for name in names:
                    per_seed = {s: worded[(wording, s)].get(name, {}) for s in seeds}
                    if calibrated is not None and method != TEXT_REFERENCE:
                        scored = score_level_calibrated(per_seed, method_units, method, calibrated, conditions[cond],
                                                        emb, how)
                    else:
                        scored = _score_level(per_seed, method_units, partial(reps_of, method), conditions[cond],
                                              emb, targets.command_mean if centred else None)
                    if scored[0]:  # "centred": how it was scored, for whoever reads the results later
                        cal = calibrated is not None and method != TEXT_REFERENCE
                        rows.append(fetch_row(method, cond, name, *scored[:2], wording=wording,
                                              centred=centred and not cal, behaviors=scored[2],
                                              scoring=how if cal else None).to_json())
    return rows


def _score_level(per_seed: dict[int, dict[int, list[Command]]], trained: dict, reps_of, behaviors: list[str],
                 emb: dict[str, np.ndarray], command_mean: np.ndarray | None
                 ) -> tuple[list[FetchOutcome], list[int], tuple[str, ...]]:
    """One level's outcomes over its folds x command seeds with ``behaviors`` (those of a
    condition), each outcome's fold, and the behaviors that scored it (every trained one of the
    condition)."""
    outcomes, folds, used = [], [], set()
    for s, by_fold in per_seed.items():
        for k, cmds in sorted(by_fold.items()):
            if k not in trained or not cmds:
                continue
            reps = {b: r for b, r in reps_of(k).items() if b in behaviors}
            if not reps:
                continue
            q = centre(np.stack([emb[c.query] for c in cmds]), command_mean)
            outcomes.append(evaluate_fold(cmds, q, reps, seed=s + k))
            folds.append(k)
            used |= set(reps)
    return outcomes, folds, tuple(b for b in behaviors if b in used)


def _kept_rows(saved: list[dict], new: list[dict]) -> list[dict]:
    """``saved`` with the rows of the conditions ``new`` scored replaced by ``new``'s, in place (new
    ones last): evaluating one condition keeps the others' results and the rows' order."""
    def key(r: dict) -> tuple:
        return r["wording"], r["method"], r["condition"], r["level"], r.get("scorer"), r.get("policy")

    scored, fresh = {r["condition"] for r in new}, {key(r): r for r in new}
    out = [fresh.pop(key(r), None) if r["condition"] in scored else r for r in saved]
    return [r for r in out if r is not None] + list(fresh.values())


