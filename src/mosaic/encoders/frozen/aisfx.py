"""aiSFX sound-effects embeddings (Ma et al., ISMIR 2022; 512-d): the default offline audio encoder.

Network and weights come from the ``aisfx`` package (``EmbeddingNet('max', 3, 1, 64)`` of its best
"X-Sequential-CE" checkpoint). The front end re-implements aisfx's librosa spectrogram in numpy: audio at
44.1 kHz, peak-normalised, STFT 2048/1024 (Hann, centred, zero padding), power, 96 HTK mel bands (0-22050 Hz,
each filter summing to 1), ``log10(1e4 * mel + 1)``, divided by the paper's maximum 9.4578 ("original" norm).

Layout: librosa returns ``(mels, frames)`` but the network reads ``(frames, mels)`` (Essentia's layout, which
the model was trained on; aisfx's own librosa path would block the mel axis). ``preprocess`` returns
``(N, frames, 96)``. A clip shorter than aisfx's 100-frame (~2.3 s) block is zero-padded to one block, as aisfx
does. The network max-pools over time, so one whole-clip embedding equals the max over aisfx's blocks up to
edge effects.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import torch

from mosaic.encoders.batching import audio_batch, run_batched
from mosaic.encoders.weights import WeightsFileError, sha256_of_files

SAMPLE_RATE = 44100
N_FFT, HOP = 2048, 1024
N_MELS, F_MIN, F_MAX = 96, 0.0, 22050.0
SPEC_MAX = 9.457798957824707  # aisfx spectrogram_normalize(spec_norm="original"): (spec - 0) / (max - 0)
BLOCK_FRAMES = 100  # aisfx EMB_BLOCK_LENGTH


def packaged_checkpoint_path() -> Path:
    """``aisfx/models/checkpoint.pth`` inside the installed package, found without importing it."""
    spec = importlib.util.find_spec("aisfx")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("the aisfx encoder needs the aisfx package: pip install --no-deps aisfx==0.1.2")
    return Path(next(iter(spec.submodule_search_locations))) / "models" / "checkpoint.pth"


def load_aisfx_checkpoint(path: str | Path) -> dict[str, torch.Tensor]:
    """``EmbeddingNet`` weights from an aisfx checkpoint ``(state_dict, datasets)`` or a plain state dict.

    aisfx pickles its dataset table with numpy integers, which ``weights_only=True`` refuses by default; only
    numpy's scalar and dtype constructors are allowed here, so nothing else in the file can run code.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"aisfx weights file not found: {path}")
    try:
        from numpy._core.multiarray import scalar
    except ImportError:  # numpy < 2
        from numpy.core.multiarray import scalar

    allowed = [(scalar, "numpy.core.multiarray.scalar"), np.dtype, type(np.dtype("int64"))]
    try:
        with torch.serialization.safe_globals(allowed):
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # every reader error means the same to the user: the file is bad
        raise WeightsFileError(f"cannot read aisfx weights file {path} (truncated or corrupt?): {e}") from e
    state = obj[0] if isinstance(obj, tuple | list) else obj
    if not isinstance(state, dict):
        raise WeightsFileError(f"{path}: expected an aisfx checkpoint (state_dict, datasets), got {type(obj)}")
    prefix = "embedding_net."
    if any(k.startswith(prefix) for k in state):
        state = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
    return state


def _hz_to_mel(f: np.ndarray) -> np.ndarray:
    return 2595.0 * np.log10(1.0 + f / 700.0)


def _mel_to_hz(m: np.ndarray) -> np.ndarray:
    return 700.0 * (10.0 ** (m / 2595.0) - 1.0)


def mel_filterbank(sr: float = SAMPLE_RATE, n_fft: int = N_FFT, n_mels: int = N_MELS,
                   fmin: float = F_MIN, fmax: float = F_MAX) -> np.ndarray:
    """``(n_mels, 1 + n_fft // 2)`` triangular HTK mel filters, each summing to 1 (librosa ``htk=True, norm=1``)."""
    fft_freqs = np.linspace(0.0, sr / 2.0, 1 + n_fft // 2)
    mel_f = _mel_to_hz(np.linspace(_hz_to_mel(np.float64(fmin)), _hz_to_mel(np.float64(fmax)), n_mels + 2))
    fdiff = np.diff(mel_f)
    ramps = mel_f[:, None] - fft_freqs[None, :]
    lower = -ramps[:-2] / fdiff[:-1, None]
    upper = ramps[2:] / fdiff[1:, None]
    weights = np.maximum(0.0, np.minimum(lower, upper))
    sums = weights.sum(axis=1, keepdims=True)
    return weights / np.where(sums > np.finfo(np.float32).tiny, sums, 1.0)


def power_spectrogram(y: np.ndarray, n_fft: int = N_FFT, hop: int = HOP) -> np.ndarray:
    """``(N, S)`` -> ``(N, 1 + S // hop, 1 + n_fft // 2)`` power STFT, centred frames, zero padding, Hann."""
    padded = np.pad(y, ((0, 0), (n_fft // 2, n_fft // 2)))
    frames = np.lib.stride_tricks.sliding_window_view(padded, n_fft, axis=-1)[:, ::hop]
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n_fft) / n_fft)  # periodic Hann
    return np.abs(np.fft.rfft(frames * window, axis=-1)) ** 2


def aisfx_spectrogram(y: np.ndarray) -> np.ndarray:
    """``(N, S)`` mono 44.1 kHz -> ``(N, frames, 96)`` normalised log-mel, time-major, >= 100 frames."""
    peak = np.abs(y).max(axis=-1, keepdims=True)
    y = y / np.where(peak > 0, peak, 1.0)
    mel = power_spectrogram(y) @ mel_filterbank().T
    spec = np.log10(mel * 10000.0 + 1.0) / SPEC_MAX
    if spec.shape[1] < BLOCK_FRAMES:
        spec = np.pad(spec, ((0, 0), (0, BLOCK_FRAMES - spec.shape[1]), (0, 0)))
    return spec.astype(np.float32)


class AisfxEncoder:
    """Frozen aiSFX embedding network: waveform -> 512-d (mean over mel, max over time of the last conv block)."""

    id = "aisfx"
    modality = "audio"
    dim = 512

    def __init__(self, weights: str | Path | None = None, batch_size: int = 16) -> None:
        from aisfx.models.cnn2d import EmbeddingNet

        path = Path(weights) if weights else packaged_checkpoint_path()
        self.model = EmbeddingNet("max", 3, 1, 64)
        try:
            self.model.load_state_dict(load_aisfx_checkpoint(path))
        except RuntimeError as e:
            raise ValueError(f"{path}: not an aisfx EmbeddingNet checkpoint: {e}") from e
        self.model.eval().requires_grad_(False)
        self.weights_path = path
        self.weights_hash = sha256_of_files([path])
        self.batch_size = batch_size

    def preprocess(self, x: np.ndarray, *, sample_rate: int) -> np.ndarray:
        """Mono ``(S,)``/``(N, S)`` waveforms at ``sample_rate`` Hz -> ``(N, frames, 96)`` float32."""
        return aisfx_spectrogram(audio_batch(x, sample_rate, SAMPLE_RATE).astype(np.float64))

    def encode(self, batch: np.ndarray) -> np.ndarray:
        """``(N, frames, 96)`` spectrograms -> ``(N, 512)`` float32."""
        return run_batched(self.model, batch, self.batch_size)
