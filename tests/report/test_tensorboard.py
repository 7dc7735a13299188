"""--tensorboard writes each unit's training history as TensorBoard scalars, exactly as the run
recorded it."""

from __future__ import annotations

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from mosaic.cli import main
from mosaic.io import read_json
from mosaic.rundir import RunDir


def test_train_writes_tensorboard_logs_of_the_history(real_data, tmp_path) -> None:
    run, logs = tmp_path / "run", tmp_path / "tb"
    assert main(["train", "--data", str(real_data), "--out", str(run), "--behaviors", "tap", "--folds", "0,1",
                 "--epochs", "3", "--dim", "16", "--descriptions", "2", "--holdout", "1",
                 "--tensorboard", str(logs)]) == 0
    for fold in (0, 1):
        history = read_json(RunDir(run).unit("mosaic", fold, "tap").with_suffix(".json"))["history"]
        acc = EventAccumulator(str(logs / "mosaic" / "tap" / f"fold{fold}"))
        acc.Reload()
        assert set(acc.Tags()["scalars"]) == {"loss/train", "loss/holdout", "temperature"}
        train = acc.Scalars("loss/train")
        assert [e.step for e in train] == [r["epoch"] for r in history]
        assert [e.value for e in train] == pytest.approx([r["train_loss"] for r in history], rel=1e-6)
        assert [e.value for e in acc.Scalars("loss/holdout")] == pytest.approx([r["val_loss"] for r in history],
                                                                              rel=1e-6)
