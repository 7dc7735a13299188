"""An optional library that is not installed is an ImportError naming the extra that installs it."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from mosaic.data.decode.audio import probe_audio, write_audio
from mosaic.extras import require


def test_require_imports_an_installed_module() -> None:
    assert require("json", "data") is sys.modules["json"]


def test_a_missing_module_names_its_extra(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "h5py", None)  # what an uninstalled module looks like to import
    with pytest.raises(ImportError, match=r"h5py is not installed; the hdf5 layout needs it: pip install "
                                          r"'mosaic-multisensory\[data\]'"):
        require("h5py", "data", "the hdf5 layout")


def test_reading_an_audio_file_without_soundfile_names_the_data_extra(tmp_path, monkeypatch) -> None:
    path = write_audio(tmp_path / "mic.wav", np.zeros(800, dtype=np.float32), 8000)
    assert probe_audio(path).rate == 8000
    monkeypatch.setitem(sys.modules, "soundfile", None)
    with pytest.raises(ImportError, match=r"mosaic-multisensory\[data\]"):
        probe_audio(path)
