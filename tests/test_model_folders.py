"""A model folder is self-contained and every field of it is checked against its weights and its
units when it is loaded (issue 37, item 6): no unit, weights or bundle read from outside the folder
(a behavior named as a path, a folder or file linked out), a bundle whose text encoder is not its
units', non-finite or misfit standardisation statistics and centring, weights holding NaN, fields
keyed by modalities the model lacks. Each is one ModelFormatError naming the file and the field;
through the command line one line ``mosaic: error:``, exit 2. Before these checks the NaN cases
loaded and ranked every candidate ``+nan`` with exit 0, a statistics vector of length 1 was
broadcast over every feature, and a bundle's text encoder was used whatever its units said."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from mosaic.artifacts import VERSION, ModelFormatError, load_model
from mosaic.catalog import load_catalog
from mosaic.config import ModelConfig
from mosaic.models.mosaic import MosaicModel

SHAPES = {"feat": [12], "wrench": [40, 6]}
MODEL = {"dim": 16, "hidden": 24, "fusion": "attention", "fusion_options": {"heads": 2}}
TIMING = {"avg_frames": 20.0, "avg_audio_samples": None, "audio_rate": 44100, "video_fps": 10.0, "haptic_hz": 50.0,
          "source_fps": 10.0}
TEXT = {"id": "minilm", "dim": 8, "options": {}}
NAN = float("nan")


def _unit_config() -> dict:
    return {"format": "mosaic-model", "version": VERSION, "method": "mosaic", "fold": 0, "behavior": "squeeze",
            "modalities": list(SHAPES), "input_shapes": SHAPES, "input_transforms": {}, "model": MODEL,
            "timing": TIMING, "text_encoder": TEXT, "frozen_encoders": {}, "modality_kinds": {},
            "standardisation": {m: {"mean": [0.0] * s[-1], "std": [1.0] * s[-1]} for m, s in SHAPES.items()}}


def _bundle_doc() -> dict:
    return {"format": "mosaic-model", "version": VERSION, "method": "mosaic", "fold": 0, "behaviors": ["squeeze"],
            "text_encoder": TEXT, "catalog": load_catalog().to_json(),
            "centring": {"command_mean": [0.1] * 8, "target_means": {"squeeze": [0.0] * 8}}}


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """A bundle of one unit ``squeeze`` (a feature vector and a time series) with a centring, as
    export writes it (without checksums: what an older mosaic wrote, so each field can be changed
    alone)."""
    root = tmp_path_factory.mktemp("made") / "model"
    torch.manual_seed(0)
    model = MosaicModel({m: tuple(s) for m, s in SHAPES.items()}, 8, ModelConfig(**MODEL))
    (root / "squeeze").mkdir(parents=True)
    save_file(model.state_dict(), str(root / "squeeze" / "model.safetensors"))
    (root / "squeeze" / "config.json").write_text(json.dumps(_unit_config()))
    (root / "bundle.json").write_text(json.dumps(_bundle_doc()))
    return root


@pytest.fixture
def bundle(made, tmp_path) -> Path:
    """A private copy of the bundle, to damage."""
    return Path(shutil.copytree(made, tmp_path / "model"))


def _set(doc: dict, path: str, value) -> dict:
    node = doc
    *parents, leaf = path.split(".")
    for p in parents:
        node = node[p]
    node[leaf] = value
    return doc


def _change(folder: Path, file: str, path: str, value) -> None:
    f = folder / file
    f.write_text(json.dumps(_set(json.loads(f.read_text()), path, value)))


def test_the_bundle_loads_and_embeds(bundle: Path) -> None:
    import numpy as np

    model = load_model(bundle)
    x = model.embed({"squeeze": {"feat": np.ones((3, 12)), "wrench": np.ones((3, 40, 6))}})["squeeze"]
    assert x.shape == (3, 8) and np.isfinite(x).all()


BUNDLE_CASES = [
    ("behaviors", ["../../other/squeeze"], r"bundle\.json: behaviors: unsafe behavior name '\.\./\.\./other/squeeze'"),
    ("behaviors", ["/tmp/other/squeeze"], r"bundle\.json: behaviors: unsafe behavior name '/tmp/other/squeeze'"),
    ("behaviors", ["squeeze", "squeeze"], r"bundle\.json: behaviors: .* names a behavior twice"),
    ("text_encoder.options", {"path": "/elsewhere/another-model"},
     r"bundle\.json: text_encoder minilm \(8-d, options \{\"path\": \"/elsewhere/another-model\"\}\) is not the one "
     r".*squeeze/config\.json was trained with \(minilm \(8-d\)\)"),
    ("text_encoder.id", "clip", r"bundle\.json: text_encoder clip \(8-d\) is not the one .*squeeze/config\.json"),
    ("text_encoder.dim", "abc", r"bundle\.json: text_encoder\.dim must be an integer > 0, got 'abc'"),
    ("text_encoder.dim", 8.5, r"bundle\.json: text_encoder\.dim must be an integer > 0, got 8\.5"),
    ("text_encoder", "minilm", r"bundle\.json: text_encoder must be \{id, dim, options\}"),
    ("centring.command_mean", [NAN] * 8, r"bundle\.json: centring\.command_mean holds non-finite values \(nan at "
                                         r"index 0\)"),
    ("centring.target_means.squeeze", [0.0] * 7 + [math.inf],
     r"bundle\.json: centring\.target_means\.squeeze holds non-finite values \(inf at index 7\)"),
    ("centring.target_means.squeeze", [1e39] * 8, r"centring\.target_means\.squeeze holds non-finite values"),
    ("centring.command_mean", [0] * 7 + [10**400], r"centring\.command_mean holds non-finite values \(1000.* at index "
                                                   r"7\)"),
    ("centring.command_mean", ["a"] * 8, r"bundle\.json: centring\.command_mean must be a list of numbers"),
    ("centring.command_mean", [0.0] * 7, r"bundle\.json: centring vectors command_mean are not 8-d"),
    ("centring.target_means.slide", [0.0] * 8, r"bundle\.json: centring has means for slide, not behaviors of the "
                                               r"bundle"),
    ("centring", [1, 2], r"bundle\.json: malformed centring"),
]

UNIT_CASES = [
    ("standardisation.feat.mean", [NAN] * 12, r"squeeze/config\.json: standardisation\.feat\.mean holds non-finite "
                                              r"values \(nan at index 0\)"),
    ("standardisation.wrench.std", [1.0] * 5 + [math.inf], r"standardisation\.wrench\.std holds non-finite values"),
    ("standardisation.feat.mean", [0.5], r"squeeze/config\.json: standardisation\.feat\.mean has 1 values, "
                                         r"input_shapes\.feat makes 12 features"),
    ("standardisation.wrench.std", [1.0] * 40, r"standardisation\.wrench\.std has 40 values, input_shapes\.wrench "
                                               r"makes 6 features"),
    ("standardisation.wrench.std", [1.0] * 5 + [0.0], r"standardisation\.wrench\.std must be > 0, got 0\.0 at "
                                                      r"index 5"),
    ("standardisation.feat", {"mean": [0.0] * 12}, r"standardisation\.feat must be \{mean: \[\.\.\.\], std"),
    ("standardisation.feat.mean", "abc", r"standardisation\.feat\.mean must be a list of numbers, got 'abc'"),
    ("standardisation.camera", {"mean": [0.0], "std": [1.0]}, r"config\.json: standardisation names camera, not a "
                                                              r"modality of the model \(feat, wrench\)"),
    ("input_transforms", {"feat": "nope"}, r"config\.json: input_transforms\.feat: unknown input transform 'nope'"),
    ("input_transforms", {"camera": "hellinger"}, r"config\.json: input_transforms names camera, not a modality"),
    ("frozen_encoders", {"camera": {}}, r"config\.json: frozen_encoders names camera, not a modality"),
    ("text_encoder.options", {"path": "/elsewhere"}, r"bundle\.json: text_encoder minilm \(8-d\) is not the one "
                                                     r".*config\.json was trained with \(minilm \(8-d, options"),
    ("model.nope", 1, r"squeeze/config\.json: unknown options model\.nope"),
]


@pytest.mark.parametrize(("field", "value", "message"), BUNDLE_CASES,
                         ids=[f"{c[0]}={c[1]!r:.30}" for c in BUNDLE_CASES])
def test_a_bundle_field_that_does_not_fit_its_units_is_refused_naming_file_and_field(bundle, field, value,
                                                                                    message) -> None:
    _change(bundle, "bundle.json", field, value)
    with pytest.raises(ModelFormatError, match=message) as e:
        load_model(bundle)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(("field", "value", "message"), UNIT_CASES,
                         ids=[f"{c[0]}={c[1]!r:.30}" for c in UNIT_CASES])
def test_a_unit_field_that_does_not_fit_its_weights_or_modalities_is_refused_naming_file_and_field(
        bundle, field, value, message) -> None:
    _change(bundle / "squeeze", "config.json", field, value)
    with pytest.raises(ModelFormatError, match=message) as e:
        load_model(bundle)
    assert "\n" not in str(e.value)


def test_weights_holding_nan_are_refused_naming_the_tensor(bundle) -> None:
    from safetensors.torch import load_file

    f = bundle / "squeeze" / "model.safetensors"
    state = load_file(str(f))
    name = sorted(state)[0]
    state[name] = torch.full_like(state[name], NAN)
    save_file(state, str(f))
    with pytest.raises(ModelFormatError, match=rf"squeeze/model\.safetensors: tensor {name} holds non-finite"):
        load_model(bundle)


@pytest.mark.parametrize("linked", ["squeeze", "squeeze/model.safetensors", "squeeze/config.json", "bundle.json"])
def test_a_part_linked_out_of_the_model_folder_is_refused(bundle, tmp_path, linked) -> None:
    """A behavior folder, a unit's file or the bundle itself linked to a copy outside the folder is
    not read."""
    outside = tmp_path / "outside" / linked
    outside.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(bundle / linked, outside)
    (bundle / linked).symlink_to(outside)
    with pytest.raises(ModelFormatError, match=rf"model/{linked} leads out of its (model|unit) folder .* \(to "
                                               rf".*outside/{linked}\)"):
        load_model(bundle)


def test_links_inside_the_model_folder_and_a_linked_model_folder_load(bundle, tmp_path) -> None:
    """Links that stay inside are fine, and so is the model folder itself reached through a link."""
    (bundle / "store").mkdir()
    shutil.move(bundle / "squeeze" / "model.safetensors", bundle / "store" / "w.safetensors")
    (bundle / "squeeze" / "model.safetensors").symlink_to(bundle / "store" / "w.safetensors")
    (tmp_path / "current").symlink_to(bundle)
    assert load_model(tmp_path / "current").behaviors == ["squeeze"]


def test_a_text_encoder_of_another_dimension_than_recorded_is_refused(bundle, monkeypatch) -> None:
    """What the bundle records is what fetch embeds commands with: an encoder that makes other
    vectors (a path option naming another model, changed in every part of the folder alike) is
    refused when it is loaded."""
    import mosaic.text.encoders as encoders

    class Other:
        id, dim = "minilm", 16

    monkeypatch.setattr(encoders, "create_text_encoder", lambda name, device=None, **kw: Other())
    model = load_model(bundle)
    with pytest.raises(ModelFormatError, match=r"bundle\.json: text_encoder minilm makes 16-d embeddings, the model "
                                               r"was trained with 8-d ones"):
        model.text_encoder(bundle / "text-cache")


@pytest.mark.parametrize(("file", "field", "value", "message"), [
    ("bundle.json", "centring.command_mean", [NAN] * 8, r"centring\.command_mean holds non-finite values"),
    ("squeeze/config.json", "standardisation.feat.mean", [0.5], r"standardisation\.feat\.mean has 1 values"),
    ("bundle.json", "text_encoder.options", {"path": "/elsewhere"}, r"text_encoder minilm .* is not the one"),
    ("bundle.json", "text_encoder.dim", "abc", r"text_encoder\.dim must be an integer > 0"),
    # item 7's model configs that were tracebacks (checked since the meta-device size checks),
    # through the CLI
    ("squeeze/config.json", "model.fusion_options", {"heads": 0}, r"model\.fusion_options\.heads must be an "
                                                                  r"integer > 0, got 0"),
    ("squeeze/config.json", "model.dim", "abc", r"model\.dim must be an integer > 0, got 'abc'"),
    ("squeeze/config.json", "model.dim", 16.0, r"model\.dim must be an integer > 0, got 16\.0"),
    ("squeeze/config.json", "model.dim", -16, r"model\.dim must be an integer > 0, got -16"),
    ("squeeze/config.json", "input_shapes.wrench", [-40, 6], r"input_shapes\.wrench must be an integer > 0, got -40"),
    ("squeeze/config.json", "model.fusion_options", {"nope": 1}, r"config\.json: model: .*nope"),
    ("squeeze/config.json", "timing", [1, 2], r"config\.json: timing: must map avg_frames"),
    ("squeeze/config.json", "timing.avg_frames", -20.0, r"timing: avg_frames must be a finite number > 0"),
    ("squeeze/config.json", None, "[" * 100_000 + "]" * 100_000, r"config\.json is not valid JSON \(nested too "
                                                                  r"deeply\)"),
    ("bundle.json", None, "[" * 100_000 + "]" * 100_000, r"bundle\.json is not valid JSON \(nested too deeply\)"),
])
def test_fetch_with_a_model_folder_that_does_not_fit_is_one_line(bundle, capsys, file, field, value,
                                                                 message) -> None:
    from mosaic.cli import main

    if field is None:  # the whole file
        (bundle / file).write_text(value)
    else:
        _change(bundle, file, field, value)
    capsys.readouterr()
    rc = main(["fetch", "bring an object that is heavy", "--model", str(bundle), "--trials", str(bundle)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("mosaic: error:") and "Traceback" not in err
    assert str(bundle / file) in err and __import__("re").search(message, err)
