"""What every raw layout offers: the trials of a behavior, where each modality lives, and how to
read it.

A layout (binary, native, raw CY101) is a :class:`RecordingSet`; the one extraction path in
``mosaic.data.raw.extract`` turns any of them into ``{behavior: BehaviorData}``. Missing recordings
are named in :class:`LayoutIssues`, defective ones (truncated, corrupt) raise
:class:`RecordingError` when read and are reported and dropped, never fatal. """

from __future__ import annotations

import hashlib
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mosaic.catalog import Catalog
from mosaic.catalog.names import cy101_behavior_modalities
from mosaic.data.raw.preprocess import (
    DEFAULT_AUDIO_RATE,
    HAPTIC_HZ,
    VIDEO_FPS,
    BehaviorTiming,
    resample_video,
)

MODALITIES: tuple[str, ...] = ("vision", "audio", "haptic")
#: the kinds of CY101's modalities (a dataset of its own declares each modality's kind)
MODALITY_KINDS = {"vision": "frames", "audio": "audio", "haptic": "timeseries"}
HAPTIC_CHANNELS = 7

#: the longest trial a dataset may hold or a model may be built for, in seconds (robot interactions
#: last seconds to a minute); it bounds every length derived from a rate: frames, samples and the
#: preprocessed inputs
MAX_TRIAL_SECONDS = 300.0
#: the highest rate (Hz, fps) a modality may declare: above any microphone, camera or force sensor
MAX_RATE = 1_000_000.0
#: the most bytes one recording (an ``.npz`` member) may hold once decompressed, whatever its shape
MAX_MEMBER_BYTES = 2 << 30
#: the modalities of one trial must agree on its duration: within this fraction of the longest, or
#: 0.5 s
DURATION_TOLERANCE = 0.25


class RecordingError(ValueError):
    """One recording cannot be used (truncated, corrupt, wrong shape); ``kind`` is a short tag."""

    def __init__(self, message: str, kind: str = "defective") -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class Source:
    """Where one modality of one trial lives; ``identity`` names its content for the feature
    cache."""

    path: Path
    identity: str
    member: str | None = None


@dataclass
class Trial:
    """One execution of a behavior on an object (``trial`` is 1..5) and its per-modality sources."""

    behavior: str
    object: str
    trial: int
    sources: dict[str, Source]

    @property
    def name(self) -> str:
        return f"{self.object}_t{self.trial}"


@dataclass
class LayoutIssues:
    """What a behavior's files lack or had repaired, each item named (``<modality>:<object>_t<k>
    (why)``)."""

    missing: list[str] = field(default_factory=list)
    defective: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    repaired: list[str] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {k: list(v) for k, v in self.__dict__.items()}


def inside(path: Path, root: Path) -> bool:
    """Whether ``path`` (links followed) lies inside ``root``: a link out of the dataset is never
    read."""
    try:
        return Path(path).resolve().is_relative_to(Path(root).resolve())
    except (OSError, RuntimeError):  # a dangling or looping link is no file of the dataset either
        return False


def refuse_outside(path: Path, root: Path) -> None:
    """Raise for a metadata file that links out of its dataset root."""
    if not inside(path, root):
        raise RecordingError(f"{path} links outside the dataset root {root}; refused", "refused")


def duration_problem(durations: dict[str, float], compare: bool = True) -> str | None:
    """Why a trial's modalities' durations (seconds: length over declared rate) cannot be used: one
    longer than :data:`MAX_TRIAL_SECONDS`, or (``compare``) two that disagree beyond
    :data:`DURATION_TOLERANCE` (a wrong declared rate); None when they are fine."""
    for m, s in durations.items():
        if s > MAX_TRIAL_SECONDS:
            return f"{m} lasts {s:.4g} s at its declared rate, more than the {MAX_TRIAL_SECONDS:g} s a trial may last"
    if compare and len(durations) > 1:
        (lo, a), (hi, b) = min(durations.items(), key=lambda x: x[1]), max(durations.items(), key=lambda x: x[1])
        if b - a > max(0.5, DURATION_TOLERANCE * b):
            return f"{hi} lasts {b:.4g} s but {lo} {a:.4g} s at their declared rates (is a rate wrong?)"
    return None


