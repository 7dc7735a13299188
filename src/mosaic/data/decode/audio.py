"""Audio files (``.wav``, ``.flac``, ``.ogg``) with soundfile: probed from their headers, read whole or
one trial window at a time."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.data.decode.errors import DecodeError
from mosaic.extras import require

AUDIO_EXTENSIONS = (".wav", ".flac", ".ogg")
#: a sample at or beyond this magnitude is clipped (16-bit full scale is 32767 / 32768)
CLIP_LEVEL = 32767 / 32768


@dataclass(frozen=True)
class AudioInfo:
    """An audio file's header: its sample rate, frames (samples per channel), channels and
    encoding."""

    path: Path
    rate: int
    frames: int
    channels: int
    subtype: str


def probe_audio(path: Path) -> AudioInfo:
    """The header of an audio file.

    Raises:
        DecodeError: not an audio file soundfile reads, naming it.
    """
    sf = require("soundfile", "data", "reading audio files")

    try:
        info = sf.info(str(path))
    except (RuntimeError, sf.LibsndfileError, OSError) as e:
        raise DecodeError(f"{path}: not a readable audio file ({e})") from e
    return AudioInfo(Path(path), int(info.samplerate), int(info.frames), int(info.channels), str(info.subtype))


def window_frames(info: AudioInfo, window: tuple[float, float] | None) -> tuple[int, int]:
    """``(start, stop)`` sample indices of a trial window (the whole file without one)."""
    if window is None:
        return 0, info.frames
    start, stop = int(round(window[0] * info.rate)), min(info.frames, int(round(window[1] * info.rate)))
    if stop <= start:
        raise DecodeError(f"{info.path}: the window [{window[0]:g}, {window[1]:g}) s holds no sample (the file "
                          f"lasts {info.frames / info.rate:.3f} s)")
    return start, stop


def read_audio(info: AudioInfo, window: tuple[float, float] | None = None) -> np.ndarray:
    """The samples of ``window``: ``(samples,)`` or ``(samples, channels)`` float32 in [-1, 1].

    Raises:
        DecodeError: the data cannot be read (a truncated or corrupt file), naming it.
    """
    sf = require("soundfile", "data", "reading audio files")

    start, stop = window_frames(info, window)
    try:
        a, _ = sf.read(str(info.path), start=start, stop=stop, dtype="float32", always_2d=False)
    except (RuntimeError, sf.LibsndfileError, OSError) as e:
        raise DecodeError(f"{info.path}: cannot read its samples ({e})") from e
    if len(a) < stop - start:
        raise DecodeError(f"{info.path}: holds {len(a)} of the {stop - start} samples its header declares "
                          "(truncated)")
    return a


def clipped_samples(a: np.ndarray) -> int:
    """Samples at full scale or beyond (:data:`CLIP_LEVEL`)."""
    return int(np.sum(np.abs(np.asarray(a, np.float32)) >= CLIP_LEVEL))


def write_audio(path: Path, samples: np.ndarray, rate: int, subtype: str = "PCM_16") -> Path:
    """Write float samples in [-1, 1] as an audio file (16-bit WAV by default)."""
    sf = require("soundfile", "data", "reading audio files")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sf.write(str(path), np.clip(np.asarray(samples, np.float32), -1, 1), int(rate), subtype=subtype)
    return path
