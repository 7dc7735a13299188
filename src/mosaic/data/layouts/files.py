"""File trials of the native layout: one file per modality, as labs record them.

::

    <root>/<behavior>/<object>/trial_<k>/<modality>.mp4|.webm|.mkv|.avi|.mov   frames (PyAV)
    <root>/<behavior>/<object>/trial_<k>/<modality>/*.jpg|*.png                frames at the declared rate
    <root>/<behavior>/<object>/trial_<k>/<modality>.wav|.flac|.ogg             audio (soundfile)
    <root>/<behavior>/<object>/trial_<k>/<modality>.csv|.parquet               time series (a header of the
                                                                               declared channels; ``timestamp``)
    <root>/<behavior>/<object>/trial_<k>/<modality>.npy                        feature vector

A modality's ``file`` pattern in ``mosaic_dataset.json`` (``{behavior}``, ``{object}``, ``{trial}``,
``{modality}``, relative to the root; without an extension every one of its kind's is tried) names
other files; a behavior's ``windows`` (``{object: [[t0, t1], ...]}``, one per trial) cut one long
recording into trials. Each recording is probed from its headers (packets, not frames, for video)
when the dataset is indexed; it is decoded when it is extracted, a video frame by frame. """

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.data.decode import DecodeError
from mosaic.data.decode.audio import AUDIO_EXTENSIONS, clipped_samples, probe_audio, read_audio
from mosaic.data.decode.resample import positions_from_times, stream_resample, to_uint8
from mosaic.data.decode.tables import TABLE_EXTENSIONS, on_grid, read_table
from mosaic.data.decode.video import (
    VIDEO_EXTENSIONS,
    image_files,
    iter_images,
    iter_video,
    probe_images,
    probe_video,
)
from mosaic.data.layouts.recordings import (
    LayoutIssues,
    RecordingError,
    Source,
    Trial,
    duration_problem,
    files_identity,
    stat_identity,
)
from mosaic.data.layouts.spec import ModalitySpec

#: the file extensions of each kind, in the order they are looked for
EXTENSIONS = {"frames": VIDEO_EXTENSIONS, "audio": AUDIO_EXTENSIONS, "timeseries": TABLE_EXTENSIONS,
              "vector": (".npy",)}
DEFAULT_PATTERN = "{behavior}/{object}/trial_{trial}/{modality}"
#: frames per chunk handed to the encoder while a video streams
CHUNK = 16


@dataclass(frozen=True)
class FileRecording:
    """One modality of one file trial: its file (an image folder for frames), the trial window,
    the kind, the shape it has at the declared rate, and what its probe found."""

    path: Path
    kind: str
    window: tuple[float, float] | None
    shape: tuple[int, ...]
    found_rate: float | None = None
    dropped: int = 0
    info: object = None  # the probe (StreamInfo / AudioInfo), reused when the file is read

    @property
    def length(self) -> int:
        return int(self.shape[0]) if self.shape else 0


def trial_folder(root: Path, behavior: str, obj: str, k: int) -> Path:
    return Path(root) / behavior / obj / f"trial_{k}"


def find_file(root: Path, spec: ModalitySpec, pattern: str | None, behavior: str, obj: str, k: int) -> Path | None:
    """Where a modality of trial ``k`` lives (None: nowhere): the pattern's path if it exists, else
    it with each of the kind's extensions."""
    base = root / (pattern or DEFAULT_PATTERN).format(behavior=behavior, object=obj, trial=k, modality=spec.name)
    if base.is_file() or (spec.kind == "frames" and base.is_dir()):
        return base
    for ext in EXTENSIONS[spec.kind]:
        p = base.with_name(base.name + ext)
        if p.is_file():
            return p
    return None


