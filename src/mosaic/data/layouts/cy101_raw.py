"""The raw CY101 download layout (Sinapov et al.): JPEG frames, WAV sound and joint-torque text
files.

::

    <root>/rc_data/<object>/trial_1/exec_<k>/<behavior>/proprioception/ttrq0.txt
        tab-separated lines: timestamp, then 7 joint torques (about 500 Hz)
    <root>/rc_data/<object>/trial_1/exec_<k>/<behavior>/hearing/*.wav        44.1 kHz PCM
    <root>/vision_data_part<1..4>/<object>/trial_1/exec_<k>/<behavior>/*.jpg  320x240 frames at 10 fps

``exec_<k>`` is trial ``k`` (1..5). Missing recordings, truncated WAV data, undecodable JPEGs and
torque files without usable lines are reported by name and the trial left out; a torque file whose
last line was cut off is repaired (the partial line dropped, counted). Behaviors outside CY101's ten
(e.g. ``pre_tap_look``) are ignored. :func:`mosaic.data.layouts.native.convert_to_native` turns it
into the native layout. """

from __future__ import annotations

import os
import wave
from pathlib import Path

import numpy as np

from mosaic.catalog import BEHAVIORS, Catalog, load_catalog
from mosaic.data.layouts.recordings import (
    HAPTIC_CHANNELS,
    LayoutIssues,
    RecordingError,
    RecordingSet,
    Source,
    Trial,
    files_identity,
    stat_identity,
)

RC_DATA = "rc_data"
VISION_PARTS = tuple(f"vision_data_part{i}" for i in range(1, 5))
TRIAL_DIR = "trial_1"
TORQUES = Path("proprioception") / "ttrq0.txt"


def _dirs(path: Path) -> list[str]:
    try:
        return sorted(e.name for e in os.scandir(path) if e.is_dir())
    except FileNotFoundError:
        return []


def _files(path: Path, suffix: str) -> list[Path]:
    try:
        return sorted(Path(e.path) for e in os.scandir(path) if e.is_file() and e.name.lower().endswith(suffix))
    except (FileNotFoundError, NotADirectoryError):
        return []


