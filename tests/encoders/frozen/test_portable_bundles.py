"""A bundle names its encoders by portable id + revision + weights hash, never a path: copied to
another folder and read with another copy of the Hub cache it gives the same representations; other
weights under the same id are refused naming both hashes."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from hf_models import COMMIT, hub_cache, tiny_clip

from mosaic.artifacts import ModelFormatError, export_model, load_model
from mosaic.config import ComputeConfig, DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.pipeline import train_run

COMMAND = ["bring me the heavy one"]


@pytest.fixture(scope="module")
def exported(hf_dirs, tmp_path_factory) -> dict:
    """A run on the synthetic robot whose camera is ``hf:org/tiny-clip`` and whose text encoder is
    the same repo's text tower, both read from a Hub-cache layout; exported."""
    tmp = tmp_path_factory.mktemp("portable")
    data = write_robot_dataset(tmp / "data", objects_per_category=2, trials=2, fps=5.0,
                               vision_encoder="hf:org/tiny-clip")
    train = TrainConfig(epochs=2, n_descriptions=2, text_encoder="hf:org/tiny-clip", model=ModelConfig(dim=16))
    cfg = RunConfig(out=str(tmp / "run"), dataset=DatasetConfig(layout="native", root=str(data),
                                                                cache_dir=str(tmp / "frozen")),
                    fusions=["attention"], behaviors=["squeeze"], train=train, text_cache=str(tmp / "text"),
                    compute=ComputeConfig(device="cpu", hub_cache=str(hf_dirs["hub"])), all_objects=True)
    train_run(cfg, progress=False)
    return {"bundle": export_model(cfg.out, tmp / "bundle"), "data": data, "tmp": tmp}


def _sha16(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def test_the_bundle_records_ids_revisions_and_hashes_never_a_path(exported, hf_dirs) -> None:
    bundle = exported["bundle"]
    top = json.loads((bundle / "bundle.json").read_text())
    unit = json.loads((bundle / "squeeze" / "config.json").read_text())
    clip_hash = _sha16(hf_dirs["clip"] / "model.safetensors")
    assert top["text_encoder"] == {"id": "hf:org/tiny-clip", "dim": 16, "options": {}, "weights_hash": clip_hash,
                                   "revision": COMMIT}
    camera = unit["frozen_encoders"]["camera"]
    assert (camera["id"], camera["revision"], camera["weights_hash"]) == ("hf:org/tiny-clip", COMMIT, clip_hash)
    for text in ((bundle / "bundle.json").read_text(), (bundle / "squeeze" / "config.json").read_text()):
        assert str(hf_dirs["hub"].parent) not in text and str(exported["tmp"]) not in text


def test_a_copied_bundle_with_another_copy_of_the_cache_gives_the_same_representations(exported, hf_dirs,
                                                                                     tmp_path) -> None:
    copy = tmp_path / "elsewhere" / "bundle"
    shutil.copytree(exported["bundle"], copy)
    other_hub = tmp_path / "other-home" / "hub"
    shutil.copytree(hf_dirs["hub"], other_hub, symlinks=True)
    here = load_model(exported["bundle"], hub_cache=hf_dirs["hub"])
    there = load_model(copy, hub_cache=other_hub)
    a = here.embed(exported["data"], cache_dir=tmp_path / "fa")["squeeze"]
    b = there.embed(exported["data"], cache_dir=tmp_path / "fb")["squeeze"]
    assert a.vectors.shape[0] > 0 and list(a.objects) == list(b.objects)
    np.testing.assert_allclose(a.vectors, b.vectors, atol=1e-6)
    qa = here.text_encoder(tmp_path / "ta").encode(COMMAND)
    np.testing.assert_allclose(qa, there.text_encoder(tmp_path / "tb").encode(COMMAND), atol=1e-6)
    local = load_model(copy, encoder_paths={"hf:org/tiny-clip": hf_dirs["clip"]})  # a plain local copy
    np.testing.assert_allclose(local.text_encoder(tmp_path / "tc").encode(COMMAND), qa, atol=1e-6)


def test_other_weights_under_the_same_id_are_refused_naming_both_hashes(exported, hf_dirs, tmp_path) -> None:
    other = tiny_clip(tmp_path / "clip-retrained", seed=1)
    bad_hub = tmp_path / "bad-home" / "hub"
    hub_cache(bad_hub, "org/tiny-clip", other, COMMIT)
    want, got = _sha16(hf_dirs["clip"] / "model.safetensors"), _sha16(other / "model.safetensors")
    model = load_model(exported["bundle"], hub_cache=bad_hub)
    with pytest.raises(ModelFormatError, match=f"text_encoder hf:org/tiny-clip .*weights {got}.*weights {want}"):
        model.text_encoder(tmp_path / "t")
    with pytest.raises(ModelFormatError, match=f"frozen encoder hf:org/tiny-clip .*weights {got}.*weights {want}"):
        model.embed(exported["data"], cache_dir=tmp_path / "f")
    with pytest.raises(FileNotFoundError, match=r"encoder hf:org/tiny-clip of the model is not found.*encoder_paths"):
        load_model(exported["bundle"], hub_cache=tmp_path / "empty").text_encoder(tmp_path / "t2")


def test_a_local_folder_option_never_enters_the_bundle_and_is_given_back_at_load_time(tmp_path) -> None:
    from mosaic.artifacts.export import portable_encoder
    from mosaic.artifacts.model import EncoderSources

    class Local:
        id, weights_hash = "sentence-transformers", "abcdef0123456789"

    doc = portable_encoder("sentence-transformers", Local(), {"path": str(tmp_path / "st-model"), "batch_size": 8})
    assert doc == {"id": "sentence-transformers", "options": {"batch_size": 8}, "weights_hash": "abcdef0123456789"}
    sources = EncoderSources({"sentence-transformers": tmp_path / "copy"})
    assert sources.options(doc) == {"batch_size": 8, "path": str(tmp_path / "copy")}
    assert EncoderSources({}).options(doc) == {"batch_size": 8}
