"""The trackers ``RunConfig.log`` names (``mosaic.registry.TRACKERS``): TensorBoard, Weights & Biases
(offline) and MLflow, each an optional dependency imported when a run opens it.

A tracker is built as ``cls(where, run)`` (``where``: the text after ``kind:`` in ``--log``, None
without; ``run``: a :class:`TrackedRun`) and has ``log_epoch(unit, row)`` (one epoch of one trained
model: ``unit`` is ``method/behavior/foldN``, ``row`` its history row), ``log_results(task, values)``
(a task's numbers by name, :func:`result_values`), ``flush()`` and ``close()`` (``close(failed=True)``
when the run stopped on an error). Its class method
``require()`` raises ImportError naming the extra when its library is missing. Every call comes
from one thread at a time (``mosaic.tracking.live``). """

from __future__ import annotations

import importlib
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: what to install for any of the trackers
EXTRA = "pip install 'mosaic-multisensory[tracking]'"


@dataclass(frozen=True)
class TrackedRun:
    """What a tracker is told of the run it logs: its folder, its name (the folder's) and its settings
    flattened to dotted keys."""

    root: Path
    name: str
    params: dict[str, Any] = field(default_factory=dict)


def metric_key(*parts: str) -> str:
    """``parts`` joined by ``/``, every character MLflow's and W&B's keys refuse (names from the data)
    replaced by ``_``."""
    return "/".join(re.sub(r"[^A-Za-z0-9_.\- ]", "_", str(p)) or "_" for p in parts)


def epoch_scalars(row: dict) -> dict[str, float]:
    """A history row's scalars by tag: ``loss/train``, ``loss/holdout`` (with a holdout),
    ``temperature``."""
    out = {"loss/train": float(row["train_loss"])}
    if "val_loss" in row:
        out["loss/holdout"] = float(row["val_loss"])
    out["temperature"] = float(row["temperature"])
    return out


def result_values(task: str, rows: list[dict]) -> dict[str, float]:
    """A task's result rows (``CategoryRow``/``FetchRow`` JSON) as named numbers (percent): category
    ``category/METHOD/PROBE/BEHAVIOR`` (mean over folds), fetch ``fetch/METHOD/CONDITION/LEVEL`` (target
    selection rate; ``/WORDING`` appended for wordings other than the generated one)."""
    if task == "category":
        return {metric_key("category", r["method"], r["probe"], r["behavior"]): float(r["mean"]) for r in rows}
    if task == "fetch":
        return {metric_key("fetch", r["method"], r["condition"], r["level"],
                           *([r["wording"]] if r.get("wording", "original") != "original" else [])): float(r["target"])
                for r in rows}
    raise ValueError(f"unknown task {task!r}; use category or fetch")


def _need(module: str, library: str, kind: str) -> None:
    """Import ``module``; an ImportError naming ``--log KIND``, ``library`` and the extra when it is
    missing."""
    try:
        importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"--log {kind} needs {library}: {EXTRA}") from e


class TensorBoardTracker:
    """One TensorBoard run per trained model, ``DIR/METHOD/BEHAVIOR/foldN`` (tags ``loss/train``,
    ``loss/holdout``, ``temperature``, step the epoch), the task results in ``DIR/results``.
    ``where``: DIR (default ``RUN/logs/tensorboard``)."""

    kind = "tensorboard"

    @classmethod
    def require(cls) -> None:
        _need("torch.utils.tensorboard", "the tensorboard package", cls.kind)  # torch's writer needs it

    def __init__(self, where: str | None, run: TrackedRun) -> None:
        self.require()
        self.root = Path(where) if where else run.root / "logs" / "tensorboard"
        self._writers: dict[str, Any] = {}

    def _writer(self, name: str):
        if name not in self._writers:
            from torch.utils.tensorboard import SummaryWriter

            self._writers[name] = SummaryWriter(str(self.root / name))
        return self._writers[name]

    def log_epoch(self, unit: str, row: dict) -> None:
        w = self._writer(unit)
        for tag, value in epoch_scalars(row).items():
            w.add_scalar(tag, value, int(row["epoch"]))

    def log_results(self, task: str, values: dict[str, float]) -> None:
        w = self._writer("results")
        for name, value in values.items():
            w.add_scalar(name, value, 0)

    def flush(self) -> None:
        for w in self._writers.values():
            w.flush()

    def close(self, failed: bool = False) -> None:
        for w in self._writers.values():
            w.close()
        self._writers.clear()


