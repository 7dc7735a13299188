"""One seed, one model: ``mosaic train`` and ``train_run`` from Python give bit-identical
representations on a tiny ResNet time-series dataset (they differed by up to 0.17: the command line
trains in worker processes whose torch threads were the cores shared out, the API in this process on
every core)."""

from __future__ import annotations

import numpy as np
import pytest

from mosaic.cli import main
from mosaic.config import DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.pipeline import train_run
from mosaic.rundir import RunDir
from mosaic.training.units import unit_threads

pytestmark = pytest.mark.usefixtures("fake_encoders")


def test_the_cli_and_the_python_api_train_the_same_resnet_models(tmp_path) -> None:
    data = write_robot_dataset(tmp_path / "data", vision_encoder="raw-fake-vision")
    common = ["--folds", "0", "--behaviors", "squeeze,slide", "--epochs", "2", "--dim", "16", "--descriptions", "2",
              "--seed", "3"]
    assert main(["train", "--dataset", "native", "--data", str(data), "--out", str(tmp_path / "cli"), *common]) == 0
    cfg = RunConfig(out=str(tmp_path / "api"), dataset=DatasetConfig(layout="native", root=str(data)),
                    fusions=["attention"], folds=[0], behaviors=["squeeze", "slide"],
                    train=TrainConfig(epochs=2, n_descriptions=2, seed=3, model=ModelConfig(dim=16)))
    train_run(cfg, progress=False)
    for b in ("squeeze", "slide"):
        cli, api = (RunDir(tmp_path / r).load_unit("mosaic", 0, b) for r in ("cli", "api"))
        assert cli[0].tolist() == api[0].tolist() and cli[1].tolist() == api[1].tolist()
        np.testing.assert_array_equal(cli[2], api[2], err_msg=b)


def test_a_unit_trains_on_one_thread_on_a_cpu_unless_told() -> None:
    assert unit_threads(0, "cpu") == 1 and unit_threads(3, "cpu") == 3