def probe(path: Path, spec: ModalitySpec, window: tuple[float, float] | None) -> FileRecording:
    """A recording's shape at its declared rate from its headers (video packets, audio header,
    table rows).

    Raises:
        DecodeError: unreadable, or at another rate than declared (audio), naming the file.
    """
    if spec.kind == "frames":
        info = probe_images(path, spec.rate, window) if path.is_dir() else probe_video(path, spec.rate, window)
        n = max(1, int(round(info.span * spec.rate)))
        return FileRecording(path, "frames", window, (n, info.height, info.width, 3), info.found_rate,
                             info.dropped, info)
    if spec.kind == "audio":
        info = probe_audio(path)
        if abs(info.rate - spec.rate) > 0.5:
            raise DecodeError(f"{path}: recorded at {info.rate} Hz, declared {spec.rate:g} Hz "
                              f"(modalities.{spec.name}.rate); resample the file or declare its rate")
        from mosaic.data.decode.audio import window_frames

        a, b = window_frames(info, window)
        shape = (b - a,) if info.channels == 1 else (b - a, info.channels)
        return FileRecording(path, "audio", window, shape, float(info.rate), 0, info)
    if spec.kind == "timeseries":
        values, times = read_table(path, spec.channels or ())
        n = len(on_grid(values, times, spec.rate, window))
        found = 1.0 / float(np.median(np.diff(times))) if times is not None else None
        return FileRecording(path, "timeseries", window, (n, values.shape[1]), found)
    try:
        a = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DecodeError(f"{path}: not a readable .npy file ({e})") from e
    return FileRecording(path, "vector", None, tuple(a.shape))


def read(rec: FileRecording, spec: ModalitySpec) -> np.ndarray:
    """The whole recording (frames ``(F, H, W, 3)`` uint8 at full size: for checks and previews of
    short clips; extraction streams with :func:`stream_frames`)."""
    if rec.kind == "frames":
        return np.stack(list(_frames(rec, spec, None)))
    if rec.kind == "audio":
        return read_audio(rec.info, rec.window)
    if rec.kind == "timeseries":
        values, times = read_table(rec.path, spec.channels or ())
        return on_grid(values, times, spec.rate, rec.window)
    return np.load(rec.path, allow_pickle=False)


def _frames(rec: FileRecording, spec: ModalitySpec, size: int | None) -> Iterator[np.ndarray]:
    if rec.path.is_dir():
        return iter_images(rec.info, spec.rate, size)
    return iter_video(rec.info, size)


def stream_frames(rec: FileRecording, spec: ModalitySpec, n_frames: int, size: int | None,
                  antialias: bool = True) -> Iterator[np.ndarray]:
    """``n_frames`` frames evenly spread over the recording's time (its timestamps honoured),
    resized to a shorter side of ``size`` while decoded, in chunks of at most :data:`CHUNK` uint8
    frames; at most a few frames are held at once.

    Raises:
        DecodeError: the file cannot be decoded to its end, naming it.
    """
    info = rec.info
    pos = positions_from_times(info.times, info.start, info.span, n_frames)
    chunk: list[np.ndarray] = []
    try:
        for f in stream_resample(_frames(rec, spec, size), info.frames, pos, antialias):
            chunk.append(to_uint8(f))
            if len(chunk) == CHUNK:
                yield np.stack(chunk)
                chunk = []
    except ValueError as e:
        if isinstance(e, DecodeError):
            raise
        raise DecodeError(f"{rec.path}: {e} (truncated?)") from e
    if chunk:
        yield np.stack(chunk)


def check_stats(rec: FileRecording, spec: ModalitySpec) -> dict:
    """What ``data check`` reports of a file recording: rate found against declared, dropped
    frames, clipped samples (audio is read for these; video is probed, not decoded)."""
    out = {"file": str(rec.path), "declared_rate": spec.rate, "found_rate": rec.found_rate,
           "seconds": rec.length / spec.rate if spec.rate else None, "shape": list(rec.shape)}
    if rec.kind == "frames":
        out["dropped_frames"] = rec.dropped
    if rec.kind == "audio":
        out["clipped_samples"] = clipped_samples(read_audio(rec.info, rec.window))
    return out


def has_images(folder: Path) -> bool:
    return folder.is_dir() and bool(image_files(folder))


