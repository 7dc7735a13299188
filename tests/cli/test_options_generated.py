"""Every option is defined once, by its config field: the flags and their help are generated from
the fields, every option is reachable from the command line, ``--paper`` is one preset file, and the
settings apply in the documented order (defaults, ``--paper``, ``--config``, flags, ``--set``)."""

from __future__ import annotations

import argparse
import dataclasses
from importlib import resources
from typing import Any

import pytest
import yaml

from mosaic.cli import build_parser, main
from mosaic.cli.options import _base, choices_of, run_config_from_args, run_flags, shown_default
from mosaic.cli.train import TRAIN_DEFAULTS
from mosaic.config import RunConfig, TrainConfig, field_default, option_fields

#: options whose value the generic rule below cannot pick (a list of names, a device, a folder)
SPECIAL: dict[str, Any] = {"folds": [1], "behaviors": ["tap"], "fusions": ["concat"], "probes": ["linear"],
                           "compute.device": "cpu", "dataset.transforms": {"color": "l1"},
                           "dataset.modalities": ["surf"], "train.model.encoder_options": {"haptic": {"width": 8}},
                           "log": ["tensorboard:tb"]}
#: flags whose text is not the value written out
FLAG_TEXT: dict[str, tuple[str, Any]] = {"--transforms": ("color=l1", {"color": "l1"}), "--folds": ("0,2", "0,2"),
                                         "--behaviors": ("tap,push", "tap,push"), "--fusion": ("concat", ["concat"]),
                                         "--modalities": ("surf,audio", ["surf", "audio"]),
                                         "--log": ("tensorboard:tb,wandb", ["tensorboard:tb", "wandb"])}


def _parse(*argv: str, command: str = "train") -> RunConfig:
    args = build_parser().parse_args([command, "--out", "o", *argv])
    return run_config_from_args(args, RunConfig(out="o", **TRAIN_DEFAULTS))


def _get(cfg: Any, path: str) -> Any:
    for key in path.split("."):
        cfg = cfg[key] if isinstance(cfg, dict) else getattr(cfg, key)
    return cfg


def _other_value(path: str, f: dataclasses.Field, hint: Any) -> Any:
    """A valid value of the option other than its default."""
    meta, default = f.metadata, field_default(f)
    if path in SPECIAL:
        return SPECIAL[path]
    if choices_of(meta):
        return next(c for c in choices_of(meta) if c != default)
    base = _base(hint)
    if base is bool:
        return not default
    if base is int:
        return default + 1 if meta.get("high") is None or default < meta["high"] else meta["low"]
    if base is float:
        return (meta["low"] + meta["high"]) / 2 if "high" in meta else default + 0.5
    if base is str:
        return "somewhere"
    return {"key": "value"}  # a mapping option


def _yaml(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True).split("\n...")[0].strip()


def _train_parser() -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["train"]


def test_every_option_is_reachable_with_set() -> None:
    paths = [p for p, _f, _h in option_fields(RunConfig)]
    assert len(paths) > 60 and "train.model.modality_dropout" in paths
    for path, f, hint in option_fields(RunConfig):
        if path == "out":
            assert _parse().out == "o"  # --out
            continue
        value = _other_value(path, f, hint)
        assert value != field_default(f), path
        cfg = _parse("--set", f"{path}={_yaml(value)}")
        assert _get(cfg, path) == value, path


def test_every_flag_sets_the_options_it_names() -> None:
    fields = {p: (f, h) for p, f, h in option_fields(RunConfig)}
    flags = run_flags()
    assert {"--epochs", "--lr", "--dim", "--data", "--dataset", "--fusion", "--folds", "--behaviors", "--seed",
            "--centre", "--text-encoder-path", "--haptic-encoder", "--haptic-width", "--device", "--engine",
            "--workers"} <= set(flags)
    assert flags["--seed"].paths == ("train.seed", "probe.seed", "fetch_seed")
    for name, flag in flags.items():
        if name in FLAG_TEXT:
            text, value = FLAG_TEXT[name]
        elif flag.key:
            value = 8 if flag.hint is int else "resnet18"
            text = str(value)
        else:
            value = _other_value(flag.paths[0], *fields[flag.paths[0]])
            text = value if isinstance(value, str) else _yaml(value)
        argv = [f"--{'no-' if value is False else ''}{name[2:]}"] if isinstance(value, bool) else [name, text]
        cfg = _parse(*argv)
        assert all(_get(cfg, p) == value for p in flag.paths), (name, [_get(cfg, p) for p in flag.paths])


def test_every_flag_help_shows_the_dataclass_default() -> None:
    helps = {s: a.help for a in _train_parser()._actions for s in a.option_strings}
    for name, flag in run_flags().items():
        assert f"(default: {shown_default(flag, TRAIN_DEFAULTS)})" in helps[name], name
        default, meta = field_default(flag.field), flag.field.metadata
        if isinstance(default, (int, float, str)) and not isinstance(default, bool) and "shown" not in meta:
            assert f"(default: {default})" in helps[name] or flag.paths[0] in TRAIN_DEFAULTS, name


