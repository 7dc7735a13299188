"""The MOSAIC binary layout: loading into BehaviorData, defects reported, ``mosaic data check`` exit
codes."""

from __future__ import annotations

import json
import os
import pickle

import numpy as np
import pytest
from fakes import TINY_OBJECTS, load_fake

from mosaic.cli import main
from mosaic.data.layouts.binary import BinaryDataset, read_metadata, trial_number
from mosaic.data.layouts.unpickle import safe_load, safe_load_array
from mosaic.data.loading import check_dataset
from mosaic.registry import LAYOUTS

pytestmark = pytest.mark.usefixtures("fake_encoders")


class _Boom:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_sources_are_registered():
    assert {"binary", "native", "raw"} <= set(LAYOUTS.names())


def test_loads_behavior_data_with_the_papers_lengths(tiny_binary, tmp_path):
    data = load_fake("binary", tiny_binary, None, cache_dir=tmp_path)
    assert list(data) == ["look", "lift_slow", "shake"]
    meta = read_metadata(tiny_binary)
    look, lift = data["look"], data["lift_slow"]
    assert list(look.modalities) == ["vision"] and look.modalities["vision"].shape == (25, 6)
    assert set(lift.modalities) == {"vision", "audio", "haptic"}
    avg = meta["lift_slow"]["modalities"]["vision"]["avg_frames"]
    t_h = int(50 * avg / 10 + 1e-6)
    assert lift.modalities["haptic"].shape == (25, t_h, 7) and lift.modalities["haptic"].dtype == np.float32
    assert lift.modalities["audio"].shape == (25, 8) and lift.modalities["vision"].dtype == np.float32
    assert sorted(set(lift.objects)) == TINY_OBJECTS
    assert lift.trials.tolist() == [1, 2, 3, 4, 5] * 5
    assert lift.report.trials == 25 and lift.report.missing_trials == []


def test_vision_row_is_the_time_average_of_the_resampled_frames(tiny_binary, tmp_path):
    data = load_fake("binary", tiny_binary, ["look"], cache_dir=tmp_path)["look"]
    from mosaic.data.raw.preprocess import resample_video

    meta = read_metadata(tiny_binary)
    frames = safe_load_array(tiny_binary / "look" / "ball_blue" / "trial-0" / "vision.bin")
    n = int(meta["look"]["modalities"]["vision"]["avg_frames"] + 1e-6)
    x = resample_video(frames, n).astype(np.float32) / 255
    expected = np.concatenate([x.mean(axis=(1, 2)), x.std(axis=(1, 2))], axis=1).mean(0)
    row = data.rows_of(["ball_blue"])[0]
    np.testing.assert_allclose(data.modalities["vision"][row], expected, rtol=1e-5)
    assert expected[2] > expected[0]  # a blue ball looks blue


def test_missing_and_unsafe_files_are_reported_not_fatal(tiny_binary, copy_of, tmp_path):
    root = copy_of(tiny_binary)
    (root / "lift_slow" / "ball_base" / "trial-1" / "haptic.bin").unlink()
    marker = tmp_path / "pwned"
    (root / "lift_slow" / "ball_blue" / "trial-3" / "audio.bin").write_bytes(pickle.dumps(_Boom(marker)))
    lift = load_fake("binary", root, ["lift_slow"], cache_dir=tmp_path / "c")["lift_slow"]
    assert not marker.exists()
    assert len(lift) == 23
    assert lift.report.missing_trials == ["ball_base_t2 (haptic missing)"]
    assert len(lift.report.dropped_rows) == 1 and "ball_blue_t4" in lift.report.dropped_rows[0]
    assert "refused" in lift.report.dropped_rows[0] and "system" in lift.report.dropped_rows[0]
    assert ("ball_blue", 4) not in lift.keys() and ("ball_base", 2) not in lift.keys()


