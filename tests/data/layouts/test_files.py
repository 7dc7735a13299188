"""File trials of the native layout (one file per modality: MP4 / image folder, WAV, CSV /
Parquet, .npy), the streamed decoding, several cameras per behavior, and bad files named."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fakes import load_fake

from mosaic.data.decode.audio import write_audio
from mosaic.data.decode.resample import even_positions, positions_from_times, stream_resample
from mosaic.data.decode.tables import write_csv
from mosaic.data.decode.video import write_video
from mosaic.data.layouts.native import METADATA, NativeDataset
from mosaic.data.loading import check_dataset
from mosaic.data.raw.preprocess import resample_time
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.io import write_json

TESTS = Path(__file__).resolve().parents[2]


def test_streamed_resampling_gives_resample_times_numbers() -> None:
    rng = np.random.default_rng(0)
    for n, length in [(60, 20), (20, 60), (61, 20), (300, 97), (7, 1), (5, 5)]:
        x = rng.random((n, 3, 2)).astype(np.float32) * 255
        ref = resample_time(x, length)
        streamed = np.stack(list(stream_resample(iter(x), n, even_positions(n, length))))
        timed = np.stack(list(stream_resample(iter(x), n, positions_from_times(np.arange(n) / 30, 0, n / 30,
                                                                                 length))))
        assert np.allclose(streamed, ref, atol=1e-3) and np.allclose(timed, ref, atol=1e-3)


def test_a_dropped_frame_keeps_its_neighbours_in_place() -> None:
    times = np.delete(np.arange(10) / 10.0, 5)  # frame 5 dropped
    pos = positions_from_times(times, 0.0, 1.0, 10)
    assert pos[4] == pytest.approx(4.0) and pos[6] == pytest.approx(5.0)  # frame 6 is input 5 now
    with pytest.raises(ValueError, match="ended after 3 of its 5 frames"):
        list(stream_resample(iter(np.zeros((3, 2))), 5, even_positions(5, 2)))


@pytest.fixture(scope="module")
def both(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("files")
    kw = {"objects_per_category": 2, "trials": 2, "vision_encoder": "raw-fake-vision", "mic": True,
          "audio_encoder": "raw-fake-audio"}
    return {"tmp": tmp, "npz": write_robot_dataset(tmp / "npz", **kw),
            "files": write_robot_dataset(tmp / "files", files=True, **kw)}


def test_file_trials_read_as_their_npz_twins(both, fake_encoders) -> None:
    assert (both["files"] / "squeeze" / "mug_1" / "trial_1" / "camera.mp4").is_file()
    a = load_fake("native", both["npz"], cache_dir=both["tmp"] / "c-npz")
    b = load_fake("native", both["files"], cache_dir=both["tmp"] / "c-files")
    for beh in ("squeeze", "slide"):
        assert a[beh].objects.tolist() == b[beh].objects.tolist() and set(a[beh].modalities) == set(b[beh].modalities)
        for m, x in a[beh].modalities.items():
            y = b[beh].modalities[m]
            assert x.shape == y.shape
            tol = {"camera": 0.02, "mic": 1e-2 * np.abs(x).max()}.get(m, 1e-6)  # H.264 and 16-bit PCM only
            assert np.abs(x - y).max() <= tol, (beh, m, np.abs(x - y).max())


def test_two_cameras_on_one_behavior_are_two_tokens_cached_apart(tmp_path, fake_encoders) -> None:
    import torch

    from mosaic.config import ModelConfig
    from mosaic.models.mosaic import MosaicModel

    root = tmp_path / "two-cams"
    rng = np.random.default_rng(1)
    spec = {"format": "mosaic-native", "version": 2, "name": "two-cams",
            "modalities": {"wrist": {"kind": "frames", "rate": 10, "encoder": "raw-fake-vision"},
                           "head": {"kind": "frames", "rate": 15, "encoder": "raw-fake-vision"},
                           "room": {"kind": "audio", "rate": 8000}, "contact": {"kind": "audio", "rate": 16000}},
            "behaviors": {"poke": {"modalities": ["wrist", "head", "room", "contact"],
                                   "objects": ["a_1", "a_2", "b_1", "b_2"], "trials": [1]}},
            "objects": {o: {"category": o[0]} for o in ("a_1", "a_2", "b_1", "b_2")}}
    for o, shade in (("a_1", 40), ("a_2", 40), ("b_1", 200), ("b_2", 200)):
        for k in (1,):
            d = root / "poke" / o / f"trial_{k}"
            write_video(d / "wrist.mp4", np.full((20, 32, 48, 3), shade, np.uint8), 10)
            write_video(d / "head.mp4", np.full((30, 24, 32, 3), 255 - shade, np.uint8), 15)
            write_audio(d / "room.wav", rng.normal(0, 0.1, 16000), 8000)
            write_audio(d / "contact.flac", rng.normal(0, 0.1, 32000), 16000)
    write_json(root / METADATA, spec)
    cache = tmp_path / "cache"
    data = load_fake("native", root, cache_dir=cache)["poke"]
    assert list(data.modalities) == ["wrist", "head", "room", "contact"]
    wrist, head = data.modalities["wrist"], data.modalities["head"]
    assert wrist[:, 0] == pytest.approx([40 / 255] * 2 + [200 / 255] * 2, abs=0.02)  # each its own camera
    assert head[:, 0] == pytest.approx([215 / 255] * 2 + [55 / 255] * 2, abs=0.02)
    entries = sorted(p.parent.name for p in cache.rglob("*") if p.is_file() and "raw-fake-vision" in str(p))
    assert len(entries) == 8  # 4 trials x 2 cameras
    shapes = {m: a.shape[1:] for m, a in data.modalities.items()}
    model = MosaicModel(shapes, 16, ModelConfig(dim=8, hidden=16))
    tokens = model.tokens({m: torch.as_tensor(a) for m, a in data.modalities.items()})
    assert tokens.shape == (4, 4, 8)  # 4 trials, a token per camera and per microphone


def _one_trial(root: Path, modalities: dict, files: dict, behavior: str = "press", windows=None) -> Path:
    entry = {"modalities": list(modalities), "objects": OBJECTS, "trials": [1]}
    if windows:
        entry["windows"] = windows
        entry["trials"] = list(range(1, len(next(iter(windows.values()))) + 1))
    write_json(root / METADATA, {"format": "mosaic-native", "version": 2, "modalities": modalities,
                                 "behaviors": {behavior: entry},
                                 "objects": {o: {"category": o[0]} for o in OBJECTS}})
    for rel, writer in files.items():
        for o in OBJECTS:
            writer(root / behavior / o / rel.format(o=o))
    return root


OBJECTS = ["x_1", "x_2", "y_1", "y_2"]
WRENCH = {"kind": "timeseries", "rate": 100, "channels": ["fx", "fy", "fz"]}


def test_bad_files_are_named_by_data_check(tmp_path) -> None:
    mods = {"cam": {"kind": "frames", "rate": 10}, "mic": {"kind": "audio", "rate": 16000}, "force": WRENCH}
    t = np.arange(200) / 100

    def video(p):
        write_video(p, np.full((20, 24, 32, 3), 90, np.uint8), 10)

    root = _one_trial(tmp_path / "d", mods, {
        "trial_1/cam.mp4": video,
        "trial_1/mic.wav": lambda p: write_audio(p, np.zeros(32000), 22050 if "y_1/" in str(p) else 16000),
        "trial_1/force.csv": lambda p: write_csv(p, np.zeros((200, 3)), ["fx", "fy", "fx2"] if "y_1/" in str(p)
                                                 else ["fx", "fy", "fz"], t)})
    cam = root / "press" / "x_1" / "trial_1" / "cam.mp4"
    cam.write_bytes(cam.read_bytes()[: cam.stat().st_size // 2])  # truncated
    report, rc = check_dataset("native", root)
    defects = " ".join(report["behaviors"]["press"]["defective"])
    assert rc == 1 and report["totals"]["usable"] == 2  # x_2 and y_2 are fine
    assert f"{cam}: holds no video stream (not a video file, or truncated)" in defects
    assert "y_1/trial_1/mic.wav: recorded at 22050 Hz, declared 16000 Hz (modalities.mic.rate)" in defects
    assert "y_1/trial_1/force.csv: channel 'fz' missing" in defects and "columns timestamp, fx, fy, fx2" in defects


def test_windows_cut_one_recording_into_trials_and_timestamps_are_honoured(tmp_path, fake_encoders) -> None:
    mods = {"cam": {"kind": "frames", "rate": 10, "file": "{behavior}/{object}/session.mp4",
                    "encoder": "raw-fake-vision"},
            "force": {**WRENCH, "file": "{behavior}/{object}/force.parquet"}}

    def video(p):  # 6 s: dark for 3 s, then bright
        write_video(p, np.concatenate([np.full((30, 24, 32, 3), 20, np.uint8), np.full((30, 24, 32, 3), 230,
                                                                                       np.uint8)]), 10)

    def table(p):  # irregular timestamps: 100 Hz with jitter, force = time
        import pyarrow as pa
        import pyarrow.parquet as pq

        ts = np.sort(np.random.default_rng(0).uniform(0, 6, 500))
        pq.write_table(pa.table({"timestamp": ts, "fx": ts, "fy": ts * 0, "fz": ts * 0}), p)

    root = _one_trial(tmp_path / "w", mods, {"session.mp4": video, "force.parquet": table},
                      windows={o: [[0, 3], [3, 6]] for o in OBJECTS})
    rs = NativeDataset(root)
    assert [t.name for t in rs.trials("press")][:4] == ["x_1_t1", "x_1_t2", "x_2_t1", "x_2_t2"]
    assert [rs.length(t, "cam") for t in rs.trials("press")] == [30] * 8
    force = rs.read(rs.trials("press")[1], "force")
    assert force.shape == (300, 3) and force[0, 0] == pytest.approx(3.0, abs=0.02)  # on the clock, from 3 s
    data = load_fake("native", root, cache_dir=tmp_path / "c")["press"]
    assert data.modalities["cam"][:, 0] == pytest.approx([20 / 255, 230 / 255] * 4, abs=0.03)


def test_image_folders_npy_vectors_and_the_stream_resize(tmp_path) -> None:
    from PIL import Image

    mods = {"cam": {"kind": "frames", "rate": 5}, "feat": {"kind": "vector", "shape": [4]}}

    def images(p):
        p.mkdir(parents=True)
        for i in range(10):
            Image.fromarray(np.full((40, 60, 3), 25 * i, np.uint8)).save(p / f"{i:03d}.png")

    root = _one_trial(tmp_path / "i", mods, {"trial_1/cam": images,
                                             "trial_1/feat.npy": lambda p: np.save(p, np.arange(4.0))})
    rs = NativeDataset(root)
    t = rs.trials("press")[0]
    assert rs.length(t, "cam") == 10 and rs.read(t, "feat").tolist() == [0, 1, 2, 3]
    chunks = list(rs.read_frames(t, "cam", 5, size=20))
    frames = np.concatenate(chunks)
    assert frames.shape == (5, 20, 30, 3)  # shorter side 20, as decoded
    assert np.all(np.diff(frames[:, 0, 0, 0].astype(int)) > 0)  # in name order


_PEAK = """
import resource, sys, numpy as np
sys.path.insert(0, {tests!r})
from fakes import FakeVision
from mosaic.registry import FROZEN_ENCODERS
class Sized(FakeVision):
    input_size = 224
