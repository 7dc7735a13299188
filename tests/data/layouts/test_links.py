"""Links that resolve outside a dataset's root are refused and reported in every layout, never read
or copied."""

from __future__ import annotations

import os
import shutil

import pytest
from fakes import load_fake

from mosaic.cli import main
from mosaic.data.check import check_dataset_dir
from mosaic.data.layouts.binary import BinaryDataset, trial_folder
from mosaic.data.layouts.cy101_raw import RawCY101Dataset
from mosaic.data.layouts.features import FeatureFileError, load_behavior
from mosaic.data.layouts.native import NativeDataset
from mosaic.data.writers import convert_to_native

pytestmark = pytest.mark.usefixtures("fake_encoders")


@pytest.fixture()
def secret(tmp_path):
    p = tmp_path / "outside" / "secret.txt"
    p.parent.mkdir()
    p.write_text("root:x:0:0:do not copy me\n")
    return p


def _link(target, at):
    at.unlink()
    os.symlink(target, at)


def test_binary_text_link_is_not_copied_by_convert(tiny_binary, copy_of, secret, tmp_path):
    root = copy_of(tiny_binary)
    obj = sorted(p.name for p in (root / "lift_slow").iterdir() if p.is_dir())[0]
    _link(secret, root / "lift_slow" / obj / "text.txt")
    report = convert_to_native(BinaryDataset(root), tmp_path / "native", ["lift_slow"], progress=False)
    assert any("links outside the dataset root" in r for r in report["behaviors"]["lift_slow"]["refused"])
    assert not (tmp_path / "native" / "lift_slow" / obj / "text.txt").exists()
    assert "do not copy me" not in "".join(p.read_text() for p in (tmp_path / "native").rglob("*.txt"))


def test_binary_recording_link_refuses_that_trial(tiny_binary, copy_of, secret, tmp_path):
    root = copy_of(tiny_binary)
    obj = sorted(p.name for p in (root / "lift_slow").iterdir() if p.is_dir())[0]
    target = tmp_path / "outside" / "haptic.bin"
    trial = root / "lift_slow" / obj / trial_folder(1)
    shutil.copy(trial / "haptic.bin", target)  # a valid file, but outside the root
    _link(target, trial / "haptic.bin")
    rs = BinaryDataset(root)
    assert f"{obj}_t1" not in {t.name for t in rs.trials("lift_slow")}
    assert any(f"haptic:{obj}_t1" in r and "outside" in r for r in rs.issues("lift_slow").refused)
    data = load_fake("binary", root, ["lift_slow"], cache_dir=tmp_path / "c")["lift_slow"]
    assert f"{obj}_t1" not in {f"{o}_t{k}" for o, k in data.keys()} and len(data) == 24


def test_metadata_link_is_refused_with_exit_3(tiny_binary, copy_of, tmp_path):
    root = copy_of(tiny_binary)
    native = tmp_path / "native"
    convert_to_native(BinaryDataset(root), native, ["look"], progress=False)
    moved = tmp_path / "elsewhere.json"
    shutil.move(native / "mosaic_dataset.json", moved)
    os.symlink(moved, native / "mosaic_dataset.json")
    report, rc = check_dataset_dir(NativeDataset, native, "native")
    assert rc == 3 and "links outside the dataset root" in report["error"]


def test_raw_audio_link_refuses_that_trial(tiny_raw, copy_of, secret):
    root = copy_of(tiny_raw)
    wav = next(root.rglob("*.wav"))
    _link(secret, wav)
    rs = RawCY101Dataset(root)
    assert any("audio:" in r and "outside" in r for r in rs.issues("lift_slow").refused)


def test_raw_frame_link_inside_a_vision_folder_refuses_that_trial(tiny_raw, copy_of, secret):
    root = copy_of(tiny_raw)
    jpg = next(root.rglob("*.jpg"))
    _link(secret, jpg)
    rs = RawCY101Dataset(root)
    refused = [r for b in rs.behaviors() for r in rs.issues(b).refused]
    assert any("vision:" in r and str(jpg) in r for r in refused)


def test_features_file_link_is_refused(real_data, tmp_path, secret, capsys):
    data = tmp_path / "cy101"
    shutil.copytree(real_data / "features", data / "features")
    _link(secret, data / "features" / "tap_audio.txt")
    with pytest.raises(FeatureFileError, match="links outside the data folder"):
        load_behavior("tap", data)
    assert main(["train", "--data", str(data), "--out", str(tmp_path / "run"), "--behaviors", "tap", "--folds", "0",
                 "--epochs", "1"]) == 2
    assert "links outside the data folder" in capsys.readouterr().err
