"""Issue 34: the same small robot dataset written as ``.npz`` trials and as file trials (H.264 MP4
camera, 16-bit WAV microphone, CSV wrench) trains to category and fetch results within a few points
of each other through the CLI (compression is the only difference), and an exported model embeds a
new folder of file trials.

The frozen frame and audio encoders are the tests' fakes (no weights), named in the spec. """

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from fakes import fake_encoders_registered, ok

import mosaic
from mosaic.data.layouts.native import METADATA
from mosaic.data.synthetic.robot import write_robot_dataset

KW = {"objects_per_category": 3, "trials": 4, "vision_encoder": "raw-fake-vision", "mic": True,
      "audio_encoder": "raw-fake-audio"}




@pytest.fixture(scope="module")
def fakes_registered():
    with fake_encoders_registered():
        yield


def _train(tmp: Path, name: str, data: Path) -> tuple[Path, dict]:
    cfg = tmp / "cfg.yaml"
    cfg.write_text(yaml.safe_dump({"command_seeds": 1, "commands_per_fold": 10, "probes": ["linear"],
                                   "dataset": {"cache_dir": str(tmp / "frozen")},
                                   "train": {"model": {"dim": 32, "hidden": 64,
                                                       "encoder_options": {"wrench": {"width": 8}}}}}))
    run = tmp / f"run-{name}"
    ok("train", "--dataset", "native", "--data", data, "--out", run, "--epochs", 15, "--config", cfg, "--workers", 1)
    ok("evaluate", "category", "--run", run)
    ok("evaluate", "fetch", "--run", run)
    category = {(r["method"], r["behavior"]): r["mean"]
                for r in json.loads((run / "results" / "category.json").read_text())}
    fetch = {(r["method"], r["condition"], r["level"]): r["target"]
             for r in json.loads((run / "results" / "fetch.json").read_text()) if r["wording"] == "original"}
    return run, {"category": category, "fetch": fetch}


@pytest.fixture(scope="module")
def runs(tmp_path_factory, fakes_registered) -> dict:
    tmp = tmp_path_factory.mktemp("files-cli")
    npz = write_robot_dataset(tmp / "npz", **KW)
    files = write_robot_dataset(tmp / "files", files=True, **KW)
    assert not list(files.rglob("*.npz")) and len(list(files.rglob("camera.mp4"))) == 48
    out = {"tmp": tmp}
    for name, data in (("npz", npz), ("files", files)):
        out[name] = _train(tmp, name, data)
    return out


def test_npz_and_file_trials_give_the_same_results_within_a_few_points(runs) -> None:
    (_, a), (_, b) = runs["npz"], runs["files"]
    print("npz", a, "\nfiles", b)
    assert a["category"].keys() == b["category"].keys() and a["fetch"].keys() == b["fetch"].keys()
    for k, v in a["category"].items():
        assert abs(v - b["category"][k]) <= 8.0, (k, v, b["category"][k])
    for k, v in a["fetch"].items():
        assert abs(v - b["fetch"][k]) <= 8.0, (k, v, b["fetch"][k])
    assert b["category"][("mosaic", "all")] > 50.0  # chance 25 %


def test_an_exported_model_embeds_a_new_folder_of_file_trials(runs) -> None:
    tmp = runs["tmp"]
    model_dir = tmp / "model"
    ok("export", runs["files"][0], "--out", model_dir)
    new = write_robot_dataset(tmp / "new", objects_per_category=1, trials=2, seed=7, files=True, **{
        k: v for k, v in KW.items() if k not in ("objects_per_category", "trials")})
    (new / METADATA).unlink()  # read by the trained dataset's recording spec
    model = mosaic.load_model(model_dir)
    emb = model.embed(new, cache_dir=tmp / "frozen-new")
    assert set(emb) == {"squeeze", "slide"}
    assert sorted(set(emb["squeeze"].objects.tolist())) == ["brick_1", "marble_1", "mug_1", "sponge_1"]
    assert emb["squeeze"].vectors.shape[0] == 8 and emb["squeeze"].vectors.shape[1] == model.text["dim"]
    ranking = mosaic.fetch("bring an object that is heavy", emb, model, text_cache=tmp / "text")
    assert {r["object"] for r in ranking} == {"brick_1", "marble_1", "mug_1", "sponge_1"}
