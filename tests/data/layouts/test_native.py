"""The native pickle-free layout: conversion from the binary layout, identical loading,
validation."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from fakes import FakeAudio, FakeVision, load_fake

from mosaic.data.layouts.binary import BinaryDataset
from mosaic.data.layouts.native import METADATA, NativeDataset, trial_file
from mosaic.data.loading import check_dataset
from mosaic.data.writers import convert_to_native, write_native_trial

pytestmark = pytest.mark.usefixtures("fake_encoders")


@pytest.fixture(scope="module")
def native_root(tiny_binary, tmp_path_factory):
    out = tmp_path_factory.mktemp("native")
    report = convert_to_native(BinaryDataset(tiny_binary), out, progress=False)
    assert report["behaviors"]["lift_slow"]["trials"] == 25
    return out


def test_conversion_writes_the_documented_layout(native_root):
    meta = json.loads((native_root / METADATA).read_text())
    assert meta["format"] == "mosaic-native" and meta["version"] == 1
    assert meta["behaviors"]["look"]["modalities"] == ["vision"]
    assert meta["behaviors"]["shake"]["trials"] == [1, 2, 3, 4, 5]
    assert meta["categories"]["ball_blue"] == "ball"
    f = trial_file(native_root, "shake", "ball_blue", 3)
    with np.load(f, allow_pickle=False) as z:
        assert set(z.files) == {"vision", "audio", "haptic"}
        assert z["vision"].dtype == np.uint8 and z["haptic"].shape[1] == 7
    assert (native_root / "shake" / "ball_blue" / "text.txt").read_text().strip()


def test_native_loads_exactly_as_the_binary_source(tiny_binary, native_root, tmp_path):
    a = load_fake("binary", tiny_binary, None, cache_dir=tmp_path / "a")
    b = load_fake("native", native_root, None, cache_dir=tmp_path / "b")
    assert list(a) == list(b)
    for beh in a:
        assert a[beh].keys() == b[beh].keys()
        for m in a[beh].modalities:
            np.testing.assert_allclose(a[beh].modalities[m], b[beh].modalities[m], rtol=1e-6, atol=1e-6)


def test_rewriting_one_modality_invalidates_only_it(native_root, copy_of, tmp_path):
    root = copy_of(native_root)
    load_fake("native", root, ["shake"], cache_dir=tmp_path)
    f = trial_file(root, "shake", "ball_base", 2)
    with np.load(f, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["audio"] = arrays["audio"] * 0.5
    write_native_trial(f, arrays)
    FakeVision.frames_encoded = FakeAudio.clips_encoded = 0
    load_fake("native", root, ["shake"], cache_dir=tmp_path)
    assert (FakeVision.frames_encoded, FakeAudio.clips_encoded) == (0, 1)


def test_defects_are_reported(native_root, copy_of, tmp_path):
    root = copy_of(native_root)
    trial_file(root, "shake", "ball_base", 1).unlink()
    trial_file(root, "shake", "ball_blue", 1).write_bytes(b"PK\x03\x04 broken")
    f = trial_file(root, "shake", "ball_basket", 1)
    with np.load(f, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "haptic"}
    write_native_trial(f, arrays)
    rs = NativeDataset(root)
    assert len(rs.trials("shake")) == 22
    issues = rs.issues("shake")
    assert issues.missing == ["ball_base_t1 (trial_1.npz missing)", "ball_basket_t1 (haptic missing in trial_1.npz)"]
    assert len(issues.defective) == 1 and "ball_blue_t1" in issues.defective[0]
    report, rc = check_dataset("native", root)
    assert rc == 1 and report["behaviors"]["shake"]["usable_trials"] == 22


def test_object_arrays_are_never_unpickled(native_root, copy_of):
    root = copy_of(native_root)
    f = trial_file(root, "look", "ball_base", 1)
    with zipfile.ZipFile(f, "w") as zf, zf.open("vision.npy", "w") as out:
        np.lib.format.write_array(out, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    report, rc = check_dataset("native", root)
    assert rc == 1 and "ball_base_t1" in report["behaviors"]["look"]["defective"][0]


@pytest.mark.parametrize("meta, message", [
    ({"format": "other"}, "'format' must be"),
    ({"format": "mosaic-native", "version": 9, "behaviors": {}}, "version 9 not supported"),
    ({"format": "mosaic-native", "version": 1, "behaviors": {}}, "'behaviors' must map"),
    ({"format": "mosaic-native", "version": 1, "behaviors": {"tap": {"objects": [], "modalities": ["smell"]}}},
     "unknown modalities"),
    ({"format": "mosaic-native", "version": 1, "video_fps": 0, "behaviors": {"tap": {"objects": []}}},
     r"mosaic_dataset.json: video_fps must be a rate > 0 and <= 1e\+06, got 0"),
    ({"format": "mosaic-native", "version": 1, "audio_rate": 1e9, "behaviors": {"tap": {"objects": []}}},
     "audio_rate must be a rate > 0"),
])
def test_bad_metadata_is_a_clear_error(tmp_path, meta, message):
    (tmp_path / METADATA).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=message):
        NativeDataset(tmp_path)


def test_cli_convert(tiny_binary, tmp_path, capsys):
    from mosaic.cli import main

    out = tmp_path / "nat"
    assert main(["data", "convert", "--dataset", "binary", "--data", str(tiny_binary), "--out", str(out),
                 "--behaviors", "look", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["behaviors"]["look"]["trials"] == 25
    assert NativeDataset(out).behaviors() == ["look"]
    assert main(["data", "check", "--dataset", "native", "--data", str(out), "--json"]) == 0
    assert main(["data", "convert", "--dataset", "native", "--data", str(out), "--out", str(tmp_path / "x")]) == 2


def test_nan_samples_are_repaired_and_counted(native_root, copy_of, tmp_path):
    root = copy_of(native_root)
    f = trial_file(root, "shake", "ball_blue", 2)
    with np.load(f, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["haptic"] = arrays["haptic"].copy()
    arrays["haptic"][3:6, 2] = np.nan
    arrays["audio"] = arrays["audio"].copy()
    arrays["audio"][10] = np.nan
    write_native_trial(f, arrays)
    shake = load_fake("native", root, ["shake"], cache_dir=tmp_path)["shake"]
    assert shake.report.nan_values == 4 and shake.report.nan_values_kept == 0
    assert np.isfinite(shake.modalities["haptic"]).all() and np.isfinite(shake.modalities["audio"]).all()


def test_a_lying_npy_header_marks_only_that_trial_defective(native_root, copy_of, tmp_path):
    """A header declaring (10^9, 48, 64, 3) frames over 1 kB of data must not set the behavior's
    resampling length."""
    import io

    root = copy_of(native_root)
    good = NativeDataset(root).timing("shake").video_frames
    f = trial_file(root, "shake", "ball_base", 2)
    with np.load(f, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "vision"}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|u1", "fortran_order": False, "shape": (10**9, 48, 64, 3)})
    buf.write(b"\0" * 1024)
    write_native_trial(f, arrays)
    with zipfile.ZipFile(f, "a") as zf:
        zf.writestr("vision.npy", buf.getvalue())
    rs = NativeDataset(root)
    assert "ball_base_t2" not in {t.name for t in rs.trials("shake")}
    defective = rs.issues("shake").defective
    assert any("ball_base_t2" in d and "declares shape (1000000000, 48, 64, 3)" in d for d in defective)
    assert rs.timing("shake").video_frames == pytest.approx(good, abs=1)
    report, rc = check_dataset("native", root)
    assert rc == 1 and any("ball_base_t2" in d for d in report["behaviors"]["shake"]["defective"])


def test_a_trials_entry_that_is_not_an_integer_names_the_field(native_root, copy_of):
    root = copy_of(native_root)
    meta = json.loads((root / METADATA).read_text())
    meta["behaviors"]["shake"]["trials"] = [1, "two", 3]
    (root / METADATA).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"mosaic_dataset.json: behaviors.shake.trials must be a list of integers, "
                                         r"got 'two'"):
        NativeDataset(root).trials("shake")
