"""Training units: the members, (behavior, fold) pairs of one method, trained together in one vectorised step;
how a run's missing models are grouped into units, split and ordered, and :func:`train_unit`, what every engine
runs."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mosaic.catalog import Catalog, Fold
from mosaic.config import TrainConfig
from mosaic.data.behavior_data import BehaviorData
from mosaic.engines import torch_threads
from mosaic.models.flops import sample_flops
from mosaic.training.trainer import Member, TrainResult, train_members


@dataclass(frozen=True)
class MissingUnits:
    """A method's behavior whose ``folds`` the run has not trained yet."""

    method: str
    train: TrainConfig
    behavior: str
    folds: tuple[Fold, ...]


@dataclass(frozen=True)
class TrainingUnit:
    """The members, ``(behavior, fold)`` pairs of one method, trained together in one vectorised
    step."""

    method: str
    train: TrainConfig
    members: tuple[tuple[str, Fold], ...]

    @property
    def behaviors(self) -> list[str]:
        return list(dict.fromkeys(b for b, _ in self.members))


@dataclass(frozen=True)
class UnitJob:
    """Everything :func:`train_unit` takes besides its behaviors' data and description banks, which
    travel as top-level arguments (so Ray resolves them from its object store): each behavior's
    data, then each one's bank, in the order of ``behaviors``."""

    behaviors: tuple[str, ...]
    members: tuple[tuple[str, Fold], ...]
    bank_objects: tuple[str, ...]
    train: TrainConfig
    device: str
    catalog: Catalog
    #: where the unit's epochs go as it trains (live tracking): anything with ``put(item)`` that reaches
    #: the parent from the process the unit runs in (``mosaic.engines``' ``channel().sink``); None: nowhere
    events: Any = None

    def arguments(self, shared: dict[str, tuple]) -> tuple:
        """``(self, data..., bank...)``: the call's arguments, from ``{behavior: (data, bank)}``."""
        return (self, *(shared[b][0] for b in self.behaviors), *(shared[b][1] for b in self.behaviors))

    def unpack(self, inputs: tuple) -> dict[str, tuple[BehaviorData, np.ndarray]]:
        """``{behavior: (data, bank)}`` from the inputs ``arguments`` laid out."""
        n = len(self.behaviors)
        if len(inputs) != 2 * n:
            raise ValueError(f"a training unit of {n} behaviors takes {2 * n} inputs, got {len(inputs)}")
        return {b: (inputs[i], inputs[n + i]) for i, b in enumerate(self.behaviors)}

    def describe(self) -> str:
        """The unit in words, for an engine's errors: ``mosaic fold 0 tap, fold 1 tap``."""
        from mosaic.rundir import method_of_fusion

        return f"{method_of_fusion(self.train.model.fusion)} " + ", ".join(f"fold {f.index} {b}"
                                                                           for b, f in self.members)


def input_signature(data: BehaviorData) -> tuple:
    return tuple((m, a.shape[1:], a.dtype.str) for m, a in data.modalities.items())


def stacked_units(todo: list[MissingUnits], data: dict[str, BehaviorData], stack: bool) -> list[TrainingUnit]:
    """The training units: with ``stack``, every behavior of a method whose inputs have the same
    shapes trains in one unit (one vectorised step for all of them)."""
    units: dict[tuple, tuple[MissingUnits, list]] = {}
    for t in todo:
        key = (t.method, input_signature(data[t.behavior])) if stack else (t.method, t.behavior)
        units.setdefault(key, (t, []))[1].extend((t.behavior, f) for f in t.folds)
    return [TrainingUnit(t.method, t.train, tuple(members)) for t, members in units.values()]


#: the most members a training unit holds when it trains on a CPU
CPU_UNIT_MEMBERS = 10


