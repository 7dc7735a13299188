"""One config module: typed configs from files and flags, and a run's config.json reproducing that
run."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from mosaic.cli import main
from mosaic.config import (
    DatasetConfig,
    ModelConfig,
    RunConfig,
    TrainConfig,
    load_config,
    with_overrides,
)
from mosaic.models.fusion import Fusion
from mosaic.registry import FUSIONS
from mosaic.rundir import RunDir, load_run_config

SMALL = ["--behaviors", "tap", "--folds", "0", "--epochs", "2", "--dim", "16", "--descriptions", "2"]


def test_round_trip_and_unknown_keys_are_named_by_path() -> None:
    cfg = RunConfig(out="r", dataset=DatasetConfig(layout="binary", root="/d"),
                    train=TrainConfig(epochs=3, model=ModelConfig(dim=8, fusion_options={"heads": 2})))
    assert RunConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    with pytest.raises(ValueError, match=r"unknown options train\.model\.depth"):
        RunConfig.from_dict({"out": "r", "train": {"model": {"depth": 3}}})
    with pytest.raises(ValueError, match="expected a mapping"):
        RunConfig.from_dict({"out": "r", "dataset": "features"})


def test_overrides_by_dotted_path() -> None:
    cfg = with_overrides(RunConfig(out="a"), {"train.model.dim": 64, "out": "b", "dataset.layout": "native"})
    assert (cfg.train.model.dim, cfg.out, cfg.dataset.layout) == (64, "b", "native")
    assert cfg.train.epochs == TrainConfig().epochs
    with pytest.raises(ValueError, match="unknown option train.nope"):
        with_overrides(cfg, {"train.nope": 1})


def test_yaml_json_and_a_run_config_json_load(tmp_path) -> None:
    (tmp_path / "c.yaml").write_text("train:\n  epochs: 7\nfolds: [1]\n")
    assert load_config(tmp_path / "c.yaml").train.epochs == 7
    (tmp_path / "config.json").write_text(json.dumps({"config": RunConfig(out="x", folds=[2]).to_dict(),
                                                       "versions": {}}))
    assert load_config(tmp_path / "config.json").folds == [2]
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot parse config file"):
        load_config(tmp_path / "bad.json")
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "none.yaml")


def test_flags_override_the_config_file(tmp_path) -> None:
    from mosaic.cli import build_parser
    from mosaic.cli.options import run_config_from_args

    (tmp_path / "c.yaml").write_text("train:\n  epochs: 7\n  lr: 0.5\nfusions: [concat]\n")
    args = build_parser().parse_args(["train", "--config", str(tmp_path / "c.yaml"), "--out", "o", "--epochs", "9"])
    cfg = run_config_from_args(args, RunConfig(out="o", fusions=["attention"]))
    assert (cfg.train.epochs, cfg.train.lr, cfg.fusions, cfg.out) == (9, 0.5, ["concat"], "o")
    args = build_parser().parse_args(["train", "--out", "o", "--paper", "--seed", "4"])
    cfg = run_config_from_args(args, RunConfig(out="o"))
    assert (cfg.train.batch_size, cfg.train.seed, cfg.probe.seed, cfg.fetch_seed) == (10, 4, 4, 4)


class ToyFusion(Fusion):
    """Mean of the modality tokens, scaled: a fusion the package has never heard of."""

    def __init__(self, n_tokens: int, dim: int, scale: float = 1.0) -> None:
        super().__init__()
        self.scale = torch.nn.Parameter(torch.tensor(float(scale)))
        self.out_dim = dim

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return self.scale * tokens.mean(1)


def test_a_fusion_registered_outside_the_package_trains_from_a_config_file(real_data, tmp_path, register) -> None:
    register(FUSIONS, "toy", ToyFusion)
    cfg_file = tmp_path / "toy.yaml"
    cfg_file.write_text(yaml.safe_dump({
        "dataset": {"root": str(real_data)}, "fusions": ["toy"], "behaviors": ["tap"], "folds": [0],
        "train": {"epochs": 2, "n_descriptions": 2, "model": {"dim": 16, "fusion_options": {"scale": 2.0}}},
    }))
    run = tmp_path / "run"
    assert main(["train", "--config", str(cfg_file), "--out", str(run)]) == 0
    rd = RunDir(run)
    assert rd.methods() == ["mosaic-toy"] and rd.trained_units("mosaic-toy") == {0: ["tap"]}
    from safetensors.torch import load_file

    state = load_file(str(rd.unit("mosaic-toy", 0, "tap").with_suffix(".safetensors")))
    assert "fusion.scale" in state and float(state["fusion.scale"]) != 2.0  # trained from its option's value
    assert load_run_config(run).train.model.fusion_options == {"scale": 2.0}


def test_a_runs_config_json_reproduces_the_run_exactly(real_data, tmp_path) -> None:
    first, second = tmp_path / "run1", tmp_path / "run2"
    assert main(["train", "--data", str(real_data), "--out", str(first), "--seed", "3", *SMALL]) == 0
    assert main(["train", "--config", str(first / "config.json"), "--out", str(second)]) == 0
    a, b = RunDir(first), RunDir(second)
    assert load_run_config(first).train == load_run_config(second).train
    for (oa, ta, ra), (ob, tb, rb) in [(a.load_unit("mosaic", 0, "tap"), b.load_unit("mosaic", 0, "tap"))]:
        assert (oa == ob).all() and (ta == tb).all() and np.array_equal(ra, rb)
    ha = json.loads(a.unit("mosaic", 0, "tap").with_suffix(".json").read_text())["history"]
    hb = json.loads(b.unit("mosaic", 0, "tap").with_suffix(".json").read_text())["history"]
    assert ha == hb and len(ha) == 2


def test_why_the_paper_numbers_do_not_compare_is_said_once_for_the_report() -> None:
    assert RunConfig(out="x").not_paper_comparable_because() is None
    reasons = {
        "validation": RunConfig(out="x", validation=1),
        "modalities surf, audio": RunConfig(out="x", dataset=DatasetConfig(modalities=["surf", "audio"])),
        "not on the real CY101": RunConfig(out="x", dataset=DatasetConfig(layout="binary")),
    }
    for words, cfg in reasons.items():
        assert words in cfg.not_paper_comparable_because() and not cfg.paper_comparable()
    assert not RunConfig(out="x", all_objects=True).paper_comparable()


def test_how_all_behaviors_are_combined_is_checked_and_paper_keeps_its_rule() -> None:
    from mosaic.cli import build_parser
    from mosaic.cli.options import run_config_from_args
    from mosaic.config import ConfigError, ProbeConfig

    assert RunConfig(out="x").probe.combine == "reliability"
    assert RunConfig.paper("x").probe.combine == ProbeConfig.paper().combine == "train-accuracy"
    with pytest.raises(ConfigError, match="probe.combine: 'votes' is not one of reliability, train-accuracy"):
        RunConfig.from_dict({**RunConfig(out="x").to_dict(), "probe": {"combine": "votes"}})
    with pytest.raises(ConfigError, match="probe.reliability_power must be in 0.0..64.0"):
        RunConfig.from_dict({**RunConfig(out="x").to_dict(), "probe": {"reliability_power": -1.0}})
    args = build_parser().parse_args(["train", "--out", "o", "--paper", "--combine", "reliability"])
    assert run_config_from_args(args, RunConfig(out="o")).probe.combine == "reliability"  # the flag after --paper


def test_paper_keeps_its_training_while_the_default_trains_less() -> None:
    from mosaic.cli import build_parser
    from mosaic.cli.options import run_config_from_args

    paper = run_config_from_args(build_parser().parse_args(["train", "--out", "o", "--paper"]), RunConfig(out="o"))
    assert (paper.probe.epochs, paper.probe.lr, paper.probe.batch_size) == (50, 1e-4, 10)
    assert (paper.train.epochs, paper.train.lr, paper.train.batch_size) == (50, 1e-4, 10)
    # both chosen on validation folds for issue 11's time budget (docs/experiments.md, "Less
    # training")
    default = RunConfig(out="x")
    assert (default.train.epochs, default.train.lr, default.probe.epochs) == (22, 3e-3, 15)


def test_what_the_probes_read_is_checked_and_paper_reads_the_unified_representation() -> None:
    from mosaic.cli import build_parser
    from mosaic.cli.options import run_config_from_args
    from mosaic.config import ConfigError, ProbeConfig

    assert RunConfig(out="x").probe.features == "fused"
    assert RunConfig.paper("x").probe.features == ProbeConfig.paper().features == "unified"
    with pytest.raises(ConfigError, match="probe.features: 'tokens' is not one of fused, unified"):
        RunConfig.from_dict({**RunConfig(out="x").to_dict(), "probe": {"features": "tokens"}})
    parse = build_parser().parse_args
    paper = run_config_from_args(parse(["train", "--out", "o", "--paper"]), RunConfig(out="o"))
    assert paper.probe.features == "unified"
    args = parse(["reproduce", "--out", "o", "--paper", "--probe-features", "fused"])
    assert run_config_from_args(args, RunConfig(out="o")).probe.features == "fused"  # the flag after --paper
    assert parse(["evaluate", "category", "--run", "r", "--probe-features", "unified"]).probe_features == "unified"
