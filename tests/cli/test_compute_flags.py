"""``--device``, ``--half``, ``--engine``, ``--ray-address`` reach ``RunConfig.compute`` through the
one path."""

from __future__ import annotations

import argparse

import pytest

from mosaic.cli.options import add_train_args, run_config_from_args
from mosaic.config import RunConfig


def _parse(*flags: str) -> RunConfig:
    p = argparse.ArgumentParser()
    add_train_args(p, fusion=True)
    return run_config_from_args(p.parse_args(list(flags)), RunConfig(out="RUN"))


def test_compute_flags_set_the_compute_config() -> None:
    cfg = _parse("--device", "cuda:1", "--half", "--engine", "ray", "--ray-address", "10.0.0.1:6379")
    assert (cfg.compute.device, cfg.compute.half, cfg.compute.engine, cfg.compute.ray_address) == (
        "cuda:1", True, "ray", "10.0.0.1:6379")
    plain = _parse()
    assert (plain.compute.device, plain.compute.half, plain.compute.engine) == ("auto", False, "local")


def test_a_bad_device_is_refused_by_the_parser(capsys) -> None:
    with pytest.raises(SystemExit):
        _parse("--device", "gpu0")
    assert "gpu0" in capsys.readouterr().err


def test_compute_round_trips_through_config_json() -> None:
    cfg = _parse("--device", "cpu", "--engine", "ray")
    assert RunConfig.from_dict(cfg.to_dict()).compute == cfg.compute
    assert RunConfig.from_dict({"out": "R"}).compute.device == "auto"  # a config.json from before: defaults
