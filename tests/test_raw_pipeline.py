"""The raw-sensor path end to end on a tiny synthetic CY101: it learns, and fetch L1 beats
chance."""

from __future__ import annotations

import pytest

from mosaic.config import DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.synthesize import SynthConfig, choose_objects, synthesize
from mosaic.pipeline import train_run
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch

pytestmark = pytest.mark.usefixtures("fake_encoders")


def test_tiny_synthetic_run_beats_chance_on_fetch_l1(tmp_path) -> None:
    objects = choose_objects(15)  # three whole categories: one test object of each per fold
    data = tmp_path / "synthetic"
    synthesize(data, "binary", objects, ["look", "lift_slow", "shake"],
               SynthConfig(width=32, height=24, time_scale=0.05, seed=0), progress=False)
    train = TrainConfig(epochs=15, batch_size=32, n_descriptions=5, seed=0,
                        model=ModelConfig(dim=32, hidden=64, fusion_options={"heads": 2},
                                          encoder_options={"haptic": {"width": 8}}))
    dataset = DatasetConfig(layout="binary", root=str(data), vision_encoder="raw-fake-vision",
                            audio_encoder="raw-fake-audio", cache_dir=str(tmp_path / "frozen"))
    cfg = RunConfig(out=str(tmp_path / "run"), dataset=dataset,
                    fusions=["attention"], behaviors=["look", "lift_slow", "shake"], train=train,
                    probes=["linear"], text_cache=str(tmp_path / "text"))
    train_run(cfg, progress=False)
    fetch = {(r["condition"], r["level"]): r for r in evaluate_fetch(cfg.out) if r["wording"] == "original"}
    l1 = fetch[("interactive", "L1")]
    assert l1["target"] >= 75.0, l1  # chance with one distractor: 50 %
    category = {r["behavior"]: r["mean"] for r in evaluate_category(cfg.out)}
    assert category["all"] > 60.0  # chance: 33 %
