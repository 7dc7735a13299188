"""The CY101 feature loader: the real data with its real defects, and bad inputs on synthetic
files."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from mosaic.catalog import BEHAVIORS, Catalog, load_catalog, load_catalog_from
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.layouts.features import (
    FeatureFileError,
    load_behavior,
    load_features,
    modality_files,
    parse_feature_file,
)
from mosaic.paths import DataMissingError

DIMS = {"audio": 100, "flow": 10, "haptics": 70, "surf": 128, "vibro": 100}
EXPECTED_MODALITIES = {b: dict(DIMS) for b in BEHAVIORS}
EXPECTED_MODALITIES["look"] = {"color": 512, "surf": 128}
EXPECTED_MODALITIES["grasp"] = {**DIMS, "fingers": 6}


def _raw_rows(path: Path) -> dict[str, list[str]]:
    """A file's lines as ``{row name: value fields}`` (a plain reading, independent of the
    loader)."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            name, *vals = line.split(",")
            out[name] = vals
    return out


@pytest.fixture(scope="module")
def real(real_data: Path) -> dict[str, BehaviorData]:
    return load_features(real_data)


# ---- the real data
# ------------------------------------------------------------------------------------------


def test_all_ten_behaviors_load_with_their_modalities(real: dict[str, BehaviorData]) -> None:
    assert list(real) == list(BEHAVIORS)
    for b, bd in real.items():
        assert bd.behavior == b
        assert {m: a.shape[1] for m, a in bd.modalities.items()} == EXPECTED_MODALITIES[b]
        assert {m: d[0] for m, d in bd.report.modalities.items()} == EXPECTED_MODALITIES[b]
        for a in bd.modalities.values():
            assert a.dtype == np.float32
            assert a.shape[0] == len(bd) == bd.report.trials
        assert len(set(bd.keys())) == len(bd)  # one row per (object, trial)
        assert set(bd.trials.tolist()) <= {1, 2, 3, 4, 5}


def test_trial_counts(real: dict[str, BehaviorData]) -> None:
    counts = {b: len(bd) for b, bd in real.items()}
    assert counts == {"look": 498, "crush": 499, "grasp": 499, "hold": 498, "lift_slow": 499, "low_drop": 499,
                      "poke": 499, "push": 500, "shake": 499, "tap": 498}


def test_rows_are_aligned_with_the_files(real: dict[str, BehaviorData], real_data: Path) -> None:
    """Every kept trial is in every modality file and its row holds exactly that file's values."""
    rng = np.random.default_rng(0)
    for b, bd in real.items():
        for m, path in modality_files(real_data / "features", b).items():
            raw = _raw_rows(path)
            for i in rng.choice(len(bd), size=25, replace=False):
                name = f"{bd.objects[i]}_t{bd.trials[i]}"
                expected = np.array(raw[name], dtype=np.float64).astype(np.float32)
                np.testing.assert_array_equal(bd.modalities[m][i], expected, err_msg=f"{b}/{m}/{name}")


def test_kept_trials_are_those_in_every_modality(real: dict[str, BehaviorData], real_data: Path) -> None:
    catalog = load_catalog()
    for b, bd in real.items():
        per_file = []
        for path in modality_files(real_data / "features", b).values():
            raw = _raw_rows(path)
            width = Counter(len(v) for v in raw.values()).most_common(1)[0][0]
            per_file.append({n for n, v in raw.items() if len(v) == width and n.rsplit("_t", 1)[0] in catalog.objects})
        common = set.intersection(*per_file)
        assert {f"{o}_t{t}" for o, t in bd.keys()} == common, b
        every = {f"{o}_t{k}" for o in catalog.names for k in range(1, 6)}
        assert set(bd.report.missing_trials) == every - common, b


def test_hold_ragged_haptics_row_is_dropped_by_name(real: dict[str, BehaviorData]) -> None:
    hold = real["hold"]
    assert hold.report.dropped_rows == ["haptics:smallstuffedanimal_otter_t3"]
    assert ("smallstuffedanimal_otter", 3) not in hold.keys()
    assert "smallstuffedanimal_otter_t3" in hold.report.missing_trials
    for b, bd in real.items():
        if b != "hold":
            assert bd.report.dropped_rows == [], b


def test_hold_vibro_nan_row_is_counted(real: dict[str, BehaviorData], real_data: Path) -> None:
    raw = _raw_rows(real_data / "features" / "hold_vibro.txt")
    assert sum(v.strip().lower() == "nan" for vals in raw.values() for v in vals) == 100  # the file itself
    hold = real["hold"]
    assert hold.report.nan_values == 100
    # the NaN row is the otter's 3rd trial, which the ragged haptics row removes from the aligned
    # data
    assert hold.report.nan_values_kept == 0
    assert not any(np.isnan(a).any() for a in hold.modalities.values())
    for b, bd in real.items():
        if b != "hold":
            assert bd.report.nan_values == 0, b
        for a in bd.modalities.values():
            assert np.isfinite(a).all(), b


