"""Live tracking (``--log``): TensorBoard, W&B (offline) and MLflow (a local store) receive every
model's epochs while the run trains — each model's curves are read back from the trackers at the
moment the pipeline saves that model, before the next one trains — with the values the run records;
from local worker processes too. Trackers are chosen, checked and fail as documented."""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from mosaic.cli import build_parser
from mosaic.cli.options import run_config_from_args, with_tensorboard
from mosaic.config import (
    ComputeConfig,
    ConfigError,
    DatasetConfig,
    ModelConfig,
    RunConfig,
    TrainConfig,
)
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.engines import LocalEngine, _picklable_registries
from mosaic.pipeline import train_run
from mosaic.records import CategoryRow, FetchRow
from mosaic.rundir import RunDir
from mosaic.tracking import LiveTracking, check_log, live_tracking, parse_log
from mosaic.tracking.writers import MlflowTracker, TrackedRun, metric_key

pytestmark = pytest.mark.usefixtures("fake_encoders")


@pytest.fixture(scope="module")
def robot(tmp_path_factory) -> Path:
    """A non-CY101 dataset: squeeze (camera + wrench) and slide (wrench)."""
    return write_robot_dataset(tmp_path_factory.mktemp("robot") / "data", objects_per_category=3, trials=3,
                               vision_encoder="raw-fake-vision")


def _config(robot: Path, out: Path, log: list[str], **kw) -> RunConfig:
    return RunConfig(out=str(out), dataset=DatasetConfig(layout="native", root=str(robot)), folds=[0],
                     train=TrainConfig(epochs=3, n_descriptions=2, holdout_per_category=1,
                                       model=ModelConfig(dim=8, encoder_options={"wrench": {"width": 4}})),
                     log=log, **kw)


def _tb_scalars(logdir: Path, tag: str) -> list[tuple[int, float]]:
    acc = EventAccumulator(str(logdir))
    acc.Reload()
    return [(e.step, e.value) for e in acc.Scalars(tag)] if tag in acc.Tags()["scalars"] else []


def _saves(monkeypatch, seen) -> list[tuple]:
    """``RunDir.save_unit`` records ``(method, fold, behavior, time, seen(method, fold, behavior))``
    as each unit is saved: what the trackers hold of it at that moment."""
    calls: list[tuple] = []
    save = RunDir.save_unit

    def spy(self, method, fold, behavior, *args, **kw):
        calls.append((method, fold, behavior, time.time(), seen(method, fold, behavior)))
        return save(self, method, fold, behavior, *args, **kw)

    monkeypatch.setattr(RunDir, "save_unit", spy)
    return calls


def _wandb_history(root: Path) -> list[dict]:
    """The history rows of the offline W&B run under ``root`` (its ``.wandb`` file: LevelDB-log
    blocks of ``Record`` protobufs)."""
    from wandb.proto import wandb_internal_pb2 as pb

    (path,) = root.glob("wandb/offline-run-*/run-*.wandb")
    data, pos, part, rows = path.read_bytes(), 7, b"", []
    while pos + 7 <= len(data):
        left = 32768 - pos % 32768
        if left < 7:
            pos += left
            continue
        _crc, length, kind = struct.unpack("<IHB", data[pos:pos + 7])
        chunk, pos = data[pos + 7:pos + 7 + length], pos + 7 + length
        part = chunk if kind in (1, 2) else part + chunk
        if kind in (1, 4):
            record = pb.Record()
            record.ParseFromString(part)
            if record.WhichOneof("record_type") == "history":
                rows.append({i.key or "/".join(i.nested_key): float(i.value_json) for i in record.history.item})
    return rows


