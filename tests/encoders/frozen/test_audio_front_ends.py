"""Hand-written audio front ends against the libraries they replace, on test tones: aisfx's mel
spectrogram against librosa's (aisfx computes it with librosa), and Wav2CLIP's spectrogram against
librosa's STFT with torchaudio ``Spectrogram``'s settings (the released Wav2CLIP code calls
torchaudio, which cannot be installed beside CPU torch 2.13; librosa runs the same operations:
periodic Hann window, centred frames, reflect padding, power 2)."""

from __future__ import annotations

import librosa
import numpy as np
import pytest
import torch

from mosaic.encoders.frozen.aisfx import (
    F_MAX,
    F_MIN,
    HOP,
    N_FFT,
    N_MELS,
    SAMPLE_RATE,
    SPEC_MAX,
    aisfx_spectrogram,
    mel_filterbank,
    power_spectrogram,
)
from mosaic.encoders.frozen.wav2clip import HOP as W_HOP
from mosaic.encoders.frozen.wav2clip import N_FFT as W_FFT
from mosaic.encoders.frozen.wav2clip import Wav2ClipSpectrogram


def tones(sr: int, seconds: float = 3.0) -> np.ndarray:
    """Three test tones (220 Hz, 1 kHz, a 300 Hz + 5 kHz chord) and a swept chirp, ``(4, S)``."""
    t = np.arange(int(sr * seconds)) / sr
    return np.stack([0.5 * np.sin(2 * np.pi * 220 * t), 0.3 * np.sin(2 * np.pi * 1000 * t),
                     0.2 * np.sin(2 * np.pi * 300 * t) + 0.1 * np.sin(2 * np.pi * 5000 * t),
                     0.4 * np.sin(2 * np.pi * (100 + 2000 * t) * t)])


def librosa_aisfx(y: np.ndarray) -> np.ndarray:
    """aisfx's spectrogram through librosa: peak-normalised, ``melspectrogram`` (HTK, filters of
    unit sum), ``log10(1e4 * mel + 1) / max``, time-major."""
    y = y / np.abs(y).max()
    mel = librosa.feature.melspectrogram(y=y, sr=SAMPLE_RATE, n_fft=N_FFT, hop_length=HOP, window="hann",
                                         center=True, pad_mode="constant", power=2.0, n_mels=N_MELS, fmin=F_MIN,
                                         fmax=F_MAX, htk=True, norm=1)
    return (np.log10(mel * 10000.0 + 1.0) / SPEC_MAX).T


def test_the_aisfx_mel_filters_are_librosas() -> None:
    ref = librosa.filters.mel(sr=SAMPLE_RATE, n_fft=N_FFT, n_mels=N_MELS, fmin=F_MIN, fmax=F_MAX, htk=True, norm=1)
    np.testing.assert_allclose(mel_filterbank(), ref, rtol=1e-4, atol=1e-7)


@pytest.mark.parametrize("k", range(4))
def test_the_aisfx_mel_spectrogram_is_librosas_within_1e_4(k: int) -> None:
    y = tones(SAMPLE_RATE)[k]
    ours_mel = (power_spectrogram(y[None]) @ mel_filterbank().T)[0]
    ref_mel = librosa.feature.melspectrogram(y=y, sr=SAMPLE_RATE, n_fft=N_FFT, hop_length=HOP, window="hann",
                                             center=True, pad_mode="constant", power=2.0, n_mels=N_MELS,
                                             fmin=F_MIN, fmax=F_MAX, htk=True, norm=1).T
    loud = ref_mel > ref_mel.max() * 1e-6  # bands with energy (a pure tone leaves most near zero)
    np.testing.assert_allclose(ours_mel[loud], ref_mel[loud], rtol=1e-4)
    np.testing.assert_allclose(aisfx_spectrogram(y[None])[0], librosa_aisfx(y), rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("k", range(4))
def test_the_wav2clip_spectrogram_is_torchaudios_settings_run_by_librosa(k: int) -> None:
    y = tones(16000, 2.0)[k]
    ours = Wav2ClipSpectrogram()(torch.from_numpy(y[None]).float())[0, 0].double().numpy()
    ref = np.abs(librosa.stft(y, n_fft=W_FFT, hop_length=W_HOP, win_length=W_FFT, window="hann", center=True,
                              pad_mode="reflect")) ** 2
    assert ours.shape == ref.shape == (1 + W_FFT // 2, 1 + len(y) // W_HOP)
    loud = ref > ref.max() * 1e-6
    np.testing.assert_allclose(ours[loud], ref[loud], rtol=1e-4)
    # what the network reads; the quiet bins differ by float32 rounding (torch's STFT runs in float32)
    np.testing.assert_allclose(np.log(ours[loud] + 1e-7), np.log(ref[loud] + 1e-7), atol=1e-4)