def split_units(units: list[TrainingUnit], most: int | None) -> list[TrainingUnit]:
    """Each unit split into near-equal parts of at most ``most`` members (None: whole), the largest
    first.

    On a CPU a vectorised step costs about the same per member at any stack size, and one large
    stack would be the critical path while other workers idle, so CPU units are cut to
    ``CPU_UNIT_MEMBERS``; an accelerator gains from the largest stacks, so its units stay whole
    (docs/scale.md). The split depends only on that, never on the engine or the number of workers,
    so every engine trains the same stacks and saves the same bits."""
    if most is None:
        return units
    parts = []
    for u in units:  # array_split: sizes differ by at most one, the larger first
        parts += [TrainingUnit(u.method, u.train, tuple(u.members[i] for i in idx))
                  for idx in np.array_split(np.arange(len(u.members)), math.ceil(len(u.members) / most))]
    return sorted(parts, key=lambda u: -len(u.members))  # stable: equal sizes keep their order


def costliest_first(units: list[TrainingUnit], data: dict[str, BehaviorData],
                     text_dims: dict[str, int]) -> list[TrainingUnit]:
    """The units in order of their arithmetic, largest first (stable), so that the last to start are
    the shortest and the workers finish together. A unit's arithmetic: each member's
    ``sample_flops`` times its training rows. The order only schedules: every unit seeds itself, so
    the models saved do not depend on it."""
    per_sample: dict[tuple, float] = {}

    def cost(unit: TrainingUnit) -> float:
        total = 0.0
        for b, fold in unit.members:
            key = (repr(unit.train.model), text_dims[b], input_signature(data[b]))
            if key not in per_sample:
                per_sample[key] = sample_flops(data[b].input_shapes, text_dims[b], unit.train.model)
            total += per_sample[key] * len(data[b].rows_of(fold.train))
        return total

    costs = [cost(u) for u in units]
    return [units[i] for i in sorted(range(len(units)), key=lambda i: -costs[i])]


def unit_threads(threads: int, device: str) -> int:
    """The torch threads a unit trains with: ``threads``, or (0) one on a CPU, wherever the unit
    runs. The float sums of a convolution depend on the thread count, so a count that followed the
    engine (every core in this process, the cores shared out in ``--workers`` processes, which
    ``mosaic train`` starts and a script does not) gave the command line and the Python API
    different models for one seed; on a GPU (0) torch's default."""
    if threads:
        return threads
    from mosaic.devices import resolve_device

    return 1 if resolve_device(device).type == "cpu" else 0


def train_unit(job: UnitJob, *inputs: BehaviorData | np.ndarray) -> list[TrainResult]:
    """One training unit, its members ((behavior, fold) pairs) vmapped: what every engine runs, in
    any process.

    ``inputs``: each of ``job.behaviors``' data, then each one's description bank
    (``UnitJob.arguments``). The unit sets its own torch threads and every member seeds itself, so
    it gives the same models in this process and on a Ray worker; ``job.device`` (``auto`` too) is
    resolved where it runs. """
    given = job.unpack(inputs)
    members = [Member(*given[b], f) for b, f in job.members]
    with torch_threads(unit_threads(job.train.threads, job.device)):
        return train_members(members, list(job.bank_objects), job.train, job.catalog, device=job.device,
                             on_epoch=epoch_events(job))


def epoch_events(job: UnitJob) -> Callable[[list[dict]], None] | None:
    """The trainer's ``on_epoch`` that sends each epoch of ``job``'s members to ``job.events``: one
    ``put`` per epoch, a list of ``{"kind": "epoch", "method", "behavior", "fold", **row}`` (None
    without ``events``)."""
    if job.events is None:
        return None
    from mosaic.rundir import method_of_fusion

    method = method_of_fusion(job.train.model.fusion)

    def send(rows: list[dict]) -> None:
        job.events.put([{"kind": "epoch", "method": method, "behavior": b, "fold": f.index, **r}
                        for (b, f), r in zip(job.members, rows, strict=True)])

    return send