def test_every_tracker_holds_each_models_epochs_when_it_is_saved(robot, tmp_path, monkeypatch) -> None:
    run, tb, wb, store = tmp_path / "run", tmp_path / "tb", tmp_path / "wb", (tmp_path / "mlruns").as_uri()
    env = {k: v for k, v in os.environ.items() if k.startswith("WANDB_")}
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")  # the user's opt-in: MLflow 3 refuses file stores without
    cfg = _config(robot, run, [f"tensorboard:{tb}", f"wandb:{wb}", f"mlflow:{store}"], fusions=["attention"],
                  behaviors=["squeeze", "slide"])
    from mlflow import MlflowClient

    def mlflow_run():
        client = MlflowClient(tracking_uri=store)
        (found,) = client.search_runs([client.get_experiment_by_name("mosaic").experiment_id])
        return client, found.info.run_id

    def seen(method, fold, behavior):
        client, run_id = mlflow_run()
        return {"tb": _tb_scalars(tb / "mosaic" / behavior / f"fold{fold}", "loss/train"),
                "mlflow": [(m.step, m.value) for m in client.get_metric_history(
                    run_id, f"mosaic/{behavior}/fold{fold}/loss/train")]}

    saves = _saves(monkeypatch, seen)
    train_run(cfg, progress=False)
    assert sorted((b, f) for _m, f, b, _t, _s in saves) == [("slide", 0), ("squeeze", 0)]  # two units
    wandb_rows = _wandb_history(wb)
    client, run_id = mlflow_run()
    for method, fold, behavior, saved_at, held in saves:
        history = RunDir(run).unit_info(method, fold, behavior).history
        curve = [(r["epoch"], pytest.approx(r["train_loss"], rel=1e-6)) for r in history]
        assert len(history) == 3 and held["tb"] == curve and held["mlflow"] == curve, (behavior, fold)
        unit = f"mosaic/{behavior}/fold{fold}"
        rows = [r for r in wandb_rows if f"{unit}/loss/train" in r]
        assert [(r[f"{unit}/epoch"], r[f"{unit}/loss/train"]) for r in rows] == curve
        assert all(r["_timestamp"] <= saved_at for r in rows)  # logged before the model was saved
        assert [r[f"{unit}/loss/holdout"] for r in rows] == pytest.approx([r["val_loss"] for r in history])
        temps = [m.value for m in client.get_metric_history(run_id, f"{unit}/temperature")]
        assert temps == pytest.approx([r["temperature"] for r in history], rel=1e-6)
    first_saved = min(t for *_, t, _s in saves)
    assert min(r["_timestamp"] for r in wandb_rows) < first_saved  # the run was tracked while it trained
    assert client.get_run(run_id).info.status == "FINISHED"
    assert {k: v for k, v in os.environ.items() if k.startswith("WANDB_")} == env  # wandb's service address: gone


def test_epochs_cross_from_local_worker_processes(robot, tmp_path, monkeypatch) -> None:
    tb = tmp_path / "tb"
    cfg = _config(robot, tmp_path / "run", [f"tensorboard:{tb}"], fusions=["attention", "concat"],
                  behaviors=["slide"], compute=ComputeConfig(device="cpu", workers=2))
    saves = _saves(monkeypatch, lambda m, f, b: _tb_scalars(tb / metric_key(m, b, f"fold{f}"), "loss/holdout"))
    assert _picklable_registries() is not None  # the units go to the two worker processes, not this one
    train_run(cfg, progress=False)
    assert sorted(m for m, *_ in saves) == ["mosaic", "mosaic-w/o-sa"]
    for method, fold, behavior, _t, held in saves:
        history = RunDir(tmp_path / "run").unit_info(method, fold, behavior).history
        assert held == [(r["epoch"], pytest.approx(r["val_loss"], rel=1e-6)) for r in history], (method, fold)


def test_log_entries_are_checked_before_anything_is_written(robot, tmp_path, monkeypatch) -> None:
    assert parse_log(["tensorboard:a:b", "wandb", "mlflow:sqlite:///x.db"]) == [
        ("tensorboard", "a:b"), ("wandb", None), ("mlflow", "sqlite:///x.db")]
    with pytest.raises(ConfigError, match=r"'neptune' names no tracker; use mlflow, tensorboard, wandb"):
        check_log(["neptune"])
    with pytest.raises(ConfigError, match="nothing after ':'"):
        check_log(["wandb:"])
    monkeypatch.setitem(__import__("sys").modules, "wandb", None)  # not installed
    with pytest.raises(ImportError, match=r"--log wandb needs wandb: pip install 'mosaic-multisensory\[tracking\]'"):
        train_run(_config(robot, tmp_path / "run", ["wandb"], behaviors=["slide"]), progress=False)
    assert not (tmp_path / "run").exists()


def test_log_flag_repeats_and_tensorboard_is_its_alias() -> None:
    args = build_parser().parse_args(["train", "--out", "o", "--log", "wandb", "--log", "tensorboard:tb,mlflow",
                                      "--tensorboard", "old"])
    cfg = with_tensorboard(run_config_from_args(args, RunConfig(out="o")), args.tensorboard)
    assert cfg.log == ["wandb", "tensorboard:tb", "mlflow", "tensorboard:old"]


