"""``mosaic data preview``: a contact sheet of one trial of any recording layout, as a PNG: a row of
frames per camera (resampled over the trial as extraction resamples them), a spectrogram per
microphone, a plot of every time series' channels, a bar chart per feature vector."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.data.layouts.recordings import RecordingSet, Trial
from mosaic.data.raw.preprocess import to_mono
from mosaic.report.plots import pyplot

#: the shorter side the preview's frames are decoded to
FRAME_SIDE = 120


def find_trial(rs: RecordingSet, trial: str, behavior: str | None = None) -> Trial:
    """The trial named ``<object>_t<k>`` (of ``behavior``, else of the first behavior that has it).

    Raises:
        ValueError: no such trial, naming the trials there are.
    """
    behaviors = [rs.catalog.check_behavior(behavior)] if behavior else rs.behaviors()
    for b in behaviors:
        for t in rs.trials(b):
            if t.name == trial:
                return t
    names = [t.name for b in behaviors for t in rs.trials(b)]
    shown = ", ".join(names[:10]) + (f", ... (+{len(names) - 10})" if len(names) > 10 else "")
    raise ValueError(f"{rs.root}: no usable trial {trial!r:.80} in {', '.join(behaviors)} (trials: {shown or 'none'})")


def _frames_row(fig, grid, row: int, rs: RecordingSet, t: Trial, m: str, n: int) -> None:
    frames = np.concatenate(list(rs.read_frames(t, m, n, FRAME_SIDE)))
    for j, f in enumerate(frames):
        ax = fig.add_subplot(grid[row, j])
        ax.imshow(f)
        ax.set_axis_off()
        if j == 0:
            ax.set_title(f"{m} ({rs.length(t, m)} frames)", loc="left", fontsize=8)


def _signal_row(fig, grid, row: int, rs: RecordingSet, t: Trial, m: str) -> None:
    ax = fig.add_subplot(grid[row, :])
    kind = rs.modality_kind(m)
    a = np.asarray(rs.read(t, m))
    rate = rs.rate(m) or 1.0
    if kind == "audio":
        wave = to_mono(a)
        ax.specgram(wave, NFFT=512, Fs=rate, noverlap=256, cmap="magma")
        ax.set_ylabel("Hz", fontsize=7)
        ax.set_title(f"{m}: spectrogram ({len(wave) / rate:.2f} s at {rate:g} Hz)", loc="left", fontsize=8)
    elif kind == "timeseries":
        ax.plot(np.arange(len(a)) / rate, a, linewidth=0.8)
        ax.set_title(f"{m}: {a.shape[1]} channels ({len(a) / rate:.2f} s at {rate:g} Hz)", loc="left", fontsize=8)
    else:
        v = a.reshape(-1)
        ax.bar(np.arange(len(v)), v)
        ax.set_title(f"{m}: vector of {len(v)}", loc="left", fontsize=8)
    ax.tick_params(labelsize=6)
    if kind != "vector":
        ax.set_xlabel("s", fontsize=7)


def write_preview(rs: RecordingSet, trial: Trial, out: str | Path, frames: int = 8) -> Path:
    """Write the contact sheet of ``trial`` to ``out`` (PNG, atomically); its path.

    Raises:
        RecordingError: a recording of the trial cannot be read, naming its file.
    """
    from mosaic.io import atomic_path

    plt = pyplot()
    mods = rs.modalities(trial.behavior)
    rows = [m for m in mods if rs.modality_kind(m) == "frames"] + [m for m in mods
                                                                     if rs.modality_kind(m) != "frames"]
    fig = plt.figure(figsize=(max(8, 1.3 * frames), 1.6 * len(rows) + 0.6))
    grid = fig.add_gridspec(len(rows), frames)
    for i, m in enumerate(rows):
        if rs.modality_kind(m) == "frames":
            _frames_row(fig, grid, i, rs, trial, m, frames)
        else:
            _signal_row(fig, grid, i, rs, trial, m)
    try:
        display = rs.catalog.behavior_display(trial.behavior)
    except (KeyError, ValueError):
        display = trial.behavior
    fig.suptitle(f"{display} / {trial.name}", fontsize=10)
    fig.tight_layout()
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return out