def test_check_reports_and_exit_codes(tiny_binary, copy_of, tmp_path, capsys):
    report, rc = check_dataset("binary", tiny_binary)
    assert rc == 0 and report["totals"]["usable"] == 75 and report["totals"]["defective"] == 0
    from mosaic.data.check import format_raw_check

    text = format_raw_check(report)
    assert "look: 25 of 25 trials usable" in text and text.endswith("(exit code 0)")
    assert report["behaviors"]["lift_slow"]["modalities"]["haptic"]["shapes"] == [[7]]
    assert report["behaviors"]["look"]["objects_with_text"] == 5

    root = copy_of(tiny_binary)
    (root / "shake" / "ball_base" / "trial-0" / "vision.bin").unlink()
    vb = root / "shake" / "ball_basket" / "trial-0" / "vision.bin"
    vb.write_bytes(vb.read_bytes()[:100])  # truncated
    assert main(["data", "check", "--dataset", "binary", "--data", str(root), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    shake = out["behaviors"]["shake"]
    assert shake["missing"] == ["ball_base_t1 (vision missing)"]
    assert len(shake["defective"]) == 1 and "vision:ball_basket_t1" in shake["defective"][0]

    marker = tmp_path / "pwned"
    (root / "look" / "ball_blue" / "trial-2" / "vision.bin").write_bytes(pickle.dumps(_Boom(marker)))
    assert main(["data", "check", "--dataset", "binary", "--data", str(root), "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["totals"]["refused"] == 1 and "vision:ball_blue_t3" in out["behaviors"]["look"]["refused"][0]
    assert not marker.exists()


def test_unsafe_metadata_is_refused_with_exit_3(tiny_binary, copy_of, tmp_path, capsys):
    root = copy_of(tiny_binary)
    marker = tmp_path / "pwned"
    (root / "dataset_metadata.bin").write_bytes(pickle.dumps(_Boom(marker)))
    assert main(["data", "check", "--dataset", "binary", "--data", str(root), "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert "dataset_metadata.bin" in out["error"] and not marker.exists()
    with pytest.raises(pickle.UnpicklingError, match="refused unsafe pickle global"):
        BinaryDataset(root)


def test_metadata_matches_the_reference_schema(tiny_binary):
    meta = safe_load(tiny_binary / "dataset_metadata.bin")
    assert meta["lift_slow"]["trials"] == [f"trial-{k}" for k in range(5)]
    assert set(meta["lift_slow"]["modalities"]) == {"vision", "audio", "haptic"}
    assert set(meta["look"]["modalities"]) == {"vision"}
    assert {"avg_frames", "shape", "min", "max"} <= set(meta["lift_slow"]["modalities"]["haptic"])
    assert meta["category_ids"]["ball"] == 0
    assert trial_number("trial-4") == 5
    with pytest.raises(ValueError, match="trial-<k>"):
        trial_number("exec_1")


def test_missing_dataset_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="synthesize"):
        load_fake("binary", tmp_path / "nowhere", None)
    with pytest.raises(FileNotFoundError, match="dataset_metadata.bin"):
        load_fake("binary", tmp_path, None)
    with pytest.raises(ValueError, match="has no crush"):
        load_fake("binary", _tiny_copy(tmp_path), ["crush"], cache_dir=tmp_path / "c")


def _tiny_copy(tmp_path):
    from fakes import TINY

    from mosaic.data.synthetic.synthesize import synthesize

    synthesize(tmp_path / "one", "binary", ["ball_base"], ["look"], TINY, progress=False)
    return tmp_path / "one"


class _Recorder:
    """A frozen encoder that records the length of every input it is given."""

    def __init__(self, modality: str) -> None:
        self.id, self.modality, self.dim, self.weights_hash = f"recorder-{modality}", modality, 1, "r"
        self.lengths: list[int] = []

    def preprocess(self, x, **params):
        self.lengths.append(len(x))
        return np.zeros((len(x) if self.modality == "vision" else 1, 1), np.float32)

    def encode(self, batch):
        return np.zeros((len(batch), 1), np.float32)


def test_every_trial_is_resampled_to_the_behaviors_average_lengths(tiny_binary, tmp_path):
    from mosaic.data.raw.extract import ExtractOptions, extract

    rs = BinaryDataset(tiny_binary)
    vis, aud = _Recorder("vision"), _Recorder("audio")
    out = extract(rs, ["shake"], vis, aud, tmp_path, ExtractOptions(progress=False))["shake"]
    mods = read_metadata(tiny_binary)["shake"]["modalities"]
    raw_frames = {len(safe_load_array(t.sources["vision"].path)) for t in rs.trials("shake")}
    assert len(raw_frames) > 1  # the trials really differ in length ...
    assert set(vis.lengths) == {int(mods["vision"]["avg_frames"] + 1e-6)}  # ... and all become the average
    assert set(aud.lengths) == {int(mods["audio"]["avg_frames"] + 1e-6)}
    assert out.modalities["haptic"].shape[1] == int(50 * mods["vision"]["avg_frames"] / 10 + 1e-6)


@pytest.mark.parametrize(("vision", "audio", "message"), [
    (1e12, None, "avg_frames 1e\\+12 makes a trial of 1e\\+11 s \\(at most 300\\)"),
    (float("nan"), None, "avg_frames must be a finite number > 0, got nan"),
    (50, {"avg_frames": 10, "sample_rate": 0}, "audio_rate must be a finite number > 0, got 0"),
    (50, {"avg_frames": 1e12}, "avg_audio_samples 1e\\+12 makes a trial of"),
])
def test_declared_lengths_that_would_size_terabytes_are_refused(tmp_path, vision, audio, message):
    """``avg_frames`` sizes every resampled trial: bounded (finite, > 0, at most 300 s) when the
    metadata is read."""
    mods = {"vision": {"avg_frames": vision}} | ({"audio": audio} if audio else {})
    meta = {"push": {"objects": ["ball_base"], "trials": ["trial-0"], "modalities": mods}}
    (tmp_path / "dataset_metadata.bin").write_bytes(pickle.dumps(meta))
    with pytest.raises(ValueError, match="dataset_metadata.bin: push: " + message):
        BinaryDataset(tmp_path)
