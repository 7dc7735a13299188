"""The frozen-feature cache: atomic entries, exact invalidation, warm loads that run no encoder."""

from __future__ import annotations

import os

import numpy as np
import pytest
from fakes import FAKES, FakeAudio, FakeVision, load_fake

from mosaic.config import RunConfig
from mosaic.data.layouts.binary import BinaryDataset
from mosaic.data.raw.extract import ExtractOptions, extract
from mosaic.encoders.frozen.cache import CacheKey, FeatureCache

pytestmark = pytest.mark.usefixtures("fake_encoders")


def _key(**kw) -> CacheKey:
    base = {"encoder_id": "enc", "weights_hash": "w1", "params": {"frames": 5}, "source": "/a:1:2"}
    base.update(kw)
    return CacheKey(**base)


def test_put_get_round_trip_atomic_and_keyed(tmp_path):
    cache = FeatureCache(tmp_path)
    assert cache.get(_key()) is None and cache.stats.misses == 1
    value = np.arange(12, dtype=np.float32).reshape(3, 4)
    path = cache.put(_key(), value)
    np.testing.assert_array_equal(cache.get(_key()), value)
    assert cache.stats.hits == 1
    assert path.suffix == ".npz" and not list(path.parent.glob("*.tmp"))
    with np.load(path, allow_pickle=False) as z:  # no pickle inside
        assert set(z.files) == {"value", "key"}
    for other in (_key(weights_hash="w2"), _key(params={"frames": 6}), _key(source="/a:1:3"), _key(encoder_id="e")):
        assert other.digest != _key().digest
        assert cache.get(other) is None


def test_unreadable_entry_is_recomputed_and_counted(tmp_path):
    cache = FeatureCache(tmp_path)
    path = cache.put(_key(), np.ones(3, np.float32))
    path.write_bytes(b"garbage")
    assert cache.get(_key()) is None
    assert cache.stats.repaired == 1 and path.name in cache.stats.repaired_entries[0]


def _load(root, cache_dir, **kw):
    opts = {**FAKES, **kw}
    return load_fake("binary", root, ["lift_slow"], cache_dir=cache_dir, **opts)["lift_slow"]


def test_warm_cache_runs_no_encoder_and_reads_no_recording(tiny_binary, tmp_path, monkeypatch):
    cold = _load(tiny_binary, tmp_path)
    FakeVision.frames_encoded = FakeAudio.clips_encoded = 0

    def no_read(*a, **k):
        raise AssertionError("a warm cache must not read recordings")

    monkeypatch.setattr(BinaryDataset, "read", no_read)
    warm = _load(tiny_binary, tmp_path)
    assert FakeVision.frames_encoded == 0 and FakeAudio.clips_encoded == 0
    for m in cold.modalities:
        np.testing.assert_array_equal(cold.modalities[m], warm.modalities[m])


def _counts(root, cache_dir, **kw) -> tuple[int, int]:
    rs = BinaryDataset(root)
    FakeVision.frames_encoded = FakeAudio.clips_encoded = 0
    vision_opts = kw.pop("vision_options", None)
    opts = ExtractOptions(progress=False, **kw)
    out = extract(rs, ["lift_slow"], "raw-fake-vision", "raw-fake-audio", cache_dir, opts, vision_opts)
    assert len(out["lift_slow"]) == 25
    return FakeVision.frames_encoded, FakeAudio.clips_encoded


def test_changing_audio_params_keeps_every_vision_entry(tiny_binary, tmp_path):
    v0, a0 = _counts(tiny_binary, tmp_path)
    assert v0 > 0 and a0 == 25
    v1, a1 = _counts(tiny_binary, tmp_path, audio_params={"bands": 8})  # same result, new key
    assert (v1, a1) == (0, 25)
    v2, a2 = _counts(tiny_binary, tmp_path, vision_params={"scale": 0.5})
    assert v2 == v0 and a2 == 0
    v3, a3 = _counts(tiny_binary, tmp_path, vision_options={"version": "2"})  # new weights hash
    assert v3 == v0 and a3 == 0
    assert _counts(tiny_binary, tmp_path) == (0, 0)  # the first setting is still cached


def test_rewritten_source_file_invalidates_only_its_entry(tiny_binary, copy_of, tmp_path):
    root = copy_of(tiny_binary)
    assert _counts(root, tmp_path)[1] == 25
    f = root / "lift_slow" / "ball_blue" / "trial-2" / "audio.bin"
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 10_000_000))
    v, a = _counts(root, tmp_path)
    assert (v, a) == (0, 1)


def test_haptic_preprocessed_inputs_are_cached(tiny_binary, tmp_path):
    _load(tiny_binary, tmp_path)
    haptic_entries = list((tmp_path / "haptic-resample").rglob("*.npz"))
    assert len(haptic_entries) == 25
    with np.load(haptic_entries[0], allow_pickle=False) as z:
        assert z["value"].shape[1] == 7 and z["value"].dtype == np.float32


def test_unknown_dataset_option_is_a_clear_error(tiny_binary):
    with pytest.raises(ValueError, match=r"unknown options dataset\.colour"):
        RunConfig.from_dict({"out": "x", "dataset": {"layout": "binary", "root": str(tiny_binary), "colour": "blue"}})


def test_an_entry_of_another_dimension_than_the_encoder_is_recomputed(tmp_path):
    """Entries of the wrong dimension were used (a 100-d camera model trained without error): given
    the encoder's dim, such an entry is a miss, recomputed and counted as repaired, naming its
    shape."""
    cache = FeatureCache(tmp_path)
    cache.put(_key(), np.ones((3, 100), np.float32))
    assert cache.get(_key(), dim=16) is None
    assert cache.stats.repaired == 1 and "shape (3, 100), the encoder's dim is 16" in cache.stats.repaired_entries[0]
    cache.put(_key(), np.ones((3, 16), np.float32))
    assert cache.get(_key(), dim=16).shape == (3, 16)


def test_a_cached_entry_of_the_wrong_dimension_never_reaches_training(tiny_binary, tmp_path):
    cache_dir = tmp_path / "c"
    good = _load(tiny_binary, cache_dir)
    for f in cache_dir.rglob("*.npz"):
        with np.load(f, allow_pickle=False) as z:
            key, value = str(z["key"]), z["value"]
        if value.ndim == 2 and value.dtype.kind == "f" and '"haptic' not in key:
            with open(f, "wb") as out:
                np.savez(out, value=np.zeros((value.shape[0], value.shape[1] + 7), value.dtype), key=np.array(key))
    again = _load(tiny_binary, cache_dir)
    for m, v in good.modalities.items():
        assert again.modalities[m].shape == v.shape, m
