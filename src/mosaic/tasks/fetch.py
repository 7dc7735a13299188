"""Zero-shot fetch object (the paper's Algorithm 2): sum of cosine similarities over behaviors."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.catalog import INTERACTIVE_BEHAVIORS, load_catalog
from mosaic.rundir import RunDir, eval_text_cache, load_run_config
from mosaic.text.commands import Command, generate_for_objects, load_commands
from mosaic.text.encoders import load_text_encoder


@dataclass
class ObjectReps:
    """One fold's unified representations of one behavior: rows with their objects."""

    objects: np.ndarray  # (n,)
    reps: np.ndarray  # (n, dim), L2-normalised

    def of(self, obj: str) -> np.ndarray:
        rows = self.reps[self.objects == obj]
        if len(rows) == 0:
            raise KeyError(f"no representation of {obj}")
        return rows


def score_candidates(
    query: np.ndarray, candidates: list[str], behaviors: dict[str, ObjectReps], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Total similarity per candidate and the per-behavior similarities ``(n_candidates, n_behaviors)``.

    For each candidate and behavior one random trial's representation is compared with the command.
    A behavior without a trial of a candidate contributes 0 for it.
    """
    q = query / max(float(np.linalg.norm(query)), 1e-12)
    sims = np.zeros((len(candidates), len(behaviors)))
    for j, reps in enumerate(behaviors.values()):
        for i, c in enumerate(candidates):
            rows = reps.reps[reps.objects == c]
            if len(rows):
                sims[i, j] = float(rows[rng.integers(len(rows))] @ q)
    return sims.sum(1), sims


def pick(totals: np.ndarray) -> int | None:
    """Index of the highest total, or None on a tie for the top (ties count as failures)."""
    best = totals.max()
    winners = np.flatnonzero(totals == best)
    return int(winners[0]) if len(winners) == 1 else None


@dataclass
class FetchOutcome:
    target: float  # fraction of commands where the target was picked
    distractors: list[float]  # per distractor position, fraction picked
    n: int


def evaluate_fold(
    commands: list[Command], query_embeddings: np.ndarray, behaviors: dict[str, ObjectReps], seed: int = 0
) -> FetchOutcome:
    """Selection rates of target and each distractor over one fold's commands."""
    rng = np.random.default_rng(seed)
    n_d = max((len(c.distractors) for c in commands), default=0)
    hits, picked = 0, np.zeros(n_d)
    for cmd, q in zip(commands, query_embeddings, strict=True):
        totals, _ = score_candidates(q, cmd.candidates, behaviors, rng)
        w = pick(totals)
        if w == 0:
            hits += 1
        elif w is not None:
            picked[w - 1] += 1
    n = max(len(commands), 1)
    return FetchOutcome(target=hits / n, distractors=(picked / n).tolist(), n=len(commands))


def fetch_row(method: str, condition: str, commands: str, outcomes: list[FetchOutcome]) -> dict:
    """Mean over folds, in percent."""
    t = np.mean([o.target for o in outcomes]) * 100
    n_d = max(len(o.distractors) for o in outcomes)
    d = [np.mean([o.distractors[i] for o in outcomes if len(o.distractors) > i]) * 100 for i in range(n_d)]
    return {"method": method, "condition": condition, "commands": commands, "target": round(float(t), 2),
            "distractors": [round(float(x), 2) for x in d],
            "folds": [round(o.target * 100, 2) for o in outcomes]}


#: the behaviors of each fetch condition: the paper's two
CONDITIONS = {"look": ["look"], "interactive": list(INTERACTIVE_BEHAVIORS)}


def check_condition(condition: str) -> list[str]:
    """The conditions ``condition`` names ("both": the paper's two)."""
    conds = list(CONDITIONS) if condition == "both" else [condition]
    for c in conds:
        if c not in CONDITIONS:
            raise ValueError(f"unknown condition {c!r}; known: {', '.join(CONDITIONS)}, both")
    return conds


def fold_reps(run: RunDir, method: str, fold: int, behaviors: list[str]) -> dict[str, ObjectReps]:
    """The fold's representations of each trained behavior among ``behaviors``."""
    return {b: ObjectReps(o, r) for b in behaviors if run.has_unit(method, fold, b)
            for o, _t, r in [run.load_unit(method, fold, b)]}


def check_dims(reps: dict[str, ObjectReps], dim: int, where: str) -> None:
    """Representations must live in the text encoder's space: a wrong dimension is named, not a matmul error."""
    for b, r in reps.items():
        if r.reps.shape[1] != dim:
            raise ValueError(f"{where} {b}: representations of dimension {r.reps.shape[1]}, but the run's text "
                             f"encoder embeds commands in {dim}; the representation file is not from this run")


def _untrained_folds(sets: dict[str, dict[int, list[Command]]], run: RunDir) -> None:
    """A command file's folds must be trained folds of the run: none trained is an error, some a note."""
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


def run_commands(run_path: str | Path, seed: int = 0, n: int = 20) -> dict[str, dict[int, list[Command]]]:
    """The run's generated L1-L5 commands over its objects, made once into ``RUN/commands``."""
    run = RunDir(run_path)
    objects = trained_objects(run) or load_catalog().names
    sets, notes = generate_for_objects(run.commands_dir, objects, seed, n)
    if notes:
        print(f"fetch commands over {len(objects)} objects: {'; '.join(notes)} (too few distinct commands)",
              file=sys.stderr, flush=True)
    return sets


def command_files(commands: str | Path) -> dict[str, dict[int, list[Command]]]:
    """A command file, or every ``*.yaml`` under a folder, by name."""
    p = Path(commands)
    if p.is_dir():
        files = sorted(list(p.rglob("*.yaml")) + list(p.rglob("*.yml")))
        if not files:
            raise FileNotFoundError(f"no command files (*.yaml) in {p}")
        return {str(f.relative_to(p)): load_commands(f) for f in files}
    if not p.exists():
        raise FileNotFoundError(f"command file {p} does not exist")
    return {p.name: load_commands(p)}


def evaluate_fetch(run_path: str | Path, commands: str | Path | None = None, condition: str = "both",
                   seed: int | None = None) -> list[dict]:
    """Target and distractor selection rates per command set and condition, mean over folds; written to
    ``RUN/results/fetch*.{json,csv}``."""
    run = RunDir(run_path)
    cfg = load_run_config(run_path)
    sets = command_files(commands) if commands else run_commands(run_path, cfg.fetch_seed, cfg.commands_per_fold)
    conds = check_condition(condition)
    if commands:
        _untrained_folds(sets, run)
    queries = sorted({c.query for s in sets.values() for cmds in s.values() for c in cmds})
    encoder = load_text_encoder(cfg.train.text_encoder, cache_dir=eval_text_cache(cfg))
    emb = dict(zip(queries, encoder.encode(queries), strict=True)) if queries else {}
    seed = cfg.fetch_seed if seed is None else seed
    rows = []
    for method in run.methods():
        units = run.trained_units(method)
        for cond in conds:
            for name, by_fold in sets.items():
                outcomes = []
                for k, cmds in sorted(by_fold.items()):
                    if k not in units or not cmds:
                        continue
                    reps = fold_reps(run, method, k, [b for b in CONDITIONS[cond] if b in units[k]])
                    if not reps:
                        continue
                    q = np.stack([emb[c.query] for c in cmds])
                    check_dims(reps, q.shape[1], f"{run.root} {method} fold {k}")
                    outcomes.append(evaluate_fold(cmds, q, reps, seed=seed + k))
                if outcomes:
                    rows.append(fetch_row(method, cond, name, outcomes))
    run.write_rows("fetch" if not commands else "fetch_" + Path(commands).stem, rows)
    return rows