def test_missing_trials_are_named(real: dict[str, BehaviorData]) -> None:
    missing = {b: bd.report.missing_trials for b, bd in real.items()}
    assert missing["look"] == ["ball_blue_t1", "basket_cylinder_t5"]
    assert missing["tap"] == ["basket_cylinder_t5", "noodle_1_t1"]
    assert missing["hold"] == ["basket_cylinder_t5", "smallstuffedanimal_otter_t3"]
    assert missing["push"] == []
    for b in ("crush", "grasp", "lift_slow", "low_drop", "poke", "shake"):
        assert missing[b] == ["basket_cylinder_t5"], b
    assert ("basket_cylinder", 5) not in real["tap"].keys()
    assert ("noodle_1", 1) not in real["tap"].keys()
    assert ("noodle_1", 1) in real["push"].keys()


def test_no_object_rows_are_excluded(real: dict[str, BehaviorData]) -> None:
    for b, bd in real.items():
        assert "no_object" not in set(bd.objects.tolist())
        assert set(bd.objects.tolist()) <= set(load_catalog().names)
        expected = [f"{m}:no_object_t{k}" for m in ("fingers", "haptics") if m in bd.modalities and b != "look"
                    for k in range(1, 6)]
        assert sorted(bd.report.excluded_rows) == sorted(expected), b


def test_display_names_load_under_the_file_name(real_data: Path) -> None:
    got = load_features(real_data, ["press", "drop", "crush"])
    assert list(got) == ["crush", "low_drop"]
    assert got["crush"].behavior == "crush"
    one = load_behavior("lift", real_data)
    assert one.behavior == "lift_slow" and len(one) == 499


def test_data_found_through_environment(monkeypatch: pytest.MonkeyPatch, real_data: Path) -> None:
    monkeypatch.setenv("MOSAIC_DATA", str(real_data))
    bd = load_behavior("look")
    assert len(bd) == 498


# ---- bad inputs on synthetic files
# ---------------------------------------------------------------------------


@pytest.fixture
def tiny_catalog(tmp_path: Path) -> Catalog:
    props = {
        "ball_a": {"category": "ball", "properties": {"Color": ["red"]}},
        "ball_b": {"category": "ball", "properties": {"Color": ["blue"]}},
    }
    p, s = tmp_path / "props.json", tmp_path / "syns.json"
    p.write_text(json.dumps(props))
    s.write_text("{}")
    return load_catalog_from(p, s)


def _write(root: Path, name: str, lines: list[str]) -> Path:
    (root / "features").mkdir(parents=True, exist_ok=True)
    path = root / "features" / name
    path.write_text("".join(ln + "\n" for ln in lines))
    return path


def _full(dim: int, value: float = 1.0, objects: tuple[str, ...] = ("ball_a", "ball_b")) -> list[str]:
    return [f"{o}_t{k}," + ",".join(str(value + k + j) for j in range(dim)) for o in objects for k in range(1, 6)]


def test_missing_data_dir_says_how_to_get_data(tmp_path: Path) -> None:
    where = tmp_path / "nothing-here"
    with pytest.raises(DataMissingError) as e:
        load_behavior("tap", where)
    msg = str(e.value)
    assert "mosaic data download" in msg
    assert str(where) in msg
    assert "--data" in msg and "MOSAIC_DATA" in msg
    assert isinstance(e.value, FileNotFoundError)


def test_features_dir_without_feature_files_is_missing_data(tmp_path: Path) -> None:
    (tmp_path / "features").mkdir()
    (tmp_path / "features" / "README").write_text("nothing\n")
    with pytest.raises(DataMissingError, match="mosaic data download"):
        load_features(tmp_path)


def test_missing_data_through_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MOSAIC_DATA", str(tmp_path / "gone"))
    with pytest.raises(DataMissingError, match="gone"):
        load_behavior("tap")


def test_empty_file_is_refused(tmp_path: Path, tiny_catalog: Catalog) -> None:
    _write(tmp_path, "tap_audio.txt", _full(3))
    _write(tmp_path, "tap_haptics.txt", ["", "   "])
    with pytest.raises(FeatureFileError, match="tap_haptics.txt is empty"):
        load_behavior("tap", tmp_path, tiny_catalog)


