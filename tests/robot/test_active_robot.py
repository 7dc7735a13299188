"""Calibrated and active fetch on a robot that is not CY101 (mosaic.data.synthetic.robot): from a
run, and from an exported bundle through the perform callback a real robot would answer."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import FAKE_ENCODERS

import mosaic
from mosaic.config import DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.pipeline import train_calibration, train_run
from mosaic.registry import FROZEN_ENCODERS
from mosaic.rundir import RunDir
from mosaic.tasks.fetch import evaluate_fetch


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    for name, cls in FAKE_ENCODERS.items():
        FROZEN_ENCODERS.register(name, cls)
    tmp = tmp_path_factory.mktemp("active_robot")
    data = write_robot_dataset(tmp / "data", vision_encoder="raw-fake-vision")
    train = TrainConfig(epochs=8, batch_size=32, n_descriptions=5, seed=0,
                        model=ModelConfig(dim=32, hidden=64, fusion_options={"heads": 2},
                                          encoder_options={"wrench": {"width": 8}}))
    cfg = RunConfig(out=str(tmp / "run"), dataset=DatasetConfig(layout="native", root=str(data),
                                                                cache_dir=str(tmp / "frozen")),
                    fusions=["attention"], train=train, probes=["linear"], text_cache=str(tmp / "text"),
                    command_seeds=1, commands_per_fold=6)
    train_run(cfg, progress=False)
    train_calibration(cfg.out, progress=False)
    yield cfg, tmp
    for name in FAKE_ENCODERS:
        FROZEN_ENCODERS.unregister(name)


def test_calibration_models_hold_out_training_objects_only(robot) -> None:
    cfg, _ = robot
    run, calib = RunDir(cfg.out), RunDir(cfg.out + "/calibration")
    for (train, test), (fit, held) in zip(run.catalog().splits, calib.catalog().splits, strict=True):
        assert set(fit) | set(held) == set(train) and not set(held) & set(test) and held


def test_active_fetch_rows_carry_interactions(robot) -> None:
    cfg, _ = robot
    every = {(r["wording"], r["level"]): r for r in evaluate_fetch(cfg.out, condition="all", scorer="calibrated")}
    active = {(r["wording"], r["level"]): r for r in evaluate_fetch(cfg.out, condition="all", scorer="calibrated",
                                                                     policy="active", budget=3, confidence=0.8)}
    assert active.keys() == every.keys()
    for k, r in active.items():
        assert r["scorer"] == "calibrated" and r["policy"] == "active" and (r["budget"], r["confidence"]) == (3, 0.8)
        assert 0 < r["interactions"] <= 3 < every[k]["interactions"]
        assert 0.0 <= r["target"] <= 100.0


def test_a_bundle_asks_the_robot_for_the_interactions_it_wants(robot) -> None:
    cfg, tmp = robot
    bundle = mosaic.load_model(mosaic.export_model(cfg.out, tmp / "bundle"))
    assert bundle.scoring is not None
    run = RunDir(cfg.out)
    test = list(run.catalog().splits[0][1])[:3]
    reps = {b: run.load_unit("mosaic", 0, b) for b in bundle.behaviors}
    asked = []

    def perform(candidate: str, behavior: str):
        asked.append((candidate, behavior))
        objects, _trials, x = reps[behavior]
        return x[np.flatnonzero(objects == candidate)[0]]

    ranking = mosaic.fetch("bring an object that is heavy", test, bundle, policy="active", perform=perform,
                           budget=4, confidence=0.99, text_cache=cfg.text_cache)
    assert 1 <= len(asked) <= 4 and len(set(asked)) == len(asked)
    assert {c for c, _ in asked} <= set(test) and {b for _, b in asked} <= set(bundle.behaviors)
    assert sorted(r["object"] for r in ranking) == sorted(test)
    assert sum(r["posterior"] for r in ranking) == pytest.approx(1.0, abs=1e-5)
    assert sum(len(r["behaviors"]) for r in ranking) == len(asked)
    with pytest.raises(ValueError, match="perform is the active policy's"):
        mosaic.fetch("bring an object that is heavy", test, bundle, perform=perform, text_cache=cfg.text_cache)
