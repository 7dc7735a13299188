"""aiSFX sound-effects embeddings (Ma et al., ISMIR 2022; 512-d): the default offline audio encoder.

The network is aisfx's ``EmbeddingNet('max', 3, 1, 64)`` (itself the DCASE cross-task baseline CNN),
written here with the same parameter names and operations (aisfx is CC BY 4.0, (c) 2022 A. B. Ma and
A. Lerch; notice in ``LICENSE-aisfx.txt`` beside this file), so aisfx's code is never imported. The
weights, its best "X-Sequential-CE" checkpoint (19 MB), are read from ``weights=FILE``, else
``$MOSAIC_AISFX_WEIGHTS``, else the installed ``aisfx`` package's ``models/checkpoint.pth``. aisfx
pins numpy==1.23 / librosa==0.9.2, which no current environment can satisfy beside mosaic, so it is
installed without its requirements: ``pip install --no-deps aisfx==0.1.2`` (install.sh does it).

The front end re-implements aisfx's librosa spectrogram in numpy: audio at 44.1 kHz,
peak-normalised, STFT 2048/1024 (Hann, centred, zero padding), power, 96 HTK mel bands (0-22050 Hz,
each filter summing to 1), ``log10(1e4 * mel + 1)``, divided by the paper's maximum 9.4578
("original" norm).

Layout: librosa returns ``(mels, frames)`` but the network reads ``(frames, mels)`` (Essentia's
layout, which the model was trained on; aisfx's own librosa path would block the mel axis).
``preprocess`` returns ``(N, frames, 96)``. A clip shorter than aisfx's 100-frame (~2.3 s) block is
zero-padded to one block, as aisfx does. The network max-pools over time, so one whole-clip
embedding equals the max over aisfx's blocks up to edge effects. """

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mosaic.encoders.batching import audio_batch, chunk_size, place, run_batched
from mosaic.encoders.weights import WeightsFileError, weights_hash

SAMPLE_RATE = 44100
N_FFT, HOP = 2048, 1024
N_MELS, F_MIN, F_MAX = 96, 0.0, 22050.0
SPEC_MAX = 9.457798957824707  # aisfx spectrogram_normalize(spec_norm="original"): (spec - 0) / (max - 0)
BLOCK_FRAMES = 100  # aisfx EMB_BLOCK_LENGTH
WEIGHTS_ENV = "MOSAIC_AISFX_WEIGHTS"
INSTALL_HINT = ("pip install --no-deps aisfx==0.1.2 (mosaic reads only its checkpoint file; --no-deps because "
                "its pins numpy==1.23 / librosa==0.9.2 cannot be met beside mosaic)")


def packaged_checkpoint_path() -> Path:
    """``aisfx/models/checkpoint.pth`` inside the installed package, found without importing it."""
    spec = importlib.util.find_spec("aisfx")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError(f"the aisfx audio encoder needs the aisfx weights: {INSTALL_HINT}, or set "
                                  f"${WEIGHTS_ENV}=FILE, or choose another --audio-encoder (e.g. wav2clip)")
    return Path(next(iter(spec.submodule_search_locations))) / "models" / "checkpoint.pth"


def default_checkpoint_path() -> Path:
    """``$MOSAIC_AISFX_WEIGHTS``, else the checkpoint inside the installed aisfx package."""
    env = os.environ.get(WEIGHTS_ENV)
    return Path(env) if env else packaged_checkpoint_path()