def index_trial(root: Path, specs: dict[str, ModalitySpec], behavior: str, obj: str, k: int, mods: list[str],
                window: tuple[float, float] | None) -> tuple[dict[str, FileRecording], list[str], list[str]]:
    """The file recordings of trial ``k``: ``(recordings, missing modalities, defects)``, each
    defect naming its file."""
    recs, missing, bad = {}, [], []
    for m in mods:
        path = find_file(root, specs[m], specs[m].file, behavior, obj, k)
        if path is None:
            missing.append(m)
            continue
        try:
            recs[m] = probe(path, specs[m], window)
        except DecodeError as e:
            bad.append(str(e))
    return recs, missing, bad


def is_file_trial(root: Path, specs: dict[str, ModalitySpec], behavior: str, obj: str, k: int,
                  mods: list[str]) -> bool:
    """Whether trial ``k`` is recorded as files: its folder exists, or a modality's file does."""
    return trial_folder(root, behavior, obj, k).is_dir() or any(
        find_file(root, specs[m], specs[m].file, behavior, obj, k) is not None for m in mods)


def identity(rec: FileRecording) -> str:
    """A file recording's content identity for the feature cache: path, size and mtime (an image
    folder's names, sizes and mtimes), and its trial window."""
    base = files_identity(image_files(rec.path)) if rec.path.is_dir() else stat_identity(rec.path)
    return base + (f":window={rec.window[0]:g}-{rec.window[1]:g}" if rec.window else "")


class FileTrials:
    """What a layout of file trials adds to a :class:`~mosaic.data.layouts.recordings.RecordingSet`
    (the native layout): indexing a trial's files from their headers, streamed frames, the decode
    parameters in the cache keys, ``data check``'s statistics. Expects ``root``, ``specs``,
    ``_files``, ``_shapes``, ``_rate_confirmed``, ``_array_problem`` and ``_durations``."""

    def _index_files(self, behavior: str, obj: str, k: int, mods: list[str], window, issues: LayoutIssues
                     ) -> Trial | None:
        """A file trial (one file per modality, ``mosaic.data.layouts.files``), checked from its
        headers as an ``.npz`` trial is; None (named in ``issues``) when it cannot be used."""
        recs, missing, bad = index_trial(self.root, self.specs, behavior, obj, k, mods,
                                         None if window is None else tuple(window))
        name = f"{obj}_t{k}"
        if missing:
            where = trial_folder(self.root, behavior, obj, k).relative_to(self.root)
            issues.missing.append(f"{name} ({', '.join(missing)} missing in {where})")
            return None
        shapes = {m: r.shape for m, r in recs.items()}
        bad += [f"{recs[m].path}: {why}" for m, shp in shapes.items()
                if (why := self._array_problem(m, shp, np.dtype(np.uint8 if recs[m].kind == "frames"
                                                                else np.float32)))]
        why = None if bad else duration_problem(self._durations(shapes))
        if bad or why:
            issues.defective.append(f"{name} ({'; '.join(bad) or why})")
            return None
        srcs = {}
        for m, r in recs.items():
            src = Source(r.path, identity(r), m)
            self._files[src.identity] = r
            srcs[m] = src
        self._shapes[trial_folder(self.root, behavior, obj, k)] = shapes
        if len(self._durations(shapes)) > 1:
            self._rate_confirmed.update(self._durations(shapes))
        return Trial(behavior, obj, k, srcs)

    def read_frames(self, trial: Trial, modality: str, n_frames: int, size: int | None = None,
                    antialias: bool = True):
        rec = self._files.get(trial.sources[modality].identity)
        if rec is None:
            yield from super().read_frames(trial, modality, n_frames, size, antialias)
            return
        try:
            yield from stream_frames(rec, self.specs[modality], n_frames, size, antialias)
        except DecodeError as e:
            raise RecordingError(str(e), "corrupt") from e

    def decode_params(self, trial: Trial, modality: str, size: int | None) -> dict:
        if trial.sources[modality].identity not in self._files:
            return {}
        return {"stream": "pyav-bilinear-1", "size": size}

    def recording_stats(self, trial: Trial, modality: str) -> dict | None:
        rec = self._files.get(trial.sources[modality].identity)
        if rec is None:
            return None
        try:
            return check_stats(rec, self.specs[modality])
        except DecodeError as e:
            raise RecordingError(str(e), "corrupt") from e

