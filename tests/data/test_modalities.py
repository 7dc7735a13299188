"""``dataset.modalities``: a modality ablation, on the features and on recordings (where the others
are never read or encoded)."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import FakeAudio, FakeVision, load_fake

from mosaic.config import ConfigError, DatasetConfig, RunConfig
from mosaic.data.loading import load_dataset


def test_features_keep_the_chosen_modalities_on_the_same_rows(real_data) -> None:
    full = load_dataset(DatasetConfig(root=str(real_data)), ["look", "tap"], progress=False)
    some = load_dataset(DatasetConfig(root=str(real_data), modalities=["surf", "haptics"]), ["look", "tap"],
                        progress=False)
    assert list(some["look"].modalities) == ["surf"] and sorted(some["tap"].modalities) == ["haptics", "surf"]
    for b in ("look", "tap"):
        assert some[b].objects.tolist() == full[b].objects.tolist()
        for m, a in some[b].modalities.items():
            np.testing.assert_array_equal(a, full[b].modalities[m])
    # the colour histogram's default transform is simply not needed when colour is left out
    assert "color" not in some["look"].report.transformed
    assert full["look"].report.transformed == {"color": "colour-marginals"}


@pytest.mark.parametrize(("modalities", "message"), [
    (["colour"], "colour in none of the behaviors loaded; they have color, surf"),
    (["audio", "surf"], "audio in none of the behaviors loaded"),
    (["color"], None),
])
def test_unknown_or_empty_choices_are_errors(real_data, modalities, message) -> None:
    if message is None:
        assert list(load_dataset(DatasetConfig(root=str(real_data), modalities=modalities), ["look"],
                                 progress=False)["look"].modalities) == ["color"]
        with pytest.raises(ValueError, match="leaves behavior tap nothing .it has audio"):
            load_dataset(DatasetConfig(root=str(real_data), modalities=modalities), ["look", "tap"], progress=False)
        return
    with pytest.raises(ValueError, match=message):
        load_dataset(DatasetConfig(root=str(real_data), modalities=modalities), ["look"], progress=False)


def test_recordings_never_encode_a_left_out_modality(tiny_binary, fake_encoders, tmp_path) -> None:
    vision, audio = FakeVision.frames_encoded, FakeAudio.clips_encoded
    data = load_fake("binary", tiny_binary, ["shake"], cache_dir=tmp_path, modalities=["audio", "haptic"])
    assert FakeVision.frames_encoded == vision and FakeAudio.clips_encoded > audio
    assert list(data["shake"].modalities) == ["audio", "haptic"]
    with pytest.raises(ValueError, match="leaves behavior look nothing .it has vision"):  # before any extraction
        load_fake("binary", tiny_binary, ["look", "shake"], cache_dir=tmp_path / "other", modalities=["audio"])
    assert FakeVision.frames_encoded == vision


def test_the_choice_is_checked_and_keeps_the_paper_columns_off() -> None:
    for bad in ([], "surf", [""], [3]):
        with pytest.raises(ConfigError, match="dataset.modalities"):
            RunConfig(out="x", dataset=DatasetConfig(modalities=bad)).validate()
    assert RunConfig(out="x").paper_comparable()
    assert not RunConfig(out="x", dataset=DatasetConfig(modalities=["surf"])).paper_comparable()
