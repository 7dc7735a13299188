"""Each dataset adapter end to end on a small dataset written by the format's own library (h5py,
rosbags' writer): robomimic- and ALOHA-style HDF5, a ROS 2 bag in sqlite3 storage (raw Image
frames, trials as time windows) and MCAP files (PNG CompressedImage frames, trials marked by String
messages; plain ``.mcap`` files without their rosbag2 folders). Through the CLI: data check, train
(both fusions), export; then category and fetch above chance, the model reloaded and
``Model.embed`` on a new object's recordings in the same format."""

from __future__ import annotations

import lab_files as lf
import numpy as np
import pytest
from fakes import FAKES, fake_encoders_registered, ok

from mosaic import load_model
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch

VISION = FAKES["vision_encoder"]
WRITERS = {
    "hdf5-robomimic": ("hdf5", lf.write_robomimic, {}),
    "hdf5-aloha": ("hdf5", lf.write_aloha, {}),
    "rosbag-sqlite3": ("rosbag", lf.write_rosbags, {"storage": "sqlite3"}),
    "mcap-markers": ("rosbag", lf.write_rosbags, {"storage": "mcap", "markers": True, "compressed": True,
                                                   "plain_mcap": True}),
}




@pytest.fixture(scope="module")
def fakes():
    with fake_encoders_registered():
        yield


@pytest.fixture(scope="module", params=list(WRITERS))
def trained(request, tmp_path_factory, fakes) -> dict:
    layout, write, kw = WRITERS[request.param]
    tmp = tmp_path_factory.mktemp(request.param)
    data = write(tmp / "data", VISION, **kw)
    new = write(tmp / "new", VISION, names={"sponge_9": "sponge", "brick_9": "brick"}, catalog=False, seed=7, **kw)
    checked = ok("data", "check", "--dataset", layout, "--data", data)
    run = tmp / "run"
    ok("train", "--dataset", layout, "--data", data, "--out", run, "--epochs", 40, "--folds", 0,
       "--fusion", "attention,concat", "--dim", 16, "--descriptions", 3, "--commands-per-fold", 10, "--workers", 1,
       "--set", "train.model.encoder_options={wrench: {width: 4}}")
    ok("export", run, "--out", tmp / "model")
    return {"layout": layout, "data": data, "new": new, "run": run, "model": tmp / "model", "check": checked}


def test_data_check_reports_every_trial_usable(trained) -> None:
    assert "totals: 48 of 48 trials usable" in trained["check"]
    if trained["layout"] == "rosbag":  # the rates the header stamps give, against the declared ones
        assert "wrench: declared 50 Hz, found 50 Hz, 0 dropped" in trained["check"]


def test_both_fusions_beat_chance_on_category_and_fetch(trained) -> None:
    category = {(r["method"], r["behavior"]): r["mean"] for r in evaluate_category(trained["run"], ["linear"])}
    fetch = {(r["method"], r["condition"], r["level"]): r["target"] for r in evaluate_fetch(trained["run"])
             if r["wording"] == "original"}
    for method in ("mosaic", "mosaic-w/o-sa"):
        assert category[(method, "squeeze")] >= 50.0, category  # chance: 25 % (4 categories); squeeze sees colour
        assert fetch[(method, "interactive", "L1")] > 55.0, fetch  # chance: 50 %


def test_the_exported_model_embeds_a_new_object_in_the_same_format(trained) -> None:
    model = load_model(trained["model"])
    assert model.doc["recordings"]["layout"] == trained["layout"]
    out = model.embed(trained["new"], cache_dir=trained["new"].parent / "cache")
    assert sorted(out) == ["slide", "squeeze"]
    for e in out.values():
        assert sorted(set(e.objects.tolist())) == ["brick_9", "sponge_9"] and len(e.objects) == 4
        assert e.vectors.shape[0] == 4 and np.allclose(np.linalg.norm(e.vectors, axis=1), 1, atol=1e-4)
