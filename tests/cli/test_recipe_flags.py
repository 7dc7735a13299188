"""The winning design is the default; ``--paper`` still selects the paper's recipe, loss and plain
fetch."""

from __future__ import annotations

import pytest

from mosaic.cli import build_parser
from mosaic.cli.options import run_config_from_args
from mosaic.config import RunConfig, TrainConfig


def _cfg(*argv: str) -> RunConfig:
    return run_config_from_args(build_parser().parse_args(["train", "--out", "o", *argv]), RunConfig(out="o"))


def test_defaults_are_factored_cat2_multi_positive_centred() -> None:
    cfg = _cfg()
    assert (cfg.train.descriptions_recipe, cfg.train.loss, cfg.fetch_centre, cfg.command_seeds) == (
        "factored-cat2", "multi-positive", True, 3)


def test_paper_selects_the_paper_recipe_infonce_and_no_centring() -> None:
    cfg = _cfg("--paper")
    assert (cfg.train.descriptions_recipe, cfg.train.loss, cfg.fetch_centre) == ("paper", "infonce", False)
    assert TrainConfig.paper().descriptions_recipe == "paper" and not RunConfig.paper("o").fetch_centre
    cfg = _cfg("--paper", "--descriptions-recipe", "factored", "--centre", "--command-seeds", "1")
    assert (cfg.train.descriptions_recipe, cfg.fetch_centre, cfg.command_seeds) == ("factored", True, 1)
    assert _cfg("--no-centre").fetch_centre is False


def test_recipe_choices_come_from_the_registry(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--out", "o", "--descriptions-recipe", "nope"])
    assert "factored-cat2" in capsys.readouterr().err


def test_text_encoder_path_flag() -> None:
    cfg = _cfg("--text-encoder", "sentence-transformers", "--text-encoder-path", "/m")
    assert (cfg.train.text_encoder, cfg.train.text_encoder_options) == ("sentence-transformers", {"path": "/m"})


def test_transforms_flag_and_paper_raw_features(capsys: pytest.CaptureFixture) -> None:
    assert _cfg().dataset.transforms is None  # the layout's default, written out when the run starts
    assert _cfg("--paper").dataset.transforms == {}  # the paper's recipe sees the raw feature values
    assert _cfg("--transforms", "color=l1, surf=log1p").dataset.transforms == {"color": "l1", "surf": "log1p"}
    assert _cfg("--transforms", "none").dataset.transforms == {}
    assert _cfg("--paper", "--transforms", "color=hellinger").dataset.transforms == {"color": "hellinger"}
    for bad in ("color", "color=sqrtt", "=hellinger"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["train", "--out", "o", "--transforms", bad])
        assert "expected MODALITY=TRANSFORM with a transform in colour-marginals, hellinger" in capsys.readouterr().err