def test_file_without_values_is_refused(tmp_path: Path, tiny_catalog: Catalog) -> None:
    path = _write(tmp_path, "tap_audio.txt", ["ball_a_t1", "ball_a_t2"])
    with pytest.raises(FeatureFileError, match="no feature values"):
        parse_feature_file(path, tiny_catalog)


def test_ragged_rows_are_dropped_by_name(tmp_path: Path, tiny_catalog: Catalog) -> None:
    lines = _full(4)
    lines[2] = "ball_a_t3,1,2,3"  # one value short
    lines[7] = "ball_b_t3,1,2,3,4,5"  # one too many
    _write(tmp_path, "tap_audio.txt", lines)
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    assert bd.modalities["audio"].shape == (8, 4)
    assert bd.report.dropped_rows == ["audio:ball_a_t3", "audio:ball_b_t3"]
    assert bd.report.missing_trials == ["ball_a_t3", "ball_b_t3"]
    assert ("ball_a", 3) not in bd.keys()


def test_nan_and_inf_values_become_nan_and_are_counted(tmp_path: Path, tiny_catalog: Catalog) -> None:
    lines = _full(3)
    lines[0] = "ball_a_t1,NaN,2,inf"
    lines[1] = "ball_a_t2,-inf,nan,3"
    lines[5] = "ball_b_t1,1e39,-1e40,1"  # finite as float64 but beyond float32: must not become inf
    _write(tmp_path, "tap_audio.txt", lines)
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    a = bd.modalities["audio"]
    assert len(bd) == 10
    assert np.isinf(a).sum() == 0
    assert bd.report.nan_values == 6
    assert bd.report.nan_values_kept == 6
    assert int(np.isnan(a).sum()) == 6
    row = a[bd.keys().index(("ball_a", 1))]
    assert np.isnan(row[0]) and row[1] == 2.0 and np.isnan(row[2])
    row = a[bd.keys().index(("ball_b", 1))]
    assert np.isnan(row[:2]).all() and row[2] == 1.0
    assert bd.report.dropped_rows == []


def test_nan_in_a_dropped_trial_is_counted_but_not_kept(tmp_path: Path, tiny_catalog: Catalog) -> None:
    audio = _full(3)
    audio[0] = "ball_a_t1,nan,nan,nan"
    haptics = [ln for ln in _full(2) if not ln.startswith("ball_a_t1,")]
    _write(tmp_path, "tap_audio.txt", audio)
    _write(tmp_path, "tap_haptics.txt", haptics)
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    assert bd.report.nan_values == 3
    assert bd.report.nan_values_kept == 0
    assert bd.report.missing_trials == ["ball_a_t1"]


def test_unparseable_numbers_drop_the_row(tmp_path: Path, tiny_catalog: Catalog) -> None:
    lines = _full(3)
    lines[3] = "ball_a_t4,1,two,3"
    lines[4] = "ball_a_t5,1,,3"
    _write(tmp_path, "tap_audio.txt", lines)
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    assert bd.report.dropped_rows == ["audio:ball_a_t4", "audio:ball_a_t5"]
    assert bd.report.missing_trials == ["ball_a_t4", "ball_a_t5"]
    assert len(bd) == 8


def test_rows_without_a_trial_name_are_dropped(tmp_path: Path, tiny_catalog: Catalog) -> None:
    lines = [*_full(2), "ball_a,1,2", "header,x,y"]
    table = parse_feature_file(_write(tmp_path, "tap_audio.txt", lines), tiny_catalog)
    assert table.dropped_rows == ["audio:ball_a", "audio:header"]
    assert len(table.rows) == 10


def test_duplicate_rows_keep_the_first(tmp_path: Path, tiny_catalog: Catalog) -> None:
    lines = [*_full(2), "ball_a_t2,100,200"]
    _write(tmp_path, "tap_audio.txt", lines)
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    assert bd.report.dropped_rows == ["audio:ball_a_t2 (duplicate)"]
    assert len(bd) == 10
    np.testing.assert_array_equal(bd.modalities["audio"][bd.keys().index(("ball_a", 2))], [3.0, 4.0])


def test_unknown_objects_are_excluded_by_name(tmp_path: Path, tiny_catalog: Catalog) -> None:
    lines = [*_full(2), "no_object_t1,0,0", "ball_zzz_t1,5,5"]
    _write(tmp_path, "tap_audio.txt", lines)
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    assert bd.report.excluded_rows == ["audio:no_object_t1", "audio:ball_zzz_t1"]
    assert set(bd.objects.tolist()) == {"ball_a", "ball_b"}
    assert bd.report.dropped_rows == [] and bd.report.missing_trials == []


