"""The one in-memory form every input path produces: per behavior, aligned trial rows x modality
arrays."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class BehaviorReport:
    """What loading a behavior found and repaired, by name.

    ``nan_values`` counts NaN values in the behavior's files; ``nan_values_kept`` those in the
    trials kept, which are repaired at use time with the training fold's mean. """

    modalities: dict[str, list[int]] = field(default_factory=dict)
    trials: int = 0
    nan_values: int = 0
    nan_values_kept: int = 0
    dropped_rows: list[str] = field(default_factory=list)
    missing_trials: list[str] = field(default_factory=list)
    excluded_rows: list[str] = field(default_factory=list)
    transformed: dict[str, str] = field(default_factory=dict)  # modality -> the input transform applied
    transform_repairs: int = 0  # values the input transforms repaired (e.g. a negative histogram count -> 0)

    def to_json(self) -> dict:
        mods = {m: (s[0] if len(s) == 1 else s) for m, s in self.modalities.items()}
        return {
            "modalities": mods,
            "trials": self.trials,
            "nan_values": self.nan_values,
            "nan_values_kept": self.nan_values_kept,
            "dropped_rows": list(self.dropped_rows),
            "missing_trials": list(self.missing_trials),
            "excluded_rows": list(self.excluded_rows),
            "transformed": dict(self.transformed),
            "transform_repairs": self.transform_repairs,
        }


@dataclass
class BehaviorData:
    """Rows are trials (object, trial number); each modality is an array with one row per trial.

    Arrays may be feature vectors ``(n, d)`` or raw signals ``(n, T, C)``; NaN values are kept here
    and repaired at use time with training-fold statistics. """

    behavior: str
    objects: np.ndarray
    trials: np.ndarray
    modalities: dict[str, np.ndarray]
    report: BehaviorReport = field(default_factory=BehaviorReport)

    def __post_init__(self) -> None:
        n = len(self.objects)
        if len(self.trials) != n:
            raise ValueError(f"{self.behavior}: {len(self.trials)} trial numbers for {n} rows")
        for m, a in self.modalities.items():
            if a.shape[0] != n:
                raise ValueError(f"{self.behavior}/{m}: {a.shape[0]} rows, expected {n}")

    def __len__(self) -> int:
        return len(self.objects)

    @property
    def modality_names(self) -> list[str]:
        return list(self.modalities)

    @property
    def input_shapes(self) -> dict[str, tuple[int, ...]]:
        """Each modality's shape per row (what a model of this behavior takes)."""
        return {m: tuple(a.shape[1:]) for m, a in self.modalities.items()}

    def rows_of(self, objects: list[str] | tuple[str, ...]) -> np.ndarray:
        """Indices of the rows belonging to ``objects``, in row order."""
        return np.flatnonzero(np.isin(self.objects, list(objects)))

    def subset(self, idx: np.ndarray) -> BehaviorData:
        return BehaviorData(
            self.behavior, self.objects[idx], self.trials[idx],
            {m: a[idx] for m, a in self.modalities.items()}, self.report,
        )

    def keys(self) -> list[tuple[str, int]]:
        return list(zip(self.objects.tolist(), self.trials.tolist(), strict=True))


def assemble(behavior: str, keys: list[tuple[str, int]], rows: dict[str, list[np.ndarray]],
             shapes: dict[str, tuple[int, ...]], report: BehaviorReport) -> BehaviorData:
    """The one way every layout builds a ``BehaviorData``: per modality, the kept trials' rows (in
    ``keys`` order) stacked as float32 (an empty array of the modality's ``shapes`` when none is
    kept); the report gets the modality shapes, the trial count and the non-finite values (NaN, inf)
    left in the kept trials."""
    arrays = {m: np.stack(r).astype(np.float32, copy=False) if r else np.zeros((0, *shapes[m]), np.float32)
              for m, r in rows.items()}
    report.modalities = {m: list(a.shape[1:]) for m, a in arrays.items()}
    report.trials = len(keys)
    report.nan_values_kept = int(sum((~np.isfinite(a)).sum() for a in arrays.values()))  # inf as NaN: repaired
    return BehaviorData(
        behavior=behavior,
        objects=np.array([k[0] for k in keys], dtype=str),
        trials=np.array([k[1] for k in keys], dtype=np.int64),
        modalities=arrays,
        report=report,
    )
