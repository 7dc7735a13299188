"""``mosaic train --vision-encoder hf:DIR --audio-encoder hf:org/name --text-encoder hf:DIR`` on
synthetic raw data, the Hub ids read from a Hub-cache layout; training and fetch leave the
process environment as they found it."""

from __future__ import annotations

import json
import os

import torch

from mosaic.cli import main
from mosaic.data.synthetic.synthesize import SynthConfig, choose_objects, synthesize
from mosaic.rundir import RunDir
from mosaic.tasks.fetch import evaluate_fetch

SMALL = SynthConfig(width=32, height=24, time_scale=0.05, audio_rate=8000, haptic_rate=500, seed=0, texts=3)


def test_train_and_fetch_with_encoders_named_by_hub_id(hf_dirs, tmp_path) -> None:
    data, run = tmp_path / "data", tmp_path / "run"
    synthesize(data, "binary", choose_objects(10), ["look", "shake"], SMALL, progress=False)
    torch.optim.SGD([torch.zeros(1, requires_grad=True)])  # torch's first optimizer sets TORCHINDUCTOR_CACHE_DIR
    before = dict(os.environ)
    rc = main(["train", "--dataset", "binary", "--data", str(data), "--out", str(run),
               "--vision-encoder", f"hf:{hf_dirs['clip']}", "--audio-encoder", "hf:org/tiny-clap",
               "--text-encoder", f"hf:{hf_dirs['clip']}", "--hub-cache", str(hf_dirs["hub"]),
               "--folds", "0", "--behaviors", "look,shake", "--epochs", "1", "--descriptions", "2", "--dim", "16",
               "--commands-per-fold", "2", "--command-seeds", "1", "--workers", "1",
               "--set", f"text_cache={tmp_path / 'text'}", "--set", f"dataset.cache_dir={tmp_path / 'frozen'}"])
    assert rc == 0
    info = RunDir(run).unit_info("mosaic", 0, "shake")
    shapes = dict(info.input_shapes)
    assert (16,) in [tuple(s) for s in shapes.values()]  # CLIP's and CLAP's 16-d projections are the inputs
    config = json.loads((run / "config.json").read_text())["config"]
    assert config["dataset"]["audio_encoder"] == "hf:org/tiny-clap"
    assert config["compute"]["hub_cache"] == str(hf_dirs["hub"]) and config["compute"]["allow_download"] is False
    rows = evaluate_fetch(str(run))
    assert rows and {r["condition"] for r in rows} >= {"look"}
    assert dict(os.environ) == before, set(os.environ.items()) ^ set(before.items())
