"""Integration: the real offline frozen encoders (efficientnet-lite0, aisfx) on a tiny synthetic
set."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fakes import TINY

from mosaic.config import DatasetConfig
from mosaic.data.loading import load_dataset
from mosaic.data.synthetic.synthesize import synthesize


@pytest.fixture(scope="module")
def two_objects(tmp_path_factory):
    root = tmp_path_factory.mktemp("real-enc")
    cfg = dataclasses.replace(TINY, time_scale=0.1)  # tap: 2-3 frames per trial
    synthesize(root, "binary", ["ball_base", "ball_blue"], ["look", "tap"], cfg, progress=False)
    return root


def test_default_encoders_end_to_end(two_objects, tmp_path):
    data = load_dataset(DatasetConfig(layout="binary", root=str(two_objects), cache_dir=str(tmp_path)), progress=False)
    look, tap = data["look"], data["tap"]
    assert look.modalities["vision"].shape == (10, 1280)
    assert tap.modalities["audio"].shape == (10, 512) and tap.modalities["haptic"].shape[2] == 7
    for a in (look.modalities["vision"], tap.modalities["audio"]):
        assert np.isfinite(a).all() and a.dtype == np.float32
    v = look.modalities["vision"]
    green, blue = v[look.rows_of(["ball_base"])], v[look.rows_of(["ball_blue"])]
    within = max(np.linalg.norm(green - green.mean(0), axis=1).max(), np.linalg.norm(blue - blue.mean(0), axis=1).max())
    assert np.linalg.norm(green.mean(0) - blue.mean(0)) > within  # a green and a blue ball look different
    warm = load_dataset(DatasetConfig(layout="binary", root=str(two_objects), cache_dir=str(tmp_path)), progress=False)
    np.testing.assert_array_equal(warm["tap"].modalities["audio"], tap.modalities["audio"])
