"""The records that cross stage boundaries: what a trained unit records, and the result rows of the
tasks.

Each is a frozen dataclass with ``to_json`` (the plain JSON a run folder holds) and, where a run
folder is read back, ``from_json`` (a missing or mistyped field is a ValueError naming the file and
the field). """

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mosaic.data.transforms import Standardizer


@dataclass(frozen=True)
class UnitInfo:
    """What a trained (method, fold, behavior) unit records beside its weights, in
    ``RUN/methods/<method>/fold<k>/<behavior>.json``.

    Attributes:
        modalities: the model's modalities, in its token order. input_shapes: per modality, the
        shape of one trial's model input (after the input transforms). input_transforms: per
        modality, the input transform applied before standardisation. standardisation: per modality,
        the training rows' statistics. training_objects: the objects the model was fitted on (the
        fold's training objects less ``holdout``). holdout: training objects held out for early
        stopping. history: one entry per epoch (``epoch``, ``train_loss``, ``temperature``,
        ``val_loss`` with a holdout). best_epoch: the epoch whose model was kept (None: the last,
        without early stopping). temperature: the learned temperature of that model.
    """

    modalities: tuple[str, ...]
    input_shapes: dict[str, tuple[int, ...]]
    input_transforms: dict[str, str]
    standardisation: dict[str, Standardizer]
    training_objects: tuple[str, ...]
    holdout: tuple[str, ...]
    history: tuple[dict, ...]
    best_epoch: int | None
    temperature: float

    def to_json(self) -> dict:
        return {"history": list(self.history), "best_epoch": self.best_epoch, "holdout": list(self.holdout),
                "input_transforms": dict(self.input_transforms), "temperature": self.temperature,
                "modalities": list(self.modalities),
                "input_shapes": {m: list(s) for m, s in self.input_shapes.items()},
                "training_objects": list(self.training_objects),
                "standardisation": {m: s.to_json() for m, s in self.standardisation.items()}}

    @classmethod
    def from_json(cls, doc: Any, where: str | Path) -> UnitInfo:
        """The record ``to_json`` wrote; ``where`` (the file) names it in errors."""
        try:
            return cls(modalities=tuple(doc["modalities"]),
                       input_shapes={m: tuple(int(n) for n in s) for m, s in doc["input_shapes"].items()},
                       input_transforms=dict(doc["input_transforms"]),
                       standardisation={m: Standardizer.from_json(s) for m, s in doc["standardisation"].items()},
                       training_objects=tuple(doc["training_objects"]), holdout=tuple(doc["holdout"]),
                       history=tuple(doc["history"]),
                       best_epoch=None if doc["best_epoch"] is None else int(doc["best_epoch"]),
                       temperature=float(doc["temperature"]))
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise ValueError(f"{where}: not a trained unit's record ({type(e).__name__}: {e}); delete the unit's "
                             "files and run mosaic train again to retrain it") from e


@dataclass(frozen=True)
class CategoryRow:
    """One category-recognition result: a method's probe on one behavior (or ``all`` of the
    interactive behaviors combined), in percent over the folds.

    Attributes:
        combines: for ``all``, the behaviors it combines; ``combine`` the rule that weighed them and
            ``combine_power`` its power (None for one behavior).
    """

    method: str
    behavior: str
    probe: str
    mean: float
    std: float
    folds: tuple[float, ...]
    features: str
    combine: str | None = None
    combine_power: float | None = None
    combines: tuple[str, ...] = ()

    def to_json(self) -> dict:
        out = {"method": self.method, "behavior": self.behavior, "probe": self.probe, "mean": self.mean,
               "std": self.std, "folds": list(self.folds), "features": self.features}
        if self.behavior == "all":
            out.update({"combine": self.combine, "combine_power": self.combine_power,
                        "combines": list(self.combines)})
        return out


@dataclass(frozen=True)
class FetchRow:
    """One fetch result: a method's target selection rate at one level (a command set) and
    condition, mean over folds x command seeds, in percent.

    Attributes:
        level: the command set's name (``L1`` .. ``L4``, ``L5/<property type>``, or a command
        file's). interval95: half-width of the 95% t-interval over ``samples`` (None with one
        sample). distractors: how often each distractor position was picked. folds: the mean per
        fold; ``samples`` every (fold, seed) outcome. centred: whether it was scored centred.
        scorer, policy: set for the calibrated scorer (``calibrated``; ``all`` or ``active``), with
        ``interactions`` the mean interactions per command and the active stopping rule (``budget``,
        ``confidence``, ``min_gain``, ``budget_share``); None for Algorithm 2's sum.
    """

    method: str
    condition: str
    level: str
    wording: str
    target: float
    interval95: float | None
    distractors: tuple[float, ...]
    folds: tuple[float, ...]
    samples: tuple[float, ...]
    centred: bool
    behaviors: tuple[str, ...] = field(default=())
    scorer: str | None = None
    policy: str | None = None
    interactions: float | None = None
    budget: int | None = None
    confidence: float | None = None
    min_gain: float | None = None
    budget_share: float | None = None

    def to_json(self) -> dict:
        out = {"method": self.method, "condition": self.condition, "level": self.level, "wording": self.wording,
               "target": self.target, "interval95": self.interval95, "distractors": list(self.distractors),
               "folds": list(self.folds), "samples": list(self.samples), "centred": self.centred,
               "behaviors": list(self.behaviors)}
        if self.scorer is not None:  # Algorithm 2's rows stay as they were
            out.update({"scorer": self.scorer, "policy": self.policy, "interactions": self.interactions,
                        "budget": self.budget, "confidence": self.confidence})
            if self.min_gain is not None:
                out["min_gain"] = self.min_gain
            if self.budget_share is not None:
                out["budget_share"] = self.budget_share
        return out
