"""Wav2CLIP (Wu et al., ICASSP 2022): audio -> 512-d CLIP-aligned embedding, as in the ``wav2clip``
package.

Architecture of ``wav2clip.model.encoder.ResNetExtractor`` (frozen, ``transform=True``): a power
spectrogram (torchaudio ``Spectrogram(n_fft=512, hop_length=353)``: Hann, centred, reflect padding)
of 16 kHz audio, ``log(x + 1e-7)``, standardisation, a 1-channel ResNet-18 (BasicBlock [2, 2, 2, 2],
global average pool, 512) and an MLP ``Linear(512, 512), ReLU, Dropout, Linear(512, 512)``.
Parameter names match the released checkpoint ``Wav2CLIP.pt`` (``audio_encoder.*``,
``audio_transform.sequential.*``), which is read from a local file only.

One deliberate difference: wav2clip standardises with the mean/std of the whole batch; here each
clip is standardised on its own, so an embedding does not depend on what it was batched with
(identical for a batch of one, which is how ``wav2clip.embed_audio`` is usually called). """

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from torch import nn

from mosaic.encoders.batching import audio_batch, place, run_batched
from mosaic.encoders.trainable.resnet import ResNet18Trunk
from mosaic.encoders.weights import load_weights_file, sha256_of_state_dict, weights_hash
from mosaic.paths import user_cache_dir

SAMPLE_RATE = 16000
N_FFT, HOP = 512, 353
WEIGHTS_ENV = "MOSAIC_WAV2CLIP_WEIGHTS"


def default_weights_path() -> Path:
    """Where the Wav2CLIP checkpoint is looked for: ``$MOSAIC_WAV2CLIP_WEIGHTS``, else the mosaic
    cache."""
    return Path(os.environ.get(WEIGHTS_ENV) or user_cache_dir() / "weights" / "Wav2CLIP.pt")


class Wav2ClipSpectrogram(nn.Module):
    """torchaudio ``Spectrogram(n_fft=512, hop_length=353)``: ``(B, S)`` -> ``(B, 1, 257, frames)``
    power."""

    def __init__(self, n_fft: int = N_FFT, hop_length: int = HOP) -> None:
        super().__init__()
        self.n_fft, self.hop_length = n_fft, hop_length
        self.register_buffer("window", torch.hann_window(n_fft))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        spec = torch.stft(x, self.n_fft, self.hop_length, self.n_fft, self.window, center=True, pad_mode="reflect",
                          normalized=False, onesided=True, return_complex=True)
        return spec.abs().pow(2.0).unsqueeze(1)


class Wav2ClipAudioEncoder(ResNet18Trunk):
    """Spectrogram front end + 1-channel ResNet-18 trunk: ``(B, S)`` 16 kHz audio -> ``(B,
    512)``."""

    def __init__(self) -> None:
        super().__init__(in_channels=1, width=64)
        self.spectrogram = Wav2ClipSpectrogram()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s = torch.log(self.spectrogram(x) + 1e-7)
        dims = (1, 2, 3)
        s = (s - s.mean(dim=dims, keepdim=True)) / (s.std(dim=dims, keepdim=True) + 1e-9)
        return self.features(s)


class MLPLayers(nn.Module):
    """wav2clip's ``audio_transform``: ``Linear, ReLU, Dropout, Linear`` (512 -> 512 -> 512)."""

    def __init__(self, units: tuple[int, ...] = (512, 512, 512), dropout: float = 0.1) -> None:
        super().__init__()
        seq: list[nn.Module] = []
        for u0, u1 in zip(units[:-1], units[1:], strict=True):
            seq += [nn.Linear(u0, u1), nn.ReLU(), nn.Dropout(dropout)]
        self.sequential = nn.Sequential(*seq[:-2])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.sequential(x)


class Wav2Clip(nn.Module):
    """``audio_encoder`` then (optionally) ``audio_transform``, named as in ``Wav2CLIP.pt``."""

    def __init__(self) -> None:
        super().__init__()
        self.audio_encoder = Wav2ClipAudioEncoder()
        self.audio_transform = MLPLayers()
        self.use_transform = True

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.audio_encoder(x)
        return self.audio_transform(z) if self.use_transform else z


def load_wav2clip_weights(model: Wav2Clip, path: str | Path) -> None:
    """Load ``audio_encoder.*``/``audio_transform.*`` from a Wav2CLIP checkpoint (other entries are
    ignored)."""
    state = load_weights_file(path)
    state = {k: v for k, v in state.items() if k.startswith(("audio_encoder.", "audio_transform."))}
    state.setdefault("audio_encoder.spectrogram.window", model.audio_encoder.spectrogram.window.clone())
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as e:
        raise ValueError(f"{path}: not a Wav2CLIP checkpoint (audio_encoder.*, audio_transform.*): {e}") from e


class Wav2ClipEncoder:
    """Frozen Wav2CLIP: mono waveforms -> 512-d embeddings (CLIP image space when ``transform``)."""

    id = "wav2clip"
    modality = "audio"
    dim = 512

    def __init__(self, path: str | Path | None = None, transform: bool = True, random_init: bool = False,
                 seed: int = 0, batch_size: int = 16,
                 device: str = "cpu", half: bool = False) -> None:
        if random_init:  # tests and demos: the true architecture with seeded random weights
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                self.model = Wav2Clip()
            self.weights_path = None
            self.weights_hash = sha256_of_state_dict(self.model.state_dict())
        else:
            p = Path(path) if path else default_weights_path()
            if not p.is_file():
                raise FileNotFoundError(
                    f"Wav2CLIP weights not found at {p}. Put the released checkpoint Wav2CLIP.pt "
                    f"(descriptinc/lyrebird-wav2clip, release v0.1.0-alpha) there, set ${WEIGHTS_ENV}, "
                    "or pass path=FILE (.pt or .safetensors); nothing is downloaded."
                )
            self.model = Wav2Clip()
            load_wav2clip_weights(self.model, p)
            self.weights_path = p
            self.weights_hash = weights_hash([p])
        self.model.use_transform = transform
        if not transform:
            self.id = "wav2clip-encoder"
        self.model.eval().requires_grad_(False)
        self.device, self.half = place(self.model, device, half)
        self.batch_size = batch_size

    def preprocess(self, x: np.ndarray, *, sample_rate: int) -> np.ndarray:
        """Mono ``(S,)``/``(N, S)`` waveforms at ``sample_rate`` Hz -> ``(N, S')`` float32 at 16 kHz
        (>= 512)."""
        a = audio_batch(x, sample_rate, SAMPLE_RATE)
        if a.shape[1] < N_FFT:
            a = np.pad(a, ((0, 0), (0, N_FFT - a.shape[1])))
        return a

    def encode(self, batch: np.ndarray) -> np.ndarray:
        """``(N, S)`` 16 kHz waveforms -> ``(N, 512)`` float32."""
        return run_batched(self.model, batch, self.batch_size, self.device, self.half)