FROZEN_ENCODERS.register("raw-fake-vision", Sized)
from mosaic.data.layouts.native import NativeDataset
from mosaic.data.raw.extract import ExtractOptions, extract
for root in {roots!r}:  # the short one first: the peak after it is the baseline
    out = extract(NativeDataset(root), cache_dir=root + "-cache", opts=ExtractOptions(progress=False))
    assert out["look"].modalities["cam"].shape == (1, 6), out["look"].modalities["cam"].shape
    print("PEAK", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def test_a_long_video_streams_in_bounded_memory(tmp_path) -> None:
    """A 60 s 640x480 video is extracted with less than 500 MB more peak memory than a 6 s one
    (decoded whole, its 480 frames would be 440 MB of uint8, 1.8 GB as float)."""
    def frames(n):
        f = np.zeros((480, 640, 3), np.uint8)
        for i in range(n):
            f[:] = (3 * i) % 200
            f[100:200, (4 * i) % 500:(4 * i) % 500 + 100] = 250
            yield f

    roots = []
    for seconds in (6, 60):
        root = tmp_path / f"v{seconds}"
        write_video(root / "look" / "x_1" / "trial_1" / "cam.mp4", frames(8 * seconds), 8, preset="ultrafast")
        write_json(root / METADATA, {
            "format": "mosaic-native", "version": 2,
            "modalities": {"cam": {"kind": "frames", "rate": 8, "encoder": "raw-fake-vision"}},
            "behaviors": {"look": {"modalities": ["cam"], "objects": ["x_1"], "trials": [1]}},
            "objects": {o: {"category": o[0]} for o in OBJECTS}})
        roots.append(str(root))
    code = _PEAK.format(tests=str(TESTS), roots=roots)
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    short, long = (int(x.split()[0]) * 1024 for x in done.stdout.split("PEAK")[1:])  # ru_maxrss: KiB on Linux
    print("peak bytes", json.dumps({"6 s": short, "60 s": long}))
    assert long - short < 500e6


def test_data_preview_writes_a_contact_sheet_of_one_trial(both, fake_encoders, tmp_path) -> None:
    import contextlib
    import io

    from PIL import Image

    from mosaic.cli import main

    out = tmp_path / "sheet.png"
    with contextlib.redirect_stdout(io.StringIO()) as said:
        assert main(["data", "preview", str(both["files"]), "--trial", "mug_1_t2", "--out", str(out)]) == 0
    assert f"wrote {out}" in said.getvalue()
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] >= 800 and im.size[1] >= 400  # frames, spectrogram, wrench
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["data", "preview", str(both["files"]), "--trial", "anvil_t1", "--out", str(out)])
    assert rc != 0 and "no usable trial 'anvil_t1'" in err.getvalue() and "brick_1_t1" in err.getvalue()


def test_data_check_reports_durations_rates_dropped_frames_and_clipping(both, fake_encoders) -> None:
    from mosaic.data.loading import LAYOUTS

    report, rc = check_dataset("native", both["files"])
    cam = report["behaviors"]["squeeze"]["modalities"]["camera"]
    mic = report["behaviors"]["squeeze"]["modalities"]["mic"]
    assert rc == 0 and cam["declared_rate"] == 30 and cam["found_rates"] == [30.0, 30.0]
    assert cam["dropped_frames"] == 0 and 1.6 <= cam["mean_seconds"] <= 2.4 and mic["clipped_samples"] == 0
    text = LAYOUTS.get("native").format_check(report)
    assert "camera (mean length" in text and "at 30/s declared, 30/s found, 0 dropped frames" in text
    assert "0 clipped samples" in text