class ConvBlock(nn.Module):
    """Two 3x3 convolutions (no bias) with batch norm and ReLU, then max pooling (aisfx
    ``ConvBlock``)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, out_channels, (3, 3), (1, 1), (1, 1), bias=False)
        self.conv2 = nn.Conv2d(out_channels, out_channels, (3, 3), (1, 1), (1, 1), bias=False)
        self.bn1 = nn.BatchNorm2d(out_channels)
        self.bn2 = nn.BatchNorm2d(out_channels)

    def forward(self, x: torch.Tensor, pool: tuple[int, int]) -> torch.Tensor:
        x = F.relu_(self.bn1(self.conv1(x)))
        x = F.relu_(self.bn2(self.conv2(x)))
        return F.max_pool2d(x, kernel_size=pool)


class EmbeddingNet(nn.Module):
    """aisfx ``EmbeddingNet('max', 3, 1, 64)``: ``(N, frames, mels)`` -> ``(N, 512)``, mean over
    mels then max over time of the last block."""

    def __init__(self, width: int = 64) -> None:
        super().__init__()
        self.conv_block1 = ConvBlock(1, width)
        self.conv_block2 = ConvBlock(width, width * 2)
        self.conv_block3 = ConvBlock(width * 2, width * 4)
        self.conv_block4 = ConvBlock(width * 4, width * 8)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.unsqueeze(1)
        x = self.conv_block1(x, (2, 2))
        x = self.conv_block2(x, (2, 2))
        x = self.conv_block3(x, (2, 2))
        x = self.conv_block4(x, (1, 1))
        return x.mean(dim=3).max(dim=2)[0]


def load_aisfx_checkpoint(path: str | Path) -> dict[str, torch.Tensor]:
    """``EmbeddingNet`` weights from an aisfx checkpoint ``(state_dict, datasets)`` or a plain state
    dict.

    aisfx pickles its dataset table with numpy integers, which ``weights_only=True`` refuses by
    default; only numpy's scalar and dtype constructors are allowed here, so nothing else in the
    file can run code. """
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
    """``(n_mels, 1 + n_fft // 2)`` triangular HTK mel filters, each summing to 1 (librosa
    ``htk=True, norm=1``)."""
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
    """``(N, S)`` -> ``(N, 1 + S // hop, 1 + n_fft // 2)`` power STFT, centred frames, zero padding,
    Hann."""
    padded = np.pad(y, ((0, 0), (n_fft // 2, n_fft // 2)))
    frames = np.lib.stride_tricks.sliding_window_view(padded, n_fft, axis=-1)[:, ::hop]
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n_fft) / n_fft)  # periodic Hann
    return np.abs(np.fft.rfft(frames * window, axis=-1)) ** 2


def aisfx_spectrogram(y: np.ndarray) -> np.ndarray:
    """``(N, S)`` mono 44.1 kHz -> ``(N, frames, 96)`` normalised log-mel, time-major, >= 100
    frames."""
    peak = np.abs(y).max(axis=-1, keepdims=True)
    y = y / np.where(peak > 0, peak, 1.0)
    mel = power_spectrogram(y) @ mel_filterbank().T
    spec = np.log10(mel * 10000.0 + 1.0) / SPEC_MAX
    if spec.shape[1] < BLOCK_FRAMES:
        spec = np.pad(spec, ((0, 0), (0, BLOCK_FRAMES - spec.shape[1]), (0, 0)))
    return spec.astype(np.float32)


class AisfxEncoder:
    """Frozen aiSFX embedding network: waveform -> 512-d (mean over mel, max over time of the last
    conv block)."""

    id = "aisfx"
    modality = "audio"
    dim = 512

    def __init__(self, weights: str | Path | None = None, batch_size: int | None = None,
                 device: str = "cpu", half: bool = False) -> None:
        path = Path(weights) if weights else default_checkpoint_path()
        self.model = EmbeddingNet()
        try:
            self.model.load_state_dict(load_aisfx_checkpoint(path))
        except RuntimeError as e:
            raise ValueError(f"{path}: not an aisfx EmbeddingNet checkpoint: {e}") from e
        self.model.eval().requires_grad_(False)
        self.device, self.half = place(self.model, device, half)
        self.weights_path = path
        self.weights_hash = weights_hash([path])
        self.batch_size = chunk_size(batch_size, self.device, cpu=4, accelerator=16)  # clips per forward

    def preprocess(self, x: np.ndarray, *, sample_rate: int) -> np.ndarray:
        """Mono ``(S,)``/``(N, S)`` waveforms at ``sample_rate`` Hz -> ``(N, frames, 96)``
        float32."""
        return aisfx_spectrogram(audio_batch(x, sample_rate, SAMPLE_RATE).astype(np.float64))

    def encode(self, batch: np.ndarray) -> np.ndarray:
        """``(N, frames, 96)`` spectrograms -> ``(N, 512)`` float32."""
        return run_batched(self.model, batch, self.batch_size, self.device, self.half)
