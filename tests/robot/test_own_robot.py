"""A robot that is not CY101, end to end: its own behaviors, a 6-channel 100 Hz time series, 30 fps frames,
4 categories x 3 objects, a property type CY101 lacks (Friction); trained with both fusions, evaluated."""

from __future__ import annotations

import json

import pytest
from fakes import FAKE_ENCODERS

from mosaic.config import DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.pipeline import train_run
from mosaic.registry import FROZEN_ENCODERS
from mosaic.rundir import RunDir
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch


@pytest.fixture(scope="module")
def fake_encoders_module():
    for name, cls in FAKE_ENCODERS.items():
        FROZEN_ENCODERS.register(name, cls)
    yield
    for name in FAKE_ENCODERS:
        FROZEN_ENCODERS.unregister(name)


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory, fake_encoders_module):
    tmp = tmp_path_factory.mktemp("robot")
    data = write_robot_dataset(tmp / "data", vision_encoder="raw-fake-vision")
    train = TrainConfig(epochs=25, batch_size=32, n_descriptions=5, seed=0,
                        model=ModelConfig(dim=32, hidden=64, fusion_options={"heads": 2},
                                          encoder_options={"wrench": {"width": 8}}))
    cfg = RunConfig(out=str(tmp / "run"), dataset=DatasetConfig(layout="native", root=str(data),
                                                                cache_dir=str(tmp / "frozen")),
                    train=train, probes=["linear"], text_cache=str(tmp / "text"), command_seeds=1,
                    commands_per_fold=10)
    train_run(cfg, progress=False)
    return cfg


def test_run_carries_the_datasets_catalog_behaviors_and_folds(robot_run) -> None:
    run = RunDir(robot_run.out)
    saved = json.loads(run.config_path.read_text())["config"]
    assert saved["behaviors"] == ["squeeze", "slide"] and saved["folds"] == [0, 1, 2]
    catalog = run.catalog()
    assert catalog.name == "synthetic-robot" and "Friction" in catalog.property_types
    assert len(catalog.splits) == 3 and all(len(te) == 4 for _, te in catalog.splits)
    assert sorted(run.trained_units("mosaic")) == [0, 1, 2]
    assert set(run.methods()) == {"mosaic", "mosaic-w/o-sa"}


def test_category_and_fetch_beat_chance_on_the_robot(robot_run) -> None:
    category = {(r["method"], r["behavior"]): r["mean"] for r in evaluate_category(robot_run.out)}
    fetch = {(r["method"], r["condition"], r["commands"]): r for r in evaluate_fetch(robot_run.out)
             if r["wording"] == "original"}
    print("category", category)
    print("fetch", {k: v["target"] for k, v in fetch.items()})
    for method in ("mosaic", "mosaic-w/o-sa"):
        assert category[(method, "all")] > 50.0  # chance: 25 %
        assert fetch[(method, "interactive", "L1")]["target"] > 60.0  # chance: 50 %
    assert any(k[2] == "L5/Friction" for k in fetch)  # commands over the dataset's own property type
