"""Trials scored against commands: one fold's representations per behavior (``ObjectReps``), the
trial drawn per (command, behavior, candidate), and the cosine similarities of Algorithm 2."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mosaic.text.commands import Command
from mosaic.text.encoders import normalise


@dataclass
class ObjectReps:
    """One fold's unified representations of one behavior: rows with their objects."""

    objects: np.ndarray  # (n,)
    reps: np.ndarray  # (n, dim), L2-normalised
    _index: dict | None = field(default=None, init=False, repr=False, compare=False)
    _dense: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def index(self) -> dict[str, np.ndarray]:
        """Object -> its rows, built once."""
        if self._index is None:
            idx: dict[str, list[int]] = {}
            for i, o in enumerate(np.asarray(self.objects).tolist()):
                idx.setdefault(o, []).append(i)
            self._index = {o: np.asarray(v) for o, v in idx.items()}
        return self._index

    def rows(self, obj: str) -> np.ndarray:
        """The representations of ``obj`` (none: an empty array)."""
        ii = self.index().get(obj)
        return self.reps[ii] if ii is not None else self.reps[:0]

    def dense(self) -> tuple[dict[str, int], np.ndarray, np.ndarray]:
        """``(object -> index, (n_objects, max_trials, dim) representations padded with zeros,
        trials per object)``, built once: what scoring many commands at once gathers from."""
        if self._dense is None:
            index = self.index()
            names = list(index)
            counts = np.array([len(index[o]) for o in names], dtype=np.int64)
            padded = np.zeros((len(names), int(counts.max(initial=1)), self.reps.shape[1]), self.reps.dtype)
            for i, o in enumerate(names):
                padded[i, :counts[i]] = self.reps[index[o]]
            self._dense = ({o: i for i, o in enumerate(names)}, padded, counts)
        return self._dense

    def of(self, obj: str) -> np.ndarray:
        rows = self.rows(obj)
        if len(rows) == 0:
            raise KeyError(f"no representation of {obj}")
        return rows


def centre(x: np.ndarray, mean: np.ndarray | None) -> np.ndarray:
    """``x`` without the direction ``mean``, renormalised (``None``: ``x`` as it is)."""
    return x if mean is None else normalise(x - mean)


