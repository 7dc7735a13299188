"""The raw CY101 download layout: JPEG / WAV / ttrq0.txt reading, defects reported by name,
conversion."""

from __future__ import annotations

import json
import wave

import numpy as np
import pytest
from fakes import TINY, load_fake

from mosaic.cli import main
from mosaic.data.layouts.cy101_raw import RawCY101Dataset, read_torques, read_wav
from mosaic.data.layouts.native import NativeDataset
from mosaic.data.layouts.recordings import RecordingError
from mosaic.data.loading import check_dataset
from mosaic.data.synthetic.synthesize import synthesize_trial
from mosaic.data.writers import convert_to_native

pytestmark = pytest.mark.usefixtures("fake_encoders")


def _rc(root, obj, k, behavior="lift_slow"):
    return root / "rc_data" / obj / "trial_1" / f"exec_{k}" / behavior


def _vision_dir(root, obj, k, behavior="lift_slow"):
    return next(root.glob(f"vision_data_part*/{obj}/trial_1/exec_{k}/{behavior}"))


def test_reads_what_the_synthesizer_wrote(tiny_raw):
    rs = RawCY101Dataset(tiny_raw)
    assert rs.behaviors() == ["look", "lift_slow"]
    trials = rs.trials("lift_slow")
    assert len(trials) == 15 and trials[0].name == "ball_base_t1"
    t = trials[0]
    rec = synthesize_trial("ball_base", "lift_slow", 1, TINY)
    frames = rs.read(t, "vision")
    assert frames.shape == rec["vision"].shape and frames.dtype == np.uint8
    assert np.abs(frames.astype(int) - rec["vision"]).mean() < 6  # JPEG at quality 90
    np.testing.assert_allclose(rs.read(t, "audio"), rec["audio"], atol=1 / 16000)
    np.testing.assert_allclose(rs.read(t, "haptic"), rec["torques"][:, 1:], atol=1e-4)
    assert rs.audio_rate(t) == TINY.audio_rate
    assert rs.length(t, "vision") == len(rec["vision"]) and rs.length(t, "audio") == len(rec["audio"])


def test_loads_behavior_data(tiny_raw, tmp_path):
    data = load_fake("raw", tiny_raw, None, cache_dir=tmp_path)
    assert data["look"].modalities["vision"].shape == (15, 6)
    lift = data["lift_slow"]
    t = RawCY101Dataset(tiny_raw).timing("lift_slow")
    assert lift.modalities["haptic"].shape == (15, t.haptic_samples, 7)
    assert lift.modalities["audio"].shape == (15, 8)


def _damage(root):
    (_rc(root, "ball_base", 2) / "hearing" / "lift_slow.wav").unlink()  # missing
    wav = _rc(root, "ball_basket", 3) / "hearing" / "lift_slow.wav"  # truncated data chunk
    wav.write_bytes(wav.read_bytes()[:-400])
    jpg = sorted(_vision_dir(root, "ball_blue", 4).glob("*.jpg"))[2]  # truncated frame
    jpg.write_bytes(jpg.read_bytes()[:150])
    tq = _rc(root, "ball_blue", 5) / "proprioception" / "ttrq0.txt"  # cut-off last line: repaired
    tq.write_text(tq.read_text() + "1350583536.1\t0.2\t-14.")
    for p in _vision_dir(root, "ball_base", 5, "look").glob("*.jpg"):  # no frames at all
        p.unlink()


def test_missing_and_truncated_recordings_are_reported_not_fatal(tiny_raw, copy_of, tmp_path):
    root = copy_of(tiny_raw)
    _damage(root)
    data = load_fake("raw", root, None, cache_dir=tmp_path)
    lift, look = data["lift_slow"], data["look"]
    assert lift.report.missing_trials == ["ball_base_t2 (audio missing)"]
    assert len(lift) == 12
    dropped = " | ".join(lift.report.dropped_rows)
    assert "audio:ball_basket_t3 (truncated" in dropped and "vision:ball_blue_t4 (truncated" in dropped
    assert ("ball_blue", 5) in lift.keys()  # the cut-off torque line was repaired
    assert look.report.missing_trials == ["ball_base_t5 (vision missing)"] and len(look) == 14


def test_check_names_every_defect(tiny_raw, copy_of, capsys):
    root = copy_of(tiny_raw)
    assert check_dataset("raw", root)[1] == 0
    _damage(root)
    assert main(["data", "check", "--dataset", "raw", "--data", str(root), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    lift = out["behaviors"]["lift_slow"]
    assert lift["repaired"] == ["haptic:ball_blue_t5 (1 malformed torque line dropped)"]
    assert len(lift["defective"]) == 2 and out["totals"]["missing"] == 2


def test_convert_raw_to_native(tiny_raw, copy_of, tmp_path):
    root = copy_of(tiny_raw)
    _damage(root)
    report = convert_to_native(RawCY101Dataset(root), tmp_path / "native", progress=False)
    lift = report["behaviors"]["lift_slow"]
    assert lift["trials"] == 12 and len(lift["defective"]) == 2 and len(lift["missing"]) == 1
    rs = NativeDataset(tmp_path / "native")
    assert len(rs.trials("lift_slow")) == 12 and rs.audio_rate(rs.trials("lift_slow")[0]) == TINY.audio_rate
    a = load_fake("raw", root, ["lift_slow"], cache_dir=tmp_path / "a")["lift_slow"]
    b = load_fake("native", tmp_path / "native", ["lift_slow"], cache_dir=tmp_path / "b")["lift_slow"]
    assert a.keys() == b.keys()
    np.testing.assert_allclose(a.modalities["haptic"], b.modalities["haptic"], atol=1e-5)


def test_wav_reader_formats_and_errors(tmp_path):
    p = tmp_path / "a.wav"
    pcm = np.array([[0, 16384], [-32768, 32767]], "<i2")
    with wave.open(str(p), "wb") as w:
        w.setnchannels(2)
        w.setsampwidth(2)
        w.setframerate(44100)
        w.writeframes(pcm.tobytes())
    a, rate = read_wav(p)
    assert rate == 44100 and a.shape == (2, 2)
    np.testing.assert_allclose(a, [[0, 0.5], [-1, 32767 / 32768]])
    p.write_bytes(b"RIFF nonsense")
    with pytest.raises(RecordingError, match="not a readable WAV"):
        read_wav(p)


def test_torque_reader(tmp_path):
    p = tmp_path / "ttrq0.txt"
    p.write_text("1.0\t" + "\t".join(["1"] * 7) + "\n2.0\t" + "\t".join(["2"] * 7) + "\nx\ty\n")
    a, dropped = read_torques(p)
    assert a.shape == (2, 7) and dropped == 1 and a[1, 0] == 2
    p.write_text("1.0\t1\t2\n")
    with pytest.raises(RecordingError, match="usable torque lines"):
        read_torques(p)


def test_not_a_raw_download(tmp_path):
    with pytest.raises(FileNotFoundError, match="rc_data"):
        RawCY101Dataset(tmp_path)