def timing_problem(t: BehaviorTiming) -> str | None:
    """Why a behavior's target lengths cannot be used (a model folder's ``timing``): non-finite or
    non-positive fields, a rate above :data:`MAX_RATE`, a duration above :data:`MAX_TRIAL_SECONDS`,
    preprocessed lengths above those of the longest trial at mosaic's rates; None when they are
    fine."""
    fields = {k: v for k, v in t.to_json().items() if v is not None}
    bad = next((k for k, v in fields.items() if isinstance(v, bool) or not isinstance(v, (int, float))
                or not math.isfinite(v) or v <= 0), None)
    if bad:
        return f"{bad} must be a finite number > 0, got {fields[bad]!r:.40}"
    fast = next((k for k in ("audio_rate", "video_fps", "haptic_hz", "source_fps") if fields[k] > MAX_RATE), None)
    if fast:
        return f"{fast} {fields[fast]:g} is above the highest rate mosaic takes ({MAX_RATE:g})"
    seconds = {"avg_frames": t.duration} | ({"avg_audio_samples": t.avg_audio_samples / t.audio_rate}
                                            if t.avg_audio_samples is not None else {})
    long = next((k for k, s in seconds.items() if s > MAX_TRIAL_SECONDS), None)
    if long:
        return f"{long} {fields[long]:g} makes a trial of {seconds[long]:.4g} s (at most {MAX_TRIAL_SECONDS:g})"
    if t.video_frames > MAX_TRIAL_SECONDS * VIDEO_FPS or t.haptic_samples > MAX_TRIAL_SECONDS * HAPTIC_HZ:
        return f"video_fps {t.video_fps:g} / haptic_hz {t.haptic_hz:g} resample longer than a trial may last"
    return None


def stat_identity(path: Path) -> str:
    """``path:size:mtime_ns`` of a file: changes whenever the file is rewritten."""
    st = path.stat()
    return f"{path.resolve()}:{st.st_size}:{st.st_mtime_ns}"


