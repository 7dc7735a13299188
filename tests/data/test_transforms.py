"""Standardisation with training-fold statistics; NaN is repaired with the training mean at use
time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mosaic.catalog import get_fold, load_catalog
from mosaic.data.layouts.features import load_behavior
from mosaic.data.transforms import Standardizer, standardize_modalities


def test_fit_uses_training_rows_and_ignores_nan() -> None:
    train = np.array([[1.0, 10.0], [3.0, np.nan], [5.0, 30.0]])
    st = Standardizer.fit(train)
    np.testing.assert_allclose(st.mean, [3.0, 20.0])
    np.testing.assert_allclose(st.std, [np.std([1.0, 3.0, 5.0]), 10.0], rtol=1e-6)


def test_nan_is_filled_with_the_training_mean() -> None:
    train = np.array([[1.0, 10.0], [3.0, np.nan], [5.0, 30.0]])
    test = np.array([[np.nan, 40.0], [7.0, np.nan], [np.inf, -np.inf]])
    st = Standardizer.fit(train)
    out = st.transform(test)
    assert out.dtype == np.float32 and np.isfinite(out).all()
    # standardised, a missing value is the training mean, i.e. exactly 0
    assert out[0, 0] == 0.0 and out[1, 1] == 0.0 and out[2, 0] == 0.0 and out[2, 1] == 0.0
    np.testing.assert_allclose(out[0, 1], (40.0 - 20.0) / 10.0, rtol=1e-6)
    np.testing.assert_allclose(out[1, 0], (7.0 - 3.0) / np.std([1.0, 3.0, 5.0]), rtol=1e-6)
    # undoing the scaling gives back the training mean where the value was missing
    restored = out * st.std + st.mean
    np.testing.assert_allclose(restored[0, 0], 3.0)
    np.testing.assert_allclose(restored[1, 1], 20.0)


def test_test_rows_do_not_change_the_statistics() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(20, 3))
    x[15:] += 100.0  # "test" rows far away
    train_idx = np.arange(15)
    st = Standardizer.fit(x[train_idx])
    np.testing.assert_allclose(st.mean, x[:15].mean(axis=0), rtol=1e-5)
    out = standardize_modalities({"m": x}, train_idx)["m"]
    np.testing.assert_allclose(out[:15].mean(axis=0), 0.0, atol=1e-5)
    np.testing.assert_allclose(out[:15].std(axis=0), 1.0, rtol=1e-4)
    assert (out[15:] > 50).all()


def test_inf_in_training_rows_is_missing_too() -> None:
    st = Standardizer.fit(np.array([[1.0], [3.0], [np.inf]]))
    np.testing.assert_allclose(st.mean, [2.0])
    np.testing.assert_allclose(st.std, [1.0])


def test_constant_and_all_nan_columns() -> None:
    st = Standardizer.fit(np.array([[2.0, np.nan], [2.0, np.nan]]))
    np.testing.assert_array_equal(st.mean, [2.0, 0.0])
    np.testing.assert_array_equal(st.std, [1.0, 1.0])
    np.testing.assert_array_equal(st.transform(np.array([[3.0, np.nan]])), [[1.0, 0.0]])


def test_zero_training_rows_is_an_error() -> None:
    with pytest.raises(ValueError, match="zero training rows"):
        Standardizer.fit(np.zeros((0, 4)))


def test_signals_are_standardised_per_channel() -> None:
    rng = np.random.default_rng(2)
    sig = rng.normal(loc=[5.0, -3.0], scale=[2.0, 0.5], size=(6, 50, 2))
    out = standardize_modalities({"s": sig}, np.arange(4))["s"]
    assert out.shape == sig.shape
    np.testing.assert_allclose(out[:4].reshape(-1, 2).mean(axis=0), 0.0, atol=1e-5)
    np.testing.assert_allclose(out[:4].reshape(-1, 2).std(axis=0), 1.0, rtol=1e-4)


def test_real_hold_vibro_nan_row_is_repaired_with_the_training_mean(tmp_path: Path, real_data: Path) -> None:
    """The NaN row of hold_vibro, once aligned with a repaired haptics file, becomes the training
    mean."""
    feats = tmp_path / "features"
    feats.mkdir()
    for m in ("vibro", "haptics"):
        lines = (real_data / "features" / f"hold_{m}.txt").read_text().splitlines()
        if m == "haptics":  # give the otter's ragged row a full width so its trial is kept
            width = max(len(ln.split(",")) for ln in lines)
            lines = [ln + ",0" * (width - len(ln.split(","))) for ln in lines]
        (feats / f"hold_{m}.txt").write_text("\n".join(lines) + "\n")
    hold = load_behavior("hold", tmp_path)
    assert hold.report.nan_values == 100 and hold.report.nan_values_kept == 100
    otter = hold.keys().index(("smallstuffedanimal_otter", 3))
    assert np.isnan(hold.modalities["vibro"][otter]).all()
    fold = get_fold(0, load_catalog())
    train_idx = hold.rows_of(fold.train)
    assert otter in set(train_idx.tolist())  # the otter is a training object in fold 0
    out = standardize_modalities(hold.modalities, train_idx)["vibro"]
    np.testing.assert_array_equal(out[otter], np.zeros(100, np.float32))
    mean = np.nanmean(hold.modalities["vibro"][train_idx].astype(np.float64), axis=0)
    st = Standardizer.fit(hold.modalities["vibro"][train_idx])
    np.testing.assert_allclose(st.mean, mean, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out[otter] * st.std + st.mean, mean, rtol=1e-5, atol=1e-6)


# --- input transforms (before standardisation, per row)
# --------------------------------------------------

def test_hellinger_maps_counts_to_root_proportions_and_counts_repairs() -> None:
    from mosaic.data.transforms import hellinger, l1_normalise

    x = np.array([[9.0, 0.0, 16.0, 0.0], [1.0, -2147483519.0, 3.0, np.nan], [0.0, 0.0, 0.0, 0.0]])
    h, repaired = hellinger(x)
    assert repaired == 1  # the overflowed bin, set to 0
    np.testing.assert_allclose(h[0], np.sqrt([9 / 25, 0, 16 / 25, 0]), rtol=1e-6)
    np.testing.assert_allclose(h[1, :3], np.sqrt([0.25, 0.0, 0.75]), rtol=1e-6)
    assert np.isnan(h[1, 3])  # NaN stays missing: standardisation repairs it with the training mean
    np.testing.assert_array_equal(h[2], np.zeros(4))  # an empty histogram stays empty, not NaN
    np.testing.assert_allclose((h[0] ** 2).sum(), 1.0, rtol=1e-6)
    p, _ = l1_normalise(x[:1] * 7)  # proportions do not depend on the histogram's total
    np.testing.assert_allclose(p, l1_normalise(x[:1])[0])


def test_colour_marginals_sum_a_joint_histogram_per_channel_then_map_by_hellinger() -> None:
    from mosaic.data.transforms import colour_marginals, hellinger

    cube = np.zeros((3, 2, 2, 2))
    cube[0, 1, 0, 1] = 6.0  # one colour: channel 1 at bin 1, channel 2 at bin 0, channel 3 at bin 1
    cube[1] = 1.0  # every joint bin once: each channel's marginal is flat
    cube[2, 0, 1, 1], cube[2, 1, 1, 0] = 3.0, -2147483519.0  # an overflowed bin, repaired to 0 and counted
    m, repaired = colour_marginals(cube.reshape(3, 8))
    assert m.shape == (3, 6) and repaired == 1
    np.testing.assert_allclose(m[0], np.sqrt([0, 1, 1, 0, 0, 1]) / np.sqrt(3), rtol=1e-6)
    np.testing.assert_allclose(m[1], np.full(6, np.sqrt(1 / 6)), rtol=1e-6)
    np.testing.assert_allclose(m[2], np.sqrt([1, 0, 0, 1, 0, 1]) / np.sqrt(3), rtol=1e-6)
    np.testing.assert_allclose(m, hellinger(np.concatenate(  # the same as Hellinger of the summed marginals
        [cube.clip(0).sum((2, 3)), cube.clip(0).sum((1, 3)), cube.clip(0).sum((1, 2))], 1))[0], rtol=1e-6)
    with_nan = cube[:1].reshape(1, 8).copy()
    with_nan[0, 0] = np.nan  # joint bin (0, 0, 0): the first bin of each channel is missing, the rest kept
    m, _ = colour_marginals(with_nan)
    assert np.isnan(m[0, [0, 2, 4]]).all() and np.isfinite(m[0, [1, 3, 5]]).all()
    with pytest.raises(ValueError, match="colour marginals need a joint histogram of k\\*\\*3 bins, got 10 per row"):
        colour_marginals(np.ones((2, 10)))


def test_apply_input_transforms_skips_modalities_the_data_lacks_and_names_one_that_does_not_fit() -> None:
    from mosaic.data.transforms import apply_input_transforms

    mods = {"color": np.array([[1.0, 3.0]]), "surf": np.array([[-1.0, 2.0]])}
    out, repaired = apply_input_transforms(mods, {"color": "l1", "haptics": "hellinger"})
    np.testing.assert_allclose(out["color"], [[0.25, 0.75]])
    assert out["surf"] is mods["surf"] and repaired == {"color": 0}
    # a transform that does not fit the data (one's own colour feature, not a k**3 joint histogram)
    # says which modality and how to choose another
    with pytest.raises(ValueError, match=r"^color: colour marginals need a joint histogram of k\*\*3 bins, got 2 "
                                         r"per row; another input transform for it: dataset.transforms "
                                         r"\(--transforms color=hellinger, or none\)$"):
        apply_input_transforms(mods, {"color": "colour-marginals"})


def test_real_look_color_goes_through_colour_marginals_and_its_overflowed_bin_is_counted(real_data: Path) -> None:
    from mosaic.config import DatasetConfig
    from mosaic.data.loading import dataset_transforms, load_dataset

    cfg = DatasetConfig(root=str(real_data))
    assert dataset_transforms(cfg) == {"color": "colour-marginals"}
    look = load_dataset(cfg, ["look"], progress=False)["look"]
    raw = load_behavior("look", real_data)
    assert look.report.transformed == {"color": "colour-marginals"}
    assert look.report.transform_repairs == 1  # smallstuffedanimal_moose_t2: one bin of -2147483519
    moose = raw.keys().index(("smallstuffedanimal_moose", 2))
    assert raw.modalities["color"][moose].min() < -2e9 and look.modalities["color"].shape == (len(raw.objects), 24)
    counts = raw.modalities["color"][moose].clip(0).reshape(8, 8, 8)
    np.testing.assert_allclose(look.modalities["color"][moose] ** 2 * 3 * counts.sum(), counts.sum((1, 2)).tolist()
                               + counts.sum((0, 2)).tolist() + counts.sum((0, 1)).tolist(), rtol=1e-4)
    np.testing.assert_allclose((look.modalities["color"] ** 2).sum(1), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(look.modalities["surf"], raw.modalities["surf"])
    none = load_dataset(DatasetConfig(root=str(real_data), transforms={}), ["look"], progress=False)["look"]
    np.testing.assert_array_equal(none.modalities["color"], raw.modalities["color"])


def test_unknown_input_transform_is_an_error_naming_the_known_ones(real_data: Path) -> None:
    from mosaic.config import ConfigError, DatasetConfig, RunConfig
    from mosaic.data.loading import load_dataset
    from mosaic.registry import RegistryError

    with pytest.raises(RegistryError, match="unknown input transform 'sqrtt'; known: colour-marginals, hellinger"):
        load_dataset(DatasetConfig(root=str(real_data), transforms={"color": "sqrtt"}), ["look"], progress=False)
    with pytest.raises(ConfigError, match="dataset.transforms must map"):
        RunConfig(out="x", dataset=DatasetConfig(transforms=["color"])).validate()
    assert RunConfig.paper("x").dataset.transforms == {}  # the paper's recipe: raw features
