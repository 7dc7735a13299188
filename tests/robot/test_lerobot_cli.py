"""Issue 34's ``lerobot`` layout end to end through the CLI: a LeRobot v3.0 dataset (episodes packed in
shared files, the episodes' objects, behaviors and trials in metadata columns) trains both fusions,
category and fetch beat chance, the model exports and reloads and embeds new episodes of a v2.1
dataset; v2.1 and v3.0 of the same recordings read alike; mapping defects are named before
anything runs.

The datasets are written with pyarrow and PyAV following LeRobot's published format
(``mosaic.data.synthetic.lerobot``): the ``lerobot`` package cannot be installed beside mosaic's
torch. The frozen frame encoder is the tests' fake (no weights). """

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from fakes import fake_encoders_registered, load_fake, ok

import mosaic
from mosaic.data.layouts.lerobot import LeRobotDataset
from mosaic.data.layouts.spec import SpecError
from mosaic.data.loading import check_dataset
from mosaic.data.synthetic.lerobot import write_lerobot_dataset


@pytest.fixture(scope="module")
def fakes_registered():
    with fake_encoders_registered():
        yield


@pytest.fixture(scope="module")
def run(tmp_path_factory, fakes_registered) -> dict:
    tmp = tmp_path_factory.mktemp("lerobot")
    data = write_lerobot_dataset(tmp / "v30", "v3.0", objects_per_category=3, trials=3,
                                 vision_encoder="raw-fake-vision", by_columns=True)
    assert (data / "videos" / "observation.images.wrist" / "chunk-000" / "file-000.mp4").is_file()
    cfg = tmp / "cfg.yaml"
    cfg.write_text(yaml.safe_dump({"fusions": ["attention", "concat"], "command_seeds": 1, "commands_per_fold": 10,
                                   "probes": ["linear"], "dataset": {"cache_dir": str(tmp / "frozen")},
                                   "train": {"model": {"dim": 32, "hidden": 64,
                                                       "encoder_options": {"wrench": {"width": 8}}}}}))
    out = tmp / "run"
    ok("train", "--dataset", "lerobot", "--data", data, "--out", out, "--epochs", 15, "--config", cfg,
       "--workers", 1)
    ok("evaluate", "category", "--run", out)
    ok("evaluate", "fetch", "--run", out)
    return {"tmp": tmp, "data": data, "run": out}


def test_lerobot_trains_both_fusions_above_chance(run) -> None:
    category = {(r["method"], r["behavior"]): r["mean"]
                for r in json.loads((run["run"] / "results" / "category.json").read_text())}
    fetch = {(r["method"], r["condition"], r["level"]): r["target"]
             for r in json.loads((run["run"] / "results" / "fetch.json").read_text()) if r["wording"] == "original"}
    print(category, fetch)
    for method in ("mosaic", "mosaic-w/o-sa"):
        assert category[(method, "all")] > 40.0  # chance: 25 %
        assert fetch[(method, "interactive", "L1")] > 60.0  # chance: 50 %


def test_data_check_reports_the_lerobot_recordings(run) -> None:
    out = ok("data", "check", "--dataset", "lerobot", "--data", run["data"])
    assert "squeeze: 36 of 36 trials usable" in out and "slide: 36 of 36 trials usable" in out
    assert "at 30/s declared, 30/s found, 0 dropped frames" in out


def test_the_exported_model_embeds_new_episodes(run) -> None:
    tmp = run["tmp"]
    ok("export", run["run"], "--out", tmp / "model")
    new = write_lerobot_dataset(tmp / "new", "v2.1", objects_per_category=1, trials=1, seed=9,
                                vision_encoder="raw-fake-vision")
    model = mosaic.load_model(tmp / "model")
    emb = model.embed(new, cache_dir=tmp / "frozen-new")
    assert set(emb) == {"squeeze", "slide"} and len(emb["squeeze"].objects) == 4
    ranking = mosaic.fetch("bring an object that is heavy", emb, model, text_cache=tmp / "text")
    assert len(ranking) == 4


def test_v21_and_v30_of_the_same_recordings_read_alike(tmp_path, fakes_registered) -> None:
    kw = {"objects_per_category": 2, "trials": 1, "vision_encoder": "raw-fake-vision"}
    a = load_fake("lerobot", write_lerobot_dataset(tmp_path / "a", "v2.1", **kw), cache_dir=tmp_path / "ca")
    b = load_fake("lerobot", write_lerobot_dataset(tmp_path / "b", "v3.0", **kw), cache_dir=tmp_path / "cb")
    for beh in ("squeeze", "slide"):
        for m, x in a[beh].modalities.items():
            assert x.shape == b[beh].modalities[m].shape and np.abs(x - b[beh].modalities[m]).max() < 0.02


def test_mapping_defects_are_named_with_file_episode_and_key(tmp_path) -> None:
    root = write_lerobot_dataset(tmp_path / "d", "v2.1", objects_per_category=2, trials=1,
                                 vision_encoder="raw-fake-vision")
    path = root / "mosaic_lerobot.json"
    mapping = json.loads(path.read_text())
    del mapping["episodes"]["3"]
    mapping["episodes"]["99"] = {"object": "mug_1", "behavior": "slide", "trial": 5}
    mapping["modalities"]["wrist"]["key"] = "observation.images.top"
    path.write_text(json.dumps(mapping))
    with pytest.raises(SpecError) as e:
        LeRobotDataset(root)
    msg = str(e.value)
    assert f"{path}: 3 defect(s) in the mapping" in msg
    assert f"episode 3 of {root / 'meta' / 'episodes.jsonl'} is not in the mapping" in msg
    assert f"episodes.99: no episode 99 in {root / 'meta' / 'episodes.jsonl'}" in msg
    assert "modalities.wrist.key: 'observation.images.top' is not a feature of" in msg
    report, rc = check_dataset("lerobot", root)  # data check says it too, no traceback
    assert rc == 1 and "episode 3 of" in report["error"]
