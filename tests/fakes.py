"""Helpers of the raw-data tests: tiny deterministic fake frozen encoders and the tiny synthetic
set's sizes.

The fakes are registered only while a test uses the ``fake_encoders`` fixture
(``tests/conftest.py``)."""

from __future__ import annotations

import contextlib
import io

import numpy as np

from mosaic.config import DatasetConfig
from mosaic.data.loading import load_dataset
from mosaic.data.synthetic.synthesize import SynthConfig

TINY = SynthConfig(width=32, height=24, time_scale=0.2, audio_rate=8000, haptic_rate=500, seed=0, texts=3)
TINY_OBJECTS = ["ball_base", "ball_basket", "ball_blue", "ball_transparent", "ball_yellow_purple"]
TINY_BEHAVIORS = ["look", "lift_slow", "shake"]


class FakeVision:
    """Mean and std of each colour channel per frame (6-d); counts the frames it encodes."""

    modality = "vision"
    dim = 6
    frames_encoded = 0

    def __init__(self, version: str = "1") -> None:
        self.id = "raw-fake-vision"
        self.weights_hash = f"fakev{version}"

    def preprocess(self, x: np.ndarray, scale: float = 1.0) -> np.ndarray:
        a = np.asarray(x, dtype=np.float32)[None] if np.ndim(x) == 3 else np.asarray(x, dtype=np.float32)
        return (a * scale / 255.0).astype(np.float32)

    def encode(self, batch: np.ndarray) -> np.ndarray:
        FakeVision.frames_encoded += len(batch)
        return np.concatenate([batch.mean(axis=(1, 2)), batch.std(axis=(1, 2))], axis=1).astype(np.float32)


class FakeAudio:
    """Log energies of 8 frequency bands of the whole clip; counts the clips it encodes."""

    id = "raw-fake-audio"
    modality = "audio"
    dim = 8
    weights_hash = "fakea1"
    clips_encoded = 0

    def preprocess(self, x: np.ndarray, *, sample_rate: int, bands: int = 8) -> np.ndarray:
        spec = np.abs(np.fft.rfft(np.asarray(x, dtype=np.float64))) ** 2
        edges = np.linspace(0, len(spec), bands + 1).astype(int)
        e = np.array([spec[a:b].sum() for a, b in zip(edges[:-1], edges[1:], strict=True)])
        return np.log1p(e)[None].astype(np.float32)

    def encode(self, batch: np.ndarray) -> np.ndarray:
        FakeAudio.clips_encoded += len(batch)
        return np.asarray(batch, dtype=np.float32)


FAKE_ENCODERS = {"raw-fake-vision": FakeVision, "raw-fake-audio": FakeAudio}
FAKES = {"vision_encoder": "raw-fake-vision", "audio_encoder": "raw-fake-audio"}


def load_fake(layout: str, root, behaviors=None, cache_dir=None, **options):
    """``load_dataset`` of a recordings layout with the fake encoders (and any other DatasetConfig
    fields)."""
    cfg = DatasetConfig(layout=layout, root=str(root), cache_dir=None if cache_dir is None else str(cache_dir),
                        **{**FAKES, **options})
    return load_dataset(cfg, behaviors, progress=False)


def exit_unless_in(pid: int) -> int:
    """Ends the process it runs in (as a killed worker) unless that is ``pid``; there it returns
    ``pid``."""
    import os

    if os.getpid() != pid:
        os._exit(3)
    return pid


@contextlib.contextmanager
def fake_encoders_registered():
    """The fake frozen encoders registered for the block (those already registered left as they
    are)."""
    from mosaic.registry import FROZEN_ENCODERS

    added = [n for n in FAKE_ENCODERS if n not in FROZEN_ENCODERS.names()]
    for name in added:
        FROZEN_ENCODERS.register(name, FAKE_ENCODERS[name])
    try:
        yield
    finally:
        for name in added:
            FROZEN_ENCODERS.unregister(name)


def cli(*argv) -> tuple[int, str, str]:
    """``mosaic ARGV...`` in this process: (exit code, stdout, stderr); argparse's exits are exit
    codes."""
    from mosaic.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def ok(*argv) -> str:
    """``mosaic ARGV...`` in this process, asserted to exit 0 (else what it printed is shown); its
    stdout."""
    rc, out, err = cli(*argv)
    assert rc == 0, f"mosaic {' '.join(map(str, argv))} exited {rc}:\n{err[-3000:]}\n{out[-2000:]}"
    return out
