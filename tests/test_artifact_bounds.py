"""A model folder's sizes are checked against its weights' safetensors header before any model is
built: a 41 kB ``config.json`` saying ``"dim": 20000`` took 9.8 GB before "does not fit", larger
sizes 17 GB-563 TB, and ``timing.avg_frames: 1e12`` tried 7 TiB. Every case here is a one-line
ModelFormatError naming the file and field; no model is built for real before its sizes are checked
(the guard below fails the test where one would be)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from mosaic.artifacts import VERSION, ModelFormatError, UnitModel, load_model
from mosaic.catalog import load_catalog
from mosaic.config import ModelConfig
from mosaic.models.mosaic import MosaicModel

SHAPES = {"feat": [12], "wrench": [40, 6]}
MODEL = {"dim": 16, "hidden": 24, "fusion": "attention", "fusion_options": {"heads": 2}}
TIMING = {"avg_frames": 20.0, "avg_audio_samples": None, "audio_rate": 44100, "video_fps": 10.0, "haptic_hz": 50.0,
          "source_fps": 10.0}


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    """A bundle of one unit ``squeeze`` (a feature vector and a time series), written as export
    writes it."""
    root = tmp_path_factory.mktemp("bundle")
    model = MosaicModel({m: tuple(s) for m, s in SHAPES.items()}, 8, ModelConfig(**MODEL))
    (root / "squeeze").mkdir()
    save_file(model.state_dict(), str(root / "squeeze" / "model.safetensors"))
    (root / "squeeze" / "config.json").write_text(json.dumps(_config()))
    (root / "bundle.json").write_text(json.dumps({
        "format": "mosaic-model", "version": VERSION, "method": "mosaic", "fold": 0, "behaviors": ["squeeze"],
        "text_encoder": {"id": "minilm", "dim": 8}, "catalog": load_catalog().to_json()}))
    return root


def _config(**changes) -> dict:
    doc = {"format": "mosaic-model", "version": VERSION, "method": "mosaic", "fold": 0, "behavior": "squeeze",
           "modalities": list(SHAPES),
           "input_shapes": SHAPES, "input_transforms": {}, "model": MODEL, "timing": TIMING,
           "standardisation": {m: {"mean": [0.0] * s[-1], "std": [1.0] * s[-1]} for m, s in SHAPES.items()},
           "text_encoder": {"id": "minilm", "dim": 8}}
    for path, value in changes.items():
        node = doc
        *parents, leaf = path.split(".")
        for p in parents:
            node[p] = node = dict(node[p])
        node[leaf] = value
    return doc


@pytest.fixture
def no_real_build(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail where a MosaicModel would be built outside the meta device (allocating what its config
    says)."""
    init = MosaicModel.__init__

    def guarded(self, *args, **kwargs):
        assert torch.empty(0).device.type == "meta", "a model was built before its sizes were checked"
        init(self, *args, **kwargs)

    monkeypatch.setattr(MosaicModel, "__init__", guarded)


def test_the_bundle_loads(bundle: Path) -> None:
    assert load_model(bundle).behaviors == ["squeeze"]


@pytest.mark.usefixtures("no_real_build")
@pytest.mark.parametrize(("changes", "message"), [
    ({"model.dim": 20000}, r"model\.safetensors does not fit .*config\.json: model\.dim / input_shapes\.feat makes "
                           r"encoders\.feat\.net\.0\.bias \[20000\], the weights hold \[16\]"),
    ({"model.hidden": 10**6}, r"does not fit .*: model\.hidden / model\.dim makes head\.0\.bias \[1000000\]"),
    ({"input_shapes.feat": [10**9]}, r"model\.dim / input_shapes\.feat makes encoders\.feat\.net\.0\.weight "
                                     r"\[16, 1000000000\]"),
    ({"text_encoder.dim": 10**7}, r"text_encoder\.dim / model\.hidden makes head\.3\.bias \[10000000\]"),
    ({"model.dim": "abc"}, r"config\.json: model\.dim must be an integer > 0, got 'abc'"),
    ({"model.dim": 16.0}, r"model\.dim must be an integer > 0, got 16\.0"),
    ({"model.hidden": -3}, r"model\.hidden must be an integer > 0, got -3"),
    ({"model.fusion_options": {"heads": 0}}, r"model\.fusion_options\.heads must be an integer > 0, got 0"),
    ({"model.fusion_options": {"heads": 3}}, r"config\.json: model: token dim 16 is not divisible by 3 heads"),
    ({"model.fusion_options": {"nope": 1}}, r"config\.json: model: .*nope"),
    ({"model.encoder_options": {"wrench": {"width": -1}}}, r"config\.json: model: .*negative dimension -1"),
    ({"text_encoder.dim": "abc"}, r"config\.json: text_encoder\.dim must be an integer > 0, got 'abc'"),
    ({"input_shapes.wrench": [-40, 6]}, r"input_shapes\.wrench must be an integer > 0, got -40"),
    ({"timing.avg_frames": 1e12}, r"config\.json: timing: avg_frames 1e\+12 makes a trial of 1e\+11 s \(at most "
                                  r"300\)"),
    ({"timing.avg_frames": -20.0}, r"timing: avg_frames must be a finite number > 0, got -20\.0"),
    ({"timing.video_fps": 1e5}, r"timing: video_fps 100000 / haptic_hz 50 resample longer than a trial may last"),
    ({"timing": [1, 2]}, r"config\.json: timing: must map avg_frames, .* to numbers"),
    ({"timing.frames": 3}, r"timing: must map .*unexpected keyword argument 'frames'"),
])
def test_a_model_config_that_does_not_fit_its_weights_is_refused_before_a_model_is_built(
        bundle: Path, changes: dict, message: str) -> None:
    config = bundle / "squeeze" / "config.json"
    good = config.read_text()
    try:
        config.write_text(json.dumps(_config(**changes)))
        with pytest.raises(ModelFormatError, match=message) as e:
            UnitModel(bundle / "squeeze")
        assert "\n" not in str(e.value)
        with pytest.raises(ModelFormatError, match=message):
            load_model(bundle)
    finally:
        config.write_text(good)