def _train_help(capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_train_help_shows_the_defaults_of_the_dataclasses(capsys, monkeypatch) -> None:
    text = _train_help(capsys)
    assert "--epochs EPOCHS passes over the training rows (fewer with early stopping) (default: 22)" in text
    assert "--lr LR AdamW learning rate (default: 0.003)" in text
    assert "(default: attention)" in text  # mosaic train's own: one fusion
    assert "--folds FOLDS object folds to train, e.g. 0,1 (default: all of the dataset's)" in text
    for cy101 in ("all 5", "all 10", "9 behaviors"):
        assert cy101 not in text
    monkeypatch.setattr(TrainConfig.__dataclass_fields__["epochs"], "default", 7)
    assert "(fewer with early stopping) (default: 7)" in _train_help(capsys)


def test_paper_is_the_preset_file() -> None:
    doc = yaml.safe_load((resources.files("mosaic.presets") / "paper.yaml").read_text())
    assert doc == {
        "train": {"model": {"dim": 512, "hidden": 512}, "epochs": 50, "batch_size": 10, "lr": 1e-4,
                  "weight_decay": 0.0, "loss": "infonce", "descriptions_recipe": "paper", "n_descriptions": 100,
                  "stack_behaviors": False},
        "probe": {"kind": "mlp", "hidden": 256, "epochs": 50, "lr": 1e-4, "batch_size": 10,
                  "combine": "train-accuracy", "features": "unified"},
        "fetch_centre": False, "fetch_scorer": "sum", "policy": "all", "dataset": {"transforms": {}}}
    paper = _parse("--paper")
    for path, value in _leaves(doc):
        assert _get(paper, path) == value, path
    assert dataclasses.replace(paper, fusions=RunConfig(out="o").fusions) == RunConfig.paper("o")
    assert TrainConfig.paper() == RunConfig.paper("").train


def _leaves(doc: dict, where: str = "") -> list[tuple[str, Any]]:
    """``(dotted path, value)`` of a config document's options."""
    out = []
    for k, v in doc.items():
        path = f"{where}.{k}" if where else k
        out += _leaves(v, path) if isinstance(v, dict) and v else [(path, v)]
    return out


def test_precedence_defaults_then_paper_then_config_then_flags_then_set(tmp_path) -> None:
    file = tmp_path / "c.yaml"
    file.write_text("train:\n  epochs: 7\nprobe:\n  epochs: 9\n")
    cfg = _parse("--paper", "--config", str(file))
    assert (cfg.train.epochs, cfg.train.lr, cfg.train.batch_size) == (7, 1e-4, 10)  # the file over the preset
    assert (cfg.probe.epochs, cfg.probe.lr) == (9, 1e-4)  # merged key by key
    assert _parse("--paper", "--epochs", "3").train.epochs == 3
    assert _parse("--paper", "--config", str(file), "--epochs", "3").train.epochs == 3
    assert _parse("--epochs", "3", "--set", "train.epochs=4").train.epochs == 4
    assert _parse("--config", str(file)).fusions == ["attention"]  # the command's default, not named by the file


def test_set_values_are_yaml_checked_by_validation(capsys) -> None:
    cfg = _parse("--set", "train.model.modality_dropout=0.3", "--set", "train.lr=1e-3",
                 "--set", "dataset.modalities=[surf, audio]", "--set", "train.model.encoders.haptic=resnet18")
    assert (cfg.train.model.modality_dropout, cfg.train.lr, cfg.dataset.modalities) == (0.3, 1e-3, ["surf", "audio"])
    assert cfg.train.model.encoders == {"haptic": "resnet18"}
    assert _parse("--set", "train.text_encoder_options.path=2024").train.text_encoder_options == {"path": 2024}
    assert _parse("--set", "dataset.root=2024").dataset.root == "2024"  # a number given to a text option
    for setting, message in [("train.nope=1", "unknown option train.nope"),
                             ("train.model.modality_dropout=high", "train.model.modality_dropout must be a finite "
                                                                   "number, got 'high'"),
                             ("train.stack_behaviors=maybe", "train.stack_behaviors must be true or false"),
                             ("folds=[x]", "folds must be a list of integers or a string")]:
        assert main(["train", "--out", "o", "--set", setting]) == 2
        assert message in capsys.readouterr().err, setting
    with pytest.raises(SystemExit):
        _parse("--set", "train.epochs")
    assert "expected PATH=VALUE" in capsys.readouterr().err


def test_folds_and_behaviors_default_to_all_of_the_datasets() -> None:
    from mosaic.catalog import BEHAVIORS, kfold_splits, load_catalog
    from mosaic.pipeline import for_dataset

    cy101 = load_catalog()
    cfg = for_dataset(RunConfig(out="o"), cy101)
    assert (cfg.folds, cfg.behaviors) == ([0, 1, 2, 3, 4], list(BEHAVIORS))  # a CY101 run's config.json as before
    other = dataclasses.replace(cy101, behaviors={"squeeze": "squeeze", "slide": "slide"}, interactive=("squeeze",),
                                splits=kfold_splits(cy101, 4), name="robot")
    cfg = for_dataset(_parse("--behaviors", "interactive"), other)
    assert (cfg.folds, cfg.behaviors) == ([0, 1, 2, 3], ["squeeze"])
    assert for_dataset(_parse("--folds", "1,3", "--behaviors", "slide"), other).folds == [1, 3]
    with pytest.raises(ValueError, match="fold 4 out of range 0..3"):
        for_dataset(_parse("--folds", "4"), other)
