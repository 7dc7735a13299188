"""The Tatiya 2019 baseline from the CLI on a small synthetic CY101 (3 categories): above chance,
run directory."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mosaic.baselines.tatiya import TatiyaNet, _spectrogram, run_tatiya2019
from mosaic.cli import main
from mosaic.data.synthetic.synthesize import SynthConfig, choose_objects, synthesize
from mosaic.io import read_json


@pytest.fixture(scope="module")
def three_categories(tmp_path_factory):
    root = tmp_path_factory.mktemp("tatiya-data")
    synthesize(root, "binary", choose_objects(15), ["look", "lift_slow"],
               SynthConfig(width=32, height=24, time_scale=0.05, seed=0), progress=False)
    return root


def test_cli_run_beats_chance_and_writes_the_run_directory(three_categories, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    rc = main(["baseline", "tatiya2019", "--dataset", "binary", "--data", str(three_categories), "--out", str(out),
               "--folds", "0", "--epochs", "8", "--json"])
    assert rc == 0
    rows = {r["behavior"]: r for r in json.loads(capsys.readouterr().out)["category"]}
    assert set(rows) == {"look", "lift_slow", "all"} and all(r["method"] == "tatiya2019" for r in rows.values())
    assert rows["all"]["mean"] > 100 / 3 + 15, rows  # chance: one of three categories
    assert read_json(out / "results" / "category.json") == list(rows.values())
    assert read_json(out / "config.json")["config"]["network"]["epochs"] == 8
    assert (out / "tables.md").read_text().startswith("# Tatiya et al. (2019)")


def test_features_layout_is_refused_with_a_clear_error(tmp_path, capsys) -> None:
    # every recordings layout is taken (a plugin's too), so the choice is checked against the registry's
    assert main(["baseline", "tatiya2019", "--dataset", "features", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "reads raw recordings (binary, hdf5, lerobot, native, raw, rosbag), not 'features'" in err
    with pytest.raises(ValueError, match="reads raw recordings"):
        run_tatiya2019("features", tmp_path, tmp_path / "r")


def test_network_shapes_and_spectrogram() -> None:
    net = TatiyaNet({"vision": (8, 3, 32, 32), "audio": (1, 32, 32), "haptic": (7, 64)}, 20, width=4)
    out = net({"vision": torch.randn(2, 8, 3, 32, 32), "audio": torch.randn(2, 1, 32, 32),
               "haptic": torch.randn(2, 7, 64)})
    assert out.shape == (2, 20)
    tone = np.sin(2 * np.pi * 4000 * np.arange(8000) / 16000)
    spec = _spectrogram(tone, 32)
    assert spec.shape == (32, 32) and spec.mean(1).argmax() in (15, 16)  # 4 kHz of 8 kHz Nyquist: mid band