def test_modalities_with_different_trials_keep_the_common_ones(tmp_path: Path, tiny_catalog: Catalog) -> None:
    audio = [ln for ln in _full(3) if not ln.startswith(("ball_a_t2,", "ball_b_t5,"))]
    haptics = [ln for ln in _full(2, 10.0) if not ln.startswith("ball_a_t4,")]
    _write(tmp_path, "tap_audio.txt", audio)
    _write(tmp_path, "tap_haptics.txt", haptics)
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    assert bd.report.missing_trials == ["ball_a_t2", "ball_a_t4", "ball_b_t5"]
    assert len(bd) == 7 and bd.report.trials == 7
    assert bd.modality_names == ["audio", "haptics"]
    for i, (_, t) in enumerate(bd.keys()):  # the synthetic rows hold base + trial + column
        np.testing.assert_array_equal(bd.modalities["audio"][i], [1.0 + t + j for j in range(3)])
        np.testing.assert_array_equal(bd.modalities["haptics"][i], [10.0 + t + j for j in range(2)])
    assert bd.keys() == sorted(bd.keys())


def test_row_order_in_the_files_does_not_matter(tmp_path: Path, tiny_catalog: Catalog) -> None:
    _write(tmp_path, "tap_audio.txt", _full(2))
    _write(tmp_path, "tap_haptics.txt", list(reversed(_full(2, 5.0))))
    bd = load_behavior("tap", tmp_path, tiny_catalog)
    for i, (_, t) in enumerate(bd.keys()):
        assert bd.modalities["audio"][i, 0] == 1.0 + t
        assert bd.modalities["haptics"][i, 0] == 5.0 + t


def test_unknown_behavior_is_refused(tmp_path: Path, tiny_catalog: Catalog, real_data: Path) -> None:
    with pytest.raises(ValueError, match="unknown behavior 'squeeze'"):
        load_behavior("squeeze", real_data)
    with pytest.raises(ValueError, match="unknown behavior 'squeeze'"):
        load_features(real_data, ["tap", "squeeze"])


def test_behavior_without_files_is_refused(tmp_path: Path, tiny_catalog: Catalog) -> None:
    _write(tmp_path, "tap_audio.txt", _full(2))
    with pytest.raises(FeatureFileError, match="no feature files for behavior push"):
        load_behavior("push", tmp_path, tiny_catalog)


def test_modality_files_do_not_mix_behaviors(tmp_path: Path) -> None:
    for name in ("lift_slow_audio.txt", "lift_slow_haptics.txt", "low_drop_audio.txt", "look_color.txt"):
        _write(tmp_path, name, ["x_t1,1"])
    feats = tmp_path / "features"
    assert sorted(modality_files(feats, "lift_slow")) == ["audio", "haptics"]
    assert sorted(modality_files(feats, "lift")) == ["audio", "haptics"]
    assert sorted(modality_files(feats, "low_drop")) == ["audio"]
    assert sorted(modality_files(feats, "look")) == ["color"]
    assert modality_files(feats, "tap") == {}


# ---- BehaviorData
# --------------------------------------------------------------------------------------------


def test_behavior_data_rows_subset_and_shape_checks(real: dict[str, BehaviorData]) -> None:
    tap = real["tap"]
    idx = tap.rows_of(["ball_base", "noodle_1"])
    assert sorted(set(tap.objects[idx].tolist())) == ["ball_base", "noodle_1"]
    assert len(idx) == 9  # noodle_1_t1 is missing in tap
    sub = tap.subset(idx)
    assert len(sub) == 9 and sub.behavior == "tap"
    np.testing.assert_array_equal(sub.modalities["audio"], tap.modalities["audio"][idx])
    assert sub.keys() == [k for k in tap.keys() if k[0] in ("ball_base", "noodle_1")]
    with pytest.raises(ValueError, match="tap/audio: 3 rows, expected 2"):
        BehaviorData("tap", np.array(["a", "b"]), np.array([1, 2]), {"audio": np.zeros((3, 4))})
    with pytest.raises(ValueError, match="3 trial numbers for 2 rows"):
        BehaviorData("tap", np.array(["a", "b"]), np.array([1, 2, 3]), {})


def test_binary_garbage_in_a_feature_file_names_the_file(real_data, tmp_path, capsys):
    import shutil

    from mosaic.cli import main

    data = tmp_path / "cy101"
    shutil.copytree(real_data / "features", data / "features")
    (data / "features" / "tap_audio.txt").write_bytes(bytes(range(256)) * 40)
    rc = main(["train", "--data", str(data), "--out", str(tmp_path / "run"), "--behaviors", "tap", "--folds", "0",
               "--epochs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "tap_audio.txt is not a text feature file" in err and "Traceback" not in err