def score_candidates(
    query: np.ndarray, candidates: list[str], behaviors: dict[str, ObjectReps], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Total similarity per candidate and the per-behavior similarities ``(n_candidates,
    n_behaviors)``.

    For each candidate and behavior one random trial's representation is compared with the command.
    A behavior without a trial of a candidate contributes 0 for it.
    """
    q = query / max(float(np.linalg.norm(query)), 1e-12)
    sims = np.zeros((len(candidates), len(behaviors)))
    for j, reps in enumerate(behaviors.values()):
        for i, c in enumerate(candidates):
            rows = reps.rows(c)
            if len(rows):
                sims[i, j] = float(rows[rng.integers(len(rows))] @ q)
    return sims.sum(1), sims


def score_commands(queries: np.ndarray, commands: list[Command], behaviors: dict[str, ObjectReps],
                   rng: np.random.Generator, chosen: list[list[str]] | None = None) -> list[np.ndarray]:
    """``score_candidates``' totals for every command in turn, computed at once: the trials are
    drawn in the same order (command, behavior, candidate) from ``rng``, so the draws are the same
    as calling it per command. ``chosen``: per command, the behaviors (keys of ``behaviors``, as
    many for each) it is scored with, in that order (default: all of them)."""
    if not commands:
        return []
    totals, lengths = _score_matrix(queries, commands, behaviors, rng, chosen)
    return [totals[c, :n] for c, n in enumerate(lengths)]


def _score_matrix(queries: np.ndarray, commands: list[Command], behaviors: dict[str, ObjectReps],
                  rng: np.random.Generator, chosen: list[list[str]] | None) -> tuple[np.ndarray, list[int]]:
    """``score_commands``' totals as one ``(commands, most candidates)`` matrix, -inf past each
    command's own candidates, and how many each has."""
    plan = draw_trials(commands, behaviors, rng, chosen)
    sims = plan.similarities(queries, behaviors)
    lengths = plan.lengths
    totals = sims.sum(2)  # each candidate's total over its behaviors, in their order (as summed one by one)
    totals[np.arange(sims.shape[1])[None, :] >= np.array(lengths)[:, None]] = -np.inf
    return totals, lengths


@dataclass
class TrialPlan:
    """The trial drawn per (command, behavior position, candidate) (Algorithm 2's draws).

    Attributes:
        position: behavior -> its index in the plan. which: ``(commands, behaviors)`` each command's
        behaviors' indices. idx: ``(commands, behaviors, candidates)`` the candidate's object index
        in the behavior's ``ObjectReps.dense`` (-1: no such candidate or no trial). draws: the trial
        drawn. has: whether there is one. lengths: each command's number of candidates.
    """

    position: dict[str, int]
    which: np.ndarray
    idx: np.ndarray
    draws: np.ndarray
    has: np.ndarray
    lengths: list[int]

    def similarities(self, queries: np.ndarray, behaviors: dict[str, ObjectReps]) -> np.ndarray:
        """``(commands, candidates, behaviors)`` cosine of each drawn trial with its command (0: none);
        ``behaviors`` holds the same objects and trials as those drawn from (e.g. centred)."""
        n_cmd, n_b, n_cand = self.idx.shape
        q = np.asarray(queries, np.float64)
        q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        dense = [behaviors[b].dense() for b in self.position]
        sims = np.zeros((n_cmd, n_cand, n_b))
        for w, (_, padded, _) in enumerate(dense):
            cs, js = np.nonzero(self.which == w)  # the (command, position) pairs scored with this behavior
            picked = padded[np.maximum(self.idx[cs, js], 0), self.draws[cs, js]]  # (pairs, n_cand, dim)
            sims[cs, :, js] = np.where(self.has[cs, js], np.einsum("pnd,pd->pn", picked.astype(np.float64), q[cs]),
                                       0.0)
        return sims


def draw_trials(commands: list[Command], behaviors: dict[str, ObjectReps], rng: np.random.Generator,
                chosen: list[list[str]] | None = None) -> TrialPlan:
    """One trial per (command, behavior, candidate), drawn from ``rng`` in C order (command,
    behavior, candidate); ``chosen`` as in ``score_commands``."""
    chosen = chosen if chosen is not None else [list(behaviors)] * len(commands)
    n_beh = {len(c) for c in chosen}
    if len(chosen) != len(commands) or len(n_beh) != 1:
        raise ValueError("chosen must give every command the same number of behaviors")
    candidates = [c.candidates for c in commands]
    n_cmd, n_b, n_cand = len(commands), n_beh.pop(), max(len(c) for c in candidates)
    position = {b: i for i, b in enumerate(dict.fromkeys(b for c in chosen for b in c))}
    dense = [behaviors[b].dense() for b in position]
    which = np.array([[position[b] for b in c] for c in chosen], dtype=np.int64).reshape(n_cmd, n_b)
    idx = np.full((n_cmd, n_b, n_cand), -1, dtype=np.int64)  # -1: no such candidate, or no trial of it
    for c, names in enumerate(candidates):
        for j, w in enumerate(which[c]):
            idx[c, j, :len(names)] = [dense[w][0].get(o, -1) for o in names]
    # trials per (command, behavior, candidate), looked up in every behavior's counts laid end to
    # end
    offsets = np.cumsum([0] + [len(n) for _, _, n in dense])[:-1]
    all_counts = np.concatenate([n for _, _, n in dense])
    counts = np.where(idx >= 0, all_counts[np.maximum(offsets[which][:, :, None] + idx, 0)], 0)
    draws = np.zeros(idx.shape, dtype=np.int64)
    has = counts > 0
    if has.any():
        draws[has] = rng.integers(0, counts[has])  # C order: command, behavior, candidate
    return TrialPlan(position, which, idx, draws, has, [len(names) for names in candidates])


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
    interactions: float | None = None  # mean interactions performed per command (calibrated scorer)