def files_identity(paths: list[Path]) -> str:
    """One identity for a set of files (e.g. a folder of frames): hash of names, sizes and
    mtimes."""
    h = hashlib.sha256()
    for p in paths:
        st = os.stat(p)
        h.update(f"{p.name}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    root = paths[0].parent.resolve() if paths else ""
    return f"{root}:{len(paths)}:{h.hexdigest()[:32]}"


class SpecDescribed:
    """The behaviors and modalities of a dataset described by a version-2 spec (its ``described``
    document and ``specs``, ``{modality: ModalitySpec}``): what the adapters share. Listed before
    :class:`RecordingSet` among a layout's bases."""

    described: dict
    specs: dict

    def behaviors(self) -> list[str]:
        return list(self.described["behaviors"])

    def modalities(self, behavior: str) -> list[str]:
        return list(self.described["behaviors"][behavior]["modalities"])

    def modality_kind(self, modality: str) -> str:
        return self.specs[modality].kind

    def rate(self, modality: str) -> float | None:
        return self.specs[modality].rate

    def channels(self, modality: str) -> int:
        return self.specs[modality].shape[1]

    def frozen_encoder(self, modality: str) -> str | None:
        return self.specs[modality].encoder


class RecordingSet(ABC):
    """A dataset on disk in one layout; subclasses index it and read single recordings."""

    format: str = ""

    def __init__(self, root: str | Path, catalog: Catalog) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.format} dataset not found: {self.root} is not a directory")
        self.catalog = catalog
        self._issues: dict[str, LayoutIssues] = {}
        self._trials: dict[str, list[Trial]] = {}

    # --- to implement
    # -------------------------------------------------------------------------------------
    @abstractmethod
    def behaviors(self) -> list[str]:
        """The behaviors this dataset has, in the dataset's order."""

    @abstractmethod
    def _index(self, behavior: str, issues: LayoutIssues) -> list[Trial]:
        """All trials of ``behavior`` whose every modality file exists; the others named in
        ``issues``."""

    @abstractmethod
    def read(self, trial: Trial, modality: str) -> np.ndarray:
        """The recording as stored: vision ``(F, H, W, 3)`` uint8, audio ``(S,)``/``(S, C)``, haptic
        ``(N, 7)``."""

    @abstractmethod
    def length(self, trial: Trial, modality: str) -> int:
        """Frames / samples of a recording, read cheaply (headers, file counts)."""

    def audio_rate(self, trial: Trial) -> int:
        return DEFAULT_AUDIO_RATE

    def read_frames(self, trial: Trial, modality: str, n_frames: int, size: int | None = None,
                    antialias: bool = True) -> Iterator[np.ndarray]:
        """A frames modality resampled in time to ``n_frames``: chunks of ``(f, H, W, 3)`` uint8
        frames, in order, ``n_frames`` in all.

        The default reads the recording whole and resamples it (``resample_video``), ignoring
        ``size`` (the encoder resizes); layouts of video files override it to decode frame by frame,
        resized to a shorter side of ``size`` as they are decoded (:meth:`decode_params` then says
        so in the cache keys). """
        frames = self.read(trial, modality)
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
            raise RecordingError(f"{modality} must be (frames, H, W, 3) uint8, got {frames.shape} {frames.dtype}",
                                 "corrupt")
        yield resample_video(frames, n_frames, antialias)

    def decode_params(self, trial: Trial, modality: str, size: int | None) -> dict:
        """What :meth:`read_frames` does beyond the default read-and-resample (it enters the
        feature cache's keys; empty for the default)."""
        return {}

    def recording_stats(self, trial: Trial, modality: str) -> dict | None:
        """What ``data check`` reports of a recording beyond its shape (rate found against
        declared, dropped frames, clipped samples); None where the layout knows nothing more."""
        return None

    def texts(self, behavior: str, obj: str) -> list[str] | None:
        """The stored descriptions of an object under a behavior (``text.txt``), None where there
        are none."""
        return None

    # --- shared
    # -------------------------------------------------------------------------------------------
    def modalities(self, behavior: str) -> list[str]:
        """The modalities recorded for ``behavior`` (CY101's layouts: its own per behavior)."""
        return cy101_behavior_modalities(behavior)

    def modality_kind(self, modality: str) -> str:
        """``frames``, ``audio``, ``timeseries`` or ``vector``."""
        return MODALITY_KINDS[modality]

    def rate(self, modality: str) -> float | None:
        """Declared frames per second / samples per second of a modality (None: not a time
        signal)."""
        return VIDEO_FPS if modality == "vision" else None

    def channels(self, modality: str) -> int:
        """Channels of a time series (CY101's joint torques: 7)."""
        return HAPTIC_CHANNELS

    def recording_spec(self) -> dict | None:
        """What a folder of new objects' trials needs to be read as this dataset's (None: such folders are read
        in the native layout's version 1)."""
        return None

    def frozen_encoder(self, modality: str) -> str | None:
        """The frozen encoder the dataset declares for a modality (None: the run's
        ``--vision/--audio-encoder``)."""
        return None

    def trials(self, behavior: str) -> list[Trial]:
        if behavior not in self._trials:
            issues = LayoutIssues()
            found = self._index(behavior, issues)
            self._trials[behavior] = [t for t in found if self._inside_root(t, issues)]
            self._issues[behavior] = issues
        return self._trials[behavior]

    def _inside_root(self, trial: Trial, issues: LayoutIssues) -> bool:
        """False (reported as refused) for a trial with a file, a folder or a folder's entry linking
        out of the dataset root (``ln -s /etc/passwd ...`` must never be read, nor copied by a
        converter)."""
        for m, src in trial.sources.items():
            bad = None if inside(src.path, self.root) else src.path
            if bad is None and src.path.is_dir():
                bad = next((Path(e.path) for e in os.scandir(src.path)
                            if e.is_symlink() and not inside(Path(e.path), self.root)), None)
            if bad is not None:
                issues.refused.append(f"{m}:{trial.name} ({bad} links outside the dataset root)")
                return False
        return True

    def read_lines(self, behavior: str, path: Path) -> list[str] | None:
        """The non-empty lines of a text file of the dataset (None where there is none); a file
        linking out of the root is refused and reported in the behavior's issues."""
        if not path.is_file():
            return None
        if not inside(path, self.root):
            self.issues(behavior).refused.append(f"text:{path} (links outside the dataset root)")
            return None
        return [ln.rstrip() for ln in path.read_text().splitlines() if ln.strip()]

    def notes(self, behavior: str) -> list[str]:
        """Warnings about a behavior's trials that leave them usable (e.g. a declared rate nothing
        can confirm)."""
        return []

    def streams(self, behavior: str) -> dict[str, dict]:
        """Per timed modality of a behavior's usable trials, what the recordings' timestamps say:
        ``{"declared_rate", "found_rate" (None: no timestamps), "dropped"}``; empty for layouts
        without timestamps."""
        return {}

    def issues(self, behavior: str) -> LayoutIssues:
        self.trials(behavior)
        return self._issues[behavior]

    def timing(self, behavior: str) -> BehaviorTiming:
        """Average lengths over the behavior's trials (the paper's per-behavior targets)."""
        trials = self.trials(behavior)
        if not trials:
            raise ValueError(f"{self.format} dataset {self.root}: no usable trial of {behavior}")
        mods = self.modalities(behavior)
        kinds = {m: self.modality_kind(m) for m in mods}
        video = next((m for m in mods if kinds[m] == "frames"), None)
        sound = next((m for m in mods if kinds[m] == "audio"), None)
        audio = [self.length(t, sound) for t in trials] if sound else None
        rates = {self.audio_rate(t) for t in trials} if audio else {DEFAULT_AUDIO_RATE}
        if len(rates) > 1:
            raise ValueError(f"{behavior}: audio recorded at several rates {sorted(rates)}; convert them first")
        if video is not None:  # the duration: average frame count over the declared camera rate
            frames = [self.length(t, video) for t in trials]
            return BehaviorTiming(avg_frames=float(np.mean(frames)),
                                  avg_audio_samples=float(np.mean(audio)) if audio else None,
                                  audio_rate=int(rates.pop()), source_fps=float(self.rate(video)))
        timed = next((m for m in mods if kinds[m] in ("timeseries", "audio") and self.rate(m)), None)
        if timed is None:  # feature vectors only: no time axis
            return BehaviorTiming(avg_frames=1.0, audio_rate=int(rates.pop()))
        seconds = float(np.mean([self.length(t, timed) for t in trials])) / float(self.rate(timed))
        return BehaviorTiming(avg_frames=seconds * VIDEO_FPS, avg_audio_samples=float(np.mean(audio)) if audio
                              else None, audio_rate=int(rates.pop()))

    def keep_object(self, obj: str, issues: LayoutIssues, what: str) -> bool:
        """False (and reported as excluded) for ``no_object`` and objects outside the catalog."""
        if obj in self.catalog.objects:
            return True
        issues.excluded.append(f"{what} ({'no object' if obj == 'no_object' else 'not in the catalog'})")
        return False

    def select(self, behaviors: list[str] | None) -> list[str]:
        have = self.behaviors()
        if behaviors is None:
            return have
        wanted = [self.catalog.check_behavior(b) for b in behaviors]
        absent = [b for b in wanted if b not in have]
        if absent:
            raise ValueError(f"{self.format} dataset {self.root} has no {', '.join(absent)} "
                             f"(it has: {', '.join(have) or 'none'})")
        return wanted