class WandbTracker:
    """A Weights & Biases run in offline mode (``wandb sync DIR/wandb/offline-run-*`` uploads it
    later): per model ``METHOD/BEHAVIOR/foldN/loss/train`` etc. against its own
    ``.../epoch`` axis, the task results as summary values. ``where``: the folder given to
    ``wandb.init(dir=...)`` (default ``RUN/logs``)."""

    kind = "wandb"

    @classmethod
    def require(cls) -> None:
        _need("wandb", "wandb", cls.kind)

    def __init__(self, where: str | None, run: TrackedRun) -> None:
        self.require()
        import wandb

        self.dir = Path(where) if where else run.root / "logs"
        self.dir.mkdir(parents=True, exist_ok=True)
        self._env_before = set(os.environ)
        self.run = wandb.init(mode="offline", dir=str(self.dir), project="mosaic", name=run.name,
                              config=run.params, reinit="create_new",
                              settings=wandb.Settings(console="off", silent=True, x_disable_stats=True,
                                                      disable_git=True, save_code=False))
        self._units: set[str] = set()

    def log_epoch(self, unit: str, row: dict) -> None:
        if unit not in self._units:  # each model's curves against its own epochs
            self._units.add(unit)
            self.run.define_metric(f"{unit}/*", step_metric=f"{unit}/epoch")
        self.run.log({f"{unit}/epoch": int(row["epoch"]),
                      **{f"{unit}/{tag}": v for tag, v in epoch_scalars(row).items()}})

    def log_results(self, task: str, values: dict[str, float]) -> None:
        self.run.summary.update(values)

    def flush(self) -> None:
        """W&B writes in its own service process as it goes."""

    def close(self, failed: bool = False) -> None:
        """Finish the run (exit code 1 if ``failed``); the variables wandb added to the process
        environment (``WANDB_SERVICE``, the address of its service) are removed again."""
        self.run.finish(exit_code=1 if failed else 0)
        for name in set(os.environ) - self._env_before:
            if name.startswith("WANDB_"):
                del os.environ[name]


class MlflowTracker:
    """An MLflow run (experiment ``mosaic``) through ``MlflowClient(tracking_uri=...)``, never the
    process-wide tracking URI: per model ``METHOD/BEHAVIOR/foldN/loss/train`` etc., step the epoch;
    the task results at step 0; the run's settings as parameters. ``where``: the tracking URI
    (default a local store ``sqlite:///RUN/logs/mlflow.db``, its artifacts in ``RUN/logs/mlartifacts``:
    MLflow 3 refuses ``file://`` stores unless ``MLFLOW_ALLOW_FILE_STORE=true`` is set, which mosaic
    leaves to the user)."""

    kind = "mlflow"

    @classmethod
    def require(cls) -> None:
        _need("mlflow", "mlflow", cls.kind)

    def __init__(self, where: str | None, run: TrackedRun) -> None:
        self.require()
        from mlflow import MlflowClient
        from mlflow.entities import Param

        logs = run.root.resolve() / "logs"
        if where is None:
            logs.mkdir(parents=True, exist_ok=True)
        self.uri = where or f"sqlite:///{logs / 'mlflow.db'}"
        self.client = MlflowClient(tracking_uri=self.uri)
        exp = self.client.get_experiment_by_name("mosaic")
        exp_id = exp.experiment_id if exp else self.client.create_experiment(
            "mosaic", artifact_location=None if where else (logs / "mlartifacts").as_uri())
        self.run_id = self.client.create_run(exp_id, run_name=run.name).info.run_id
        params = [Param(k, str(v)[:6000]) for k, v in run.params.items()]
        for i in range(0, len(params), 100):  # MLflow takes at most 100 parameters a batch
            self.client.log_batch(self.run_id, params=params[i:i + 100])
        self._pending: list = []

    def _metric(self, key: str, value: float, step: int):
        from mlflow.entities import Metric

        return Metric(key, value, int(time.time() * 1000), step)

    def log_epoch(self, unit: str, row: dict) -> None:
        self._pending += [self._metric(f"{unit}/{tag}", v, int(row["epoch"])) for tag, v in epoch_scalars(row).items()]

    def log_results(self, task: str, values: dict[str, float]) -> None:
        self._pending += [self._metric(k, v, 0) for k, v in values.items()]
        self.flush()

    def flush(self) -> None:
        for i in range(0, len(self._pending), 1000):  # MLflow takes at most 1000 metrics a batch
            self.client.log_batch(self.run_id, metrics=self._pending[i:i + 1000])
        self._pending = []

    def close(self, failed: bool = False) -> None:
        self.flush()
        self.client.set_terminated(self.run_id, status="FAILED" if failed else "FINISHED")