def read_wav(path: Path) -> tuple[np.ndarray, int]:
    """``(samples,)`` or ``(samples, channels)`` float32 in [-1, 1] and the rate; RecordingError if
    truncated."""
    try:
        with wave.open(str(path), "rb") as w:
            n, ch, width, rate = w.getnframes(), w.getnchannels(), w.getsampwidth(), w.getframerate()
            data = w.readframes(n)
    except (wave.Error, EOFError, OSError) as e:
        raise RecordingError(f"{path}: not a readable WAV file ({e})", "corrupt") from e
    got = len(data) // (ch * width) if ch * width else 0
    if got < n:
        raise RecordingError(f"{path}: truncated WAV ({got} of {n} frames present)", "truncated")
    if got == 0:
        raise RecordingError(f"{path}: WAV file holds no samples", "truncated")
    if width == 1:
        a = (np.frombuffer(data, np.uint8).astype(np.float32) - 128) / 128
    elif width == 2:
        a = np.frombuffer(data, "<i2").astype(np.float32) / 32768
    elif width == 3:
        b = np.frombuffer(data, np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        a = (np.where(v >= 1 << 23, v - (1 << 24), v)).astype(np.float32) / (1 << 23)
    elif width == 4:
        a = np.frombuffer(data, "<i4").astype(np.float32) / (1 << 31)
    else:  # pragma: no cover - wave only yields 1..4
        raise RecordingError(f"{path}: unsupported sample width {width}", "corrupt")
    a = a.reshape(-1, ch)
    return (a[:, 0] if ch == 1 else a), rate


def wav_length(path: Path) -> int:
    try:
        with wave.open(str(path), "rb") as w:
            return w.getnframes()
    except (wave.Error, EOFError, OSError):
        return 0


def wav_rate(path: Path) -> int:
    try:
        with wave.open(str(path), "rb") as w:
            return w.getframerate()
    except (wave.Error, EOFError, OSError):
        return 0


def read_torques(path: Path) -> tuple[np.ndarray, int]:
    """``(samples, 7)`` float32 torques and the number of dropped (ragged / non-numeric) lines."""
    try:
        text = path.read_text(errors="replace")
    except OSError as e:
        raise RecordingError(f"{path}: cannot read ({e})", "corrupt") from e
    width = HAPTIC_CHANNELS + 1
    rows, dropped = [], 0
    for ln in text.splitlines():
        if not ln.strip():
            continue
        f = ln.split()
        if len(f) != width:
            dropped += 1
            continue
        try:
            rows.append([float(x) for x in f[1:]])
        except ValueError:
            dropped += 1
    if len(rows) < 2:
        raise RecordingError(f"{path}: {len(rows)} usable torque lines (of {len(rows) + dropped})", "truncated")
    return np.asarray(rows, dtype=np.float32), dropped


def read_frames(paths: list[Path]) -> np.ndarray:
    """``(frames, H, W, 3)`` uint8 from JPEG files; RecordingError naming an undecodable or
    odd-sized one."""
    from PIL import Image

    frames = []
    for p in paths:
        try:
            with Image.open(p) as im:
                im.load()
                frames.append(np.asarray(im.convert("RGB")))
        except (OSError, ValueError, SyntaxError) as e:
            raise RecordingError(f"{p}: undecodable image ({e})", "truncated") from e
    shapes = {f.shape for f in frames}
    if len(shapes) > 1:
        raise RecordingError(f"{paths[0].parent}: frames of different sizes {sorted(shapes)}", "corrupt")
    return np.stack(frames)


class RawCY101Dataset(RecordingSet):
    """The raw CY101 download, indexed without reading any recording."""

    format = "raw"

    def __init__(self, root: str | Path, catalog: Catalog | None = None) -> None:
        super().__init__(root, catalog or load_catalog())
        if not (self.root / RC_DATA).is_dir() and not any((self.root / p).is_dir() for p in VISION_PARTS):
            raise FileNotFoundError(f"not a raw CY101 download: {self.root} has neither {RC_DATA}/ nor "
                                    "vision_data_part<1..4>/")
        self._vision_dirs = self._find_vision()

    def _find_vision(self) -> dict[tuple[str, str, int], Path]:
        found = {}
        for part in VISION_PARTS:
            for obj in _dirs(self.root / part):
                base = self.root / part / obj / TRIAL_DIR
                for ex in _dirs(base):
                    if not ex.startswith("exec_"):
                        continue
                    for b in _dirs(base / ex):
                        found.setdefault((b, obj, int(ex[5:])), base / ex / b)
        return found

    def _objects(self) -> list[str]:
        objs = set(_dirs(self.root / RC_DATA))
        objs.update(o for (_, o, _) in self._vision_dirs)
        return sorted(objs)

    def behaviors(self) -> list[str]:
        have = {b for (b, _, _) in self._vision_dirs}
        for obj in _dirs(self.root / RC_DATA):
            base = self.root / RC_DATA / obj / TRIAL_DIR
            for ex in _dirs(base):
                have.update(_dirs(base / ex))
        return [b for b in BEHAVIORS if b in have]

    def _index(self, behavior: str, issues: LayoutIssues) -> list[Trial]:
        mods = self.modalities(behavior)
        out = []
        for obj in self._objects():
            if not self.keep_object(obj, issues, obj):
                continue
            for k in range(1, 6):
                rc = self.root / RC_DATA / obj / TRIAL_DIR / f"exec_{k}" / behavior
                srcs, absent = {}, []
                vdir = self._vision_dirs.get((behavior, obj, k))
                jpgs = _files(vdir, ".jpg") if vdir else []
                if jpgs:
                    srcs["vision"] = Source(vdir, files_identity(jpgs))
                else:
                    absent.append("vision")
                if "audio" in mods:
                    wavs = _files(rc / "hearing", ".wav")
                    if wavs:
                        srcs["audio"] = Source(wavs[0], stat_identity(wavs[0]))
                    else:
                        absent.append("audio")
                if "haptic" in mods:
                    tq = rc / TORQUES
                    if tq.is_file():
                        srcs["haptic"] = Source(tq, stat_identity(tq))
                    else:
                        absent.append("haptic")
                if absent:
                    issues.missing.append(f"{obj}_t{k} ({', '.join(absent)} missing)")
                    continue
                out.append(Trial(behavior, obj, k, srcs))
        return out

    def read(self, trial: Trial, modality: str) -> np.ndarray:
        src = trial.sources[modality]
        if modality == "vision":
            return read_frames(_files(src.path, ".jpg"))
        if modality == "audio":
            return read_wav(src.path)[0]
        a, dropped = read_torques(src.path)
        note = f"haptic:{trial.name} ({dropped} malformed torque line{'s' * (dropped > 1)} dropped)"
        repaired = self.issues(trial.behavior).repaired
        if dropped and note not in repaired:
            repaired.append(note)
        return a

    def length(self, trial: Trial, modality: str) -> int:
        src = trial.sources[modality]
        if modality == "vision":
            return len(_files(src.path, ".jpg"))
        if modality == "audio":
            return wav_length(src.path)
        raise NotImplementedError("haptic lengths are not needed: torques are resampled by count")

    def audio_rate(self, trial: Trial) -> int:
        return wav_rate(trial.sources["audio"].path) or 44100


def raw_catalog(config) -> Catalog:
    """The catalog of the raw layout: CY101's."""
    return load_catalog()
