"""The paper's temporal preprocessing: every trial of a behavior is brought to the behavior's
average length.

Per behavior the duration is ``avg_frames / fps`` s (the camera's declared rate, CY101's 10 fps);
each trial's video is resampled in time to 10 fps over that duration (``avg_frames`` frames for
CY101), its time series (joint torques) to 50 Hz over that duration (``T = int(50 * duration)`` x
channels) and its audio to the behavior's average sample count. Resampling is linear interpolation
at sample centres with a Gaussian anti-alias filter when shortening, as ``skimage.transform.resize``
does in the reference code. """

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

VIDEO_FPS = 10.0
HAPTIC_HZ = 50.0
DEFAULT_AUDIO_RATE = 44100


@dataclass(frozen=True)
class BehaviorTiming:
    """Target lengths of one behavior: video frames, haptic samples, audio samples (and the audio
    rate)."""

    avg_frames: float
    avg_audio_samples: float | None = None
    audio_rate: int = DEFAULT_AUDIO_RATE
    video_fps: float = VIDEO_FPS  # the rate video is resampled to
    haptic_hz: float = HAPTIC_HZ  # the rate time series are resampled to
    source_fps: float = VIDEO_FPS  # the camera's declared rate (``avg_frames`` are at this rate)

    @property
    def duration(self) -> float:
        """Seconds: average frame count over the camera's frame rate."""
        return self.avg_frames / self.source_fps

    @property
    def video_frames(self) -> int:
        return _count(self.video_fps * self.duration)

    @property
    def haptic_samples(self) -> int:
        return _count(self.haptic_hz * self.duration)

    @property
    def audio_samples(self) -> int:
        if self.avg_audio_samples is None:
            raise ValueError("this behavior has no audio: no average audio sample count")
        return _count(self.avg_audio_samples)

    def to_json(self) -> dict:
        return asdict(self)


def _count(x: float) -> int:
    """``int(x)`` as the reference code, robust to ``47.99999`` float error; at least 1."""
    return max(1, int(np.floor(x + 1e-6)))


def resample_time(x: np.ndarray, length: int, antialias: bool = True) -> np.ndarray:
    """Resample ``x`` along axis 0 to ``length`` samples (float32; other axes untouched).

    Sample ``i`` of the output is taken at input position ``(i + 0.5) * n / length - 0.5`` (centres
    aligned, ends clamped), linearly interpolated; when shortening by a factor ``s > 1`` the input
    is first smoothed with a Gaussian of sigma ``(s - 1) / 2`` (skimage's anti-aliasing). """
    x = np.asarray(x)
    if x.ndim == 0 or x.shape[0] == 0:
        raise ValueError(f"cannot resample an empty signal of shape {x.shape}")
    if length < 1:
        raise ValueError(f"target length must be >= 1, got {length}")
    n = x.shape[0]
    xf = x.astype(np.float32, copy=False)
    if n == length:
        return xf.copy() if xf is x else xf
    scale = n / length
    if antialias and scale > 1:
        xf = gaussian_filter1d(xf, sigma=(scale - 1) / 2, axis=0, mode="nearest")
    pos = np.clip((np.arange(length) + 0.5) * scale - 0.5, 0, n - 1)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, n - 1)
    w = (pos - lo).astype(np.float32).reshape((-1,) + (1,) * (x.ndim - 1))
    return xf[lo] * (1 - w) + xf[hi] * w


def resample_video(frames: np.ndarray, length: int, antialias: bool = True) -> np.ndarray:
    """``(F, H, W, 3)`` uint8 frames -> ``(length, H, W, 3)`` uint8, blended in time."""
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"video must be (frames, H, W, 3), got shape {frames.shape}")
    out = resample_time(frames, length, antialias)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def fill_nan_time(x: np.ndarray) -> tuple[np.ndarray, int]:
    """Linearly interpolate NaN/inf samples along axis 0 per channel; ``(repaired, n_repaired)``.

    A channel that is non-finite throughout is left NaN (repaired later with the training-fold
    mean). """
    x = np.array(x, dtype=np.float32)
    bad = ~np.isfinite(x)
    n_bad = int(bad.sum())
    if not n_bad:
        return x, 0
    flat = x.reshape(x.shape[0], -1)
    badf = bad.reshape(x.shape[0], -1)
    t = np.arange(x.shape[0])
    fixed = 0
    for c in np.flatnonzero(badf.any(0)):
        good = ~badf[:, c]
        if good.any():
            flat[badf[:, c], c] = np.interp(t[badf[:, c]], t[good], flat[good, c])
            fixed += int(badf[:, c].sum())
        else:
            flat[:, c] = np.nan
    return flat.reshape(x.shape), fixed


def to_mono(audio: np.ndarray) -> np.ndarray:
    """1-D float32 waveform: channels averaged; integer PCM scaled to [-1, 1]."""
    a = np.asarray(audio)
    if a.dtype.kind in "iu":
        info = np.iinfo(a.dtype)
        a = (a.astype(np.float32) - (info.max + info.min + 1) / 2) / ((info.max - info.min + 1) / 2)
    if a.ndim == 2:
        a = a.mean(axis=1)
    if a.ndim != 1:
        raise ValueError(f"audio must be 1-D (or samples x channels), got shape {a.shape}")
    return a.astype(np.float32, copy=False)
