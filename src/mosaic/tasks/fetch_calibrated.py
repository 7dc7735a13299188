"""Fetch scored by the calibrated score model (``--scorer calibrated``), with every interaction
(``--policy all``) or the active policy (``--policy active``): one level's outcomes over folds x
command seeds, drawn as Algorithm 2 draws (the same trial per command, behavior and candidate). """

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mosaic.rundir import RunDir
from mosaic.tasks.active import POLICIES, StopRule, score_fold
from mosaic.tasks.calibration import CalibratedRun, encode_commands
from mosaic.tasks.scoring import calibration_dir, calibration_dirs
from mosaic.tasks.trials import FetchOutcome, draw_trials
from mosaic.text.commands import Command

#: the method of the text-target reference: every representation replaced by its object's mean
#: training target (a reference, not an upper bound: learned models beat it on some levels)
TEXT_REFERENCE = "text-reference"
#: the name older runs saved it under
OLD_TEXT_REFERENCE = "ceiling"
SCORERS = ("sum", "calibrated")


@dataclass(frozen=True)
class Scoring:
    """How fetch scores: ``scorer`` (``SCORERS``), ``policy`` (``POLICIES``) and the active
    stopping rule (``StopRule``)."""

    scorer: str = "sum"
    policy: str = "all"
    rule: StopRule = StopRule()

    @classmethod
    def of(cls, cfg, scorer: str | None = None, policy: str | None = None, budget: int | None = None,
           confidence: float | None = None, min_gain: float | None = None,
           budget_share: float | None = None) -> Scoring:
        """The run config's fetch settings with the arguments given on top; an active policy
        implies the calibrated scorer. A budget of 0 is no count.

        Raises:
            ValueError: an unknown scorer or policy, the active policy with the sum scorer named,
                or a stopping rule out of range.
        """
        policy = policy or getattr(cfg, "policy", "all")
        scorer = scorer or ("calibrated" if policy == "active" else getattr(cfg, "fetch_scorer", "sum"))
        if scorer not in SCORERS:
            raise ValueError(f"unknown scorer {scorer!r}; known: {', '.join(SCORERS)}")
        if policy not in POLICIES:
            raise ValueError(f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
        if policy == "active" and scorer == "sum":
            raise ValueError("the active policy chooses by the calibrated likelihoods: use --scorer calibrated")
        default = StopRule()

        def given(value, name):
            return getattr(cfg, name, getattr(default, name)) if value is None else value

        budget = given(budget, "budget")
        if budget is not None and budget < 0:
            raise ValueError(f"budget must be at least 0 (no count), got {budget}")
        rule = StopRule(budget or None, float(given(budget_share, "budget_share")),
                        float(given(confidence, "confidence")), float(given(min_gain, "min_gain")))
        return cls(scorer, policy, rule)

    def row_fields(self, outcomes: list[FetchOutcome]) -> dict:
        """The result row's scorer, policy and mean interactions (``mosaic.records.FetchRow``)."""
        used = [o.interactions for o in outcomes if o.interactions is not None]
        active = self.policy == "active"
        r = self.rule
        return {"scorer": self.scorer, "policy": self.policy,
                "interactions": round(float(np.mean(used)), 2) if used else None,
                "budget": r.budget if active else None, "confidence": r.confidence if active else None,
                **({"min_gain": r.min_gain, "budget_share": round(r.budget_share, 6)} if active else {})}

    def calibrated_run(self, run: RunDir, cfg, encoder, targets) -> CalibratedRun:
        """The run's ``CalibratedRun`` (its calibration models must be trained)."""
        calib = RunDir(calibration_dir(run.root))
        repeats = [RunDir(d) for d in calibration_dirs(run.root)]
        if not repeats or not calib.methods():
            raise FileNotFoundError(f"{run.root} has no calibration models ({calib.root}); train them with "
                                    f"mosaic.train_calibration({str(run.root)!r}), or mosaic evaluate fetch --scorer "
                                    "calibrated (trains them once)")
        objects = targets.objects.tolist()

        def target_mean(train: list[str], behavior: str) -> np.ndarray:
            return targets.reps[behavior][np.isin(objects, list(train))].mean(0)

        return CalibratedRun(run, repeats, encoder.encode, targets.command_mean, target_mean, cfg.all_objects)


def score_level_calibrated(per_seed: dict[int, dict[int, list[Command]]], trained: dict, method: str,
                           calibrated: CalibratedRun, behaviors: list[str], emb: dict[str, np.ndarray],
                           how: Scoring) -> tuple[list[FetchOutcome], list[int], tuple[str, ...]]:
    """``mosaic.tasks.fetch._score_level`` with the calibrated scorer: the outcomes over folds x
    command seeds (with their mean interactions), each outcome's fold and the behaviors used."""
    outcomes, folds, used = [], [], set()
    for s, by_fold in per_seed.items():
        for k, cmds in sorted(by_fold.items()):
            if k not in trained or not cmds:
                continue
            model = calibrated.model(method, k, trained[k])
            side = calibrated.side(method, k, trained[k])
            reps = {b: r for b, r in side.raw.items() if b in behaviors}
            if not reps:
                continue
            outcomes.append(calibrated_outcome(cmds, emb, calibrated, model, side, reps, s + k, how))
            folds.append(k)
            used |= set(reps)
    return outcomes, folds, tuple(b for b in behaviors if b in used)


def calibrated_outcome(cmds: list[Command], emb: dict[str, np.ndarray], calibrated: CalibratedRun, model, side,
                       reps: dict, seed: int, how: Scoring, curves: tuple[str, ...] = ()):
    """One fold's ``FetchOutcome`` (and, with ``curves``, its ``FoldScores``) under the calibrated
    scorer, the trials drawn by ``seed`` as Algorithm 2 draws them."""
    from mosaic.tasks.calibration import command_log_ratios

    plan = draw_trials(cmds, reps, np.random.default_rng(seed))
    q_raw, q_centred = encode_commands(lambda qs: np.stack([emb[q] for q in qs]), cmds, calibrated.command_mean)
    llr, sep, spread = command_log_ratios(model, side, plan, cmds, q_raw, q_centred, calibrated.catalog)
    res = score_fold(llr, plan.has, plan.lengths, sep, spread, model.temperature(list(reps)), how.policy,
                     how.rule, curves, seed)
    n, n_d = len(cmds), max(len(c.distractors) for c in cmds)
    picked = [float((res.won == d + 1).sum()) / n for d in range(n_d)]
    out = FetchOutcome(float((res.won == 0).sum()) / n, picked, n, float(res.interactions.mean()))
    return (out, res) if curves else out