class _Broken:
    kind = "broken"

    def log_epoch(self, unit, row):
        raise OSError("disk full")


class _Kept:
    def __init__(self):
        self.rows = []

    def log_epoch(self, unit, row):
        self.rows.append((unit, row))

    def flush(self):
        pass


class _Channel:
    def __init__(self, batches):
        self.batches, self.sink = batches, object()

    def drain(self):
        out, self.batches = self.batches, []
        return out


def test_a_failing_tracker_is_dropped_and_said_the_others_go_on(capsys) -> None:
    kept = _Kept()
    event = {"kind": "epoch", "method": "mosaic", "behavior": "sl/ide", "fold": 2, "epoch": 1, "train_loss": 0.5,
             "temperature": 14.0}
    live = LiveTracking([_Broken(), kept], _Channel([[event]]))
    assert live.pump() == 1
    assert kept.rows == [("mosaic/sl_ide/fold2", {"epoch": 1, "train_loss": 0.5, "temperature": 14.0})]
    assert live.trackers == [kept]
    assert "tracker broken failed and is dropped (OSError: disk full)" in capsys.readouterr().err


def test_mlflow_default_is_a_local_store_under_the_run(tmp_path) -> None:
    t = MlflowTracker(None, TrackedRun(tmp_path / "run", "run", {"train.epochs": 3}))
    uri = f"sqlite:///{tmp_path.resolve() / 'run' / 'logs' / 'mlflow.db'}"
    assert t.uri == uri
    t.log_epoch("mosaic/slide/fold0", {"epoch": 1, "train_loss": 2.0, "temperature": 14.0})
    t.log_results("category", {"category/mosaic/mlp/all": 61.5})
    t.close()
    from mlflow import MlflowClient

    run = MlflowClient(tracking_uri=uri).get_run(t.run_id)
    assert run.data.metrics == {"mosaic/slide/fold0/loss/train": 2.0, "mosaic/slide/fold0/temperature": 14.0,
                                "category/mosaic/mlp/all": 61.5}
    assert run.data.params == {"train.epochs": "3"} and run.info.status == "FINISHED"


class _Results:
    kind = "results"

    def __init__(self):
        self.got = []

    def log_results(self, task, values):
        self.got.append((task, values))

    def flush(self):
        pass


def test_task_rows_reach_the_trackers_as_named_numbers() -> None:
    category = CategoryRow("mosaic-w/o-sa", "all", "mlp", 61.25, 2.0, (60.0, 62.5), "fused", "reliability", 4.0,
                           ("squeeze", "slide")).to_json()
    fetch = [FetchRow("mosaic", "both", "L5/Weight", w, t, None, (), (t,), (t,), True).to_json()
             for w, t in (("original", 40.0), ("paraphrased", 35.0))]
    t = _Results()
    live = LiveTracking([t])
    live.log_results("category", [category])
    live.log_results("fetch", fetch)
    assert t.got == [("category", {"category/mosaic-w_o-sa/mlp/all": 61.25}),
                     ("fetch", {"fetch/mosaic/both/L5_Weight": 40.0, "fetch/mosaic/both/L5_Weight/paraphrased": 35.0})]


def test_a_run_stopped_by_an_error_is_marked_failed_and_keeps_its_epochs(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    uri = (tmp_path / "mlruns").as_uri()
    event = {"kind": "epoch", "method": "mosaic", "behavior": "slide", "fold": 0, "epoch": 1, "train_loss": 0.5,
             "temperature": 14.0}
    with pytest.raises(RuntimeError, match="diverged"):
        with live_tracking([f"mlflow:{uri}", f"tensorboard:{tmp_path / 'tb'}"], tmp_path / "run", {},
                           LocalEngine(1)) as live:
            live.sink.put([event])  # what a unit sends, then the run stops
            raise RuntimeError("diverged")
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    (run,) = client.search_runs([client.get_experiment_by_name("mosaic").experiment_id])
    assert run.info.status == "FAILED" and run.data.metrics["mosaic/slide/fold0/loss/train"] == 0.5
    assert _tb_scalars(tmp_path / "tb" / "mosaic" / "slide" / "fold0", "loss/train") == [(1, 0.5)]
