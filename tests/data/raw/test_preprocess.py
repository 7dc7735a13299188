"""The paper's temporal preprocessing: target lengths per behavior and the resampling itself."""

from __future__ import annotations

import numpy as np
import pytest

from mosaic.data.raw.preprocess import (
    BehaviorTiming,
    fill_nan_time,
    resample_time,
    resample_video,
    to_mono,
)


def test_timing_lengths_follow_the_average_frame_count():
    t = BehaviorTiming(avg_frames=23.4, avg_audio_samples=51234.6, audio_rate=44100)
    assert t.duration == pytest.approx(2.34)
    assert t.video_frames == 23  # int(10 fps * 2.34 s)
    assert t.haptic_samples == 117  # int(50 Hz * 2.34 s)
    assert t.audio_samples == 51234
    # float error must not lose a sample: 4.8 s at 10 fps is 48 frames, 240 haptic samples
    t = BehaviorTiming(avg_frames=48.0)
    assert (t.video_frames, t.haptic_samples) == (48, 240)
    with pytest.raises(ValueError, match="no audio"):
        _ = t.audio_samples


def test_resample_time_keeps_a_linear_ramp_and_other_axes():
    x = np.stack([np.arange(100.0), 2 * np.arange(100.0)], axis=1)
    y = resample_time(x, 40, antialias=True)
    assert y.shape == (40, 2) and y.dtype == np.float32
    centres = (np.arange(40) + 0.5) * 100 / 40 - 0.5
    # a ramp is unchanged by the Gaussian away from the clamped ends
    np.testing.assert_allclose(y[5:-5, 0], centres[5:-5], atol=1e-3)
    np.testing.assert_allclose(y[5:-5, 1], 2 * centres[5:-5], atol=2e-3)
    up = resample_time(np.array([0.0, 1.0]), 4)
    np.testing.assert_allclose(up, [0.0, 0.25, 0.75, 1.0])
    same = resample_time(np.arange(5, dtype=np.float32), 5)
    np.testing.assert_array_equal(same, np.arange(5))


def test_antialias_removes_what_the_short_signal_cannot_hold():
    t = np.arange(1000)
    fast = np.sin(2 * np.pi * t / 4)  # 4-sample period: aliases badly at 100 samples
    assert np.abs(resample_time(fast, 100, antialias=True)[2:-2]).max() < 0.01  # ends: edge padding
    assert np.abs(resample_time(fast, 100, antialias=False)).max() > 0.4


def test_resample_video_blends_frames_and_keeps_uint8():
    frames = np.zeros((3, 4, 5, 3), np.uint8)
    frames[1] = 100
    frames[2] = 200
    out = resample_video(frames, 5, antialias=False)
    assert out.shape == (5, 4, 5, 3) and out.dtype == np.uint8
    np.testing.assert_array_equal(out[:, 0, 0, 0], [0, 40, 100, 160, 200])
    with pytest.raises(ValueError, match="frames, H, W, 3"):
        resample_video(np.zeros((3, 4, 5)), 2)


def test_bad_lengths_are_clear_errors():
    with pytest.raises(ValueError, match="empty"):
        resample_time(np.zeros((0, 7)), 5)
    with pytest.raises(ValueError, match=">= 1"):
        resample_time(np.zeros((5, 7)), 0)


def test_fill_nan_time_interpolates_and_counts():
    x = np.array([[0.0, np.nan], [np.nan, np.nan], [2.0, np.nan], [np.inf, np.nan]])
    y, n = fill_nan_time(x)
    np.testing.assert_allclose(y[:, 0], [0, 1, 2, 2])
    assert np.isnan(y[:, 1]).all()  # an all-NaN channel is left for the fold-mean repair
    assert n == 2


def test_to_mono_averages_channels():
    np.testing.assert_allclose(to_mono(np.array([[1.0, 0.0], [0.0, 1.0]])), [0.5, 0.5])
    np.testing.assert_allclose(to_mono(np.array([-32768, 0, 16384], np.int16)), [-1, 0, 0.5])
    np.testing.assert_allclose(to_mono(np.array([0, 128, 192], np.uint8)), [-1, 0, 0.5])
    with pytest.raises(ValueError, match="1-D"):
        to_mono(np.zeros((2, 2, 2)))
