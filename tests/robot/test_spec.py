"""The native version-2 spec: declared rates honoured, any channel count, every bad input named by
file and field."""

from __future__ import annotations

import copy
import dataclasses
import io
import json

import numpy as np
import pytest

from mosaic.catalog import SplitError, kfold_splits, leave_one_out_splits, load_catalog, make_folds
from mosaic.config import DatasetConfig
from mosaic.data.layouts.native import METADATA, NativeDataset, trial_file
from mosaic.data.layouts.spec import SpecError
from mosaic.data.loading import dataset_catalog
from mosaic.data.synthetic.robot import robot_spec
from mosaic.data.writers import write_native_trial

OBJECTS = {"sponge_1": "sponge", "sponge_2": "sponge", "brick_1": "brick", "brick_2": "brick"}


def _write(root, spec, frames_per_s=30, hz=100, seconds=2.0, step=1, hz_step=1):
    rng = np.random.default_rng(0)
    for o in OBJECTS:
        for k in spec["behaviors"]["squeeze"]["trials"]:
            n = int(seconds * frames_per_s * step)
            frames = rng.integers(0, 255, (n, 24, 32, 3), dtype=np.uint8)[::step]
            wrench = rng.normal(size=(int(seconds * hz * hz_step), 6)).astype(np.float32)[::hz_step]
            write_native_trial(trial_file(root, "squeeze", o, k), {"camera": frames, "wrench": wrench})
            write_native_trial(trial_file(root, "slide", o, k), {"wrench": wrench})
    (root / METADATA).write_text(json.dumps(spec))
    return root


def test_declared_rates_are_honoured(tmp_path) -> None:
    """A 30 fps recording and its 10 fps subsample (and 100 Hz vs 50 Hz) resample to the same
    lengths."""
    fast = _write(tmp_path / "fast", robot_spec(OBJECTS, [1, 2], fps=30, hz=100))
    slow = _write(tmp_path / "slow", robot_spec(OBJECTS, [1, 2], fps=10, hz=50), frames_per_s=10, step=3,
                  hz=50, hz_step=2)
    t_fast, t_slow = (NativeDataset(r).timing("squeeze") for r in (fast, slow))
    assert t_fast.avg_frames == 60 and t_slow.avg_frames == 20
    assert t_fast.duration == pytest.approx(2.0) and t_slow.duration == pytest.approx(2.0)
    assert t_fast.video_frames == t_slow.video_frames == 20
    assert t_fast.haptic_samples == t_slow.haptic_samples == 100
    s_fast, s_slow = (NativeDataset(r).timing("slide") for r in (fast, slow))  # no camera: the time series' rate
    assert s_fast.haptic_samples == s_slow.haptic_samples == 100


def test_six_channel_series_load_at_their_declared_rate(tmp_path) -> None:
    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1, 2]))
    from mosaic.data.loading import load_dataset

    data = load_dataset(DatasetConfig(layout="native", root=str(root), cache_dir=str(tmp_path / "c")), ["slide"],
                        progress=False)
    assert data["slide"].modalities["wrench"].shape == (8, 100, 6)


def _bad(tmp_path, mutate) -> str:
    spec = robot_spec(OBJECTS, [1, 2])
    root = _write(tmp_path / "bad", spec)
    spec = copy.deepcopy(spec)
    mutate(spec)
    (root / METADATA).write_text(json.dumps(spec))
    with pytest.raises(ValueError) as e:
        ds = NativeDataset(root)
        for b in ds.behaviors():
            ds.trials(b)
    assert str(root / METADATA) in str(e.value)
    return str(e.value)


def test_bad_specs_name_the_file_and_the_field(tmp_path) -> None:
    def set_(path, value):
        def f(spec):
            node = spec
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = value
        return f

    assert "modalities.camera.encoder" in _bad(tmp_path, set_(["modalities", "camera", "encoder"], "nope"))
    assert "modalities.wrench.rate" in _bad(tmp_path, set_(["modalities", "wrench", "rate"], 0))
    assert "behaviors.slide.objects" in _bad(tmp_path, set_(["behaviors", "slide", "objects"], []))
    assert "objects.sponge_1.category" in _bad(tmp_path, set_(["objects", "sponge_1", "category"], ""))
    assert "duplicate" in _bad(tmp_path, set_(["behaviors", "slide", "objects"], ["sponge_1", "sponge_1"]))


def test_duplicate_keys_are_refused(tmp_path) -> None:
    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1]))
    text = (root / METADATA).read_text().replace('"objects": {', '"objects": {"sponge_1": {"category": "sponge"}, ', 1)
    (root / METADATA).write_text(text)
    with pytest.raises(SpecError, match="duplicate name 'sponge_1'"):
        NativeDataset(root)


def test_split_rules(tmp_path) -> None:
    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1]))
    catalog = dataset_catalog(DatasetConfig(layout="native", root=str(root)))
    assert [te for _, te in catalog.splits] == [("brick_1", "sponge_1"), ("brick_2", "sponge_2")]
    assert len(leave_one_out_splits(catalog)) == 4
    with pytest.raises(SplitError, match=r"sponge \(2\)"):
        kfold_splits(catalog, 3)
    spec = robot_spec({"sponge_1": "sponge", "brick_1": "brick", "brick_2": "brick"}, [1])
    (root / METADATA).write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=r"splits.*too few: sponge \(1\)"):
        dataset_catalog(DatasetConfig(layout="native", root=str(root)))
    (root / "s.yaml").write_text("fold_0: {train: [sponge_1], test: [brick_1]}\n"
                                 "fold_1: {train: [brick_1], test: [sponge_1]}\n")
    spec["splits"] = {"file": str(root / "s.yaml")}
    (root / METADATA).write_text(json.dumps(spec))
    catalog = dataset_catalog(DatasetConfig(layout="native", root=str(root)))
    assert [f.test for f in make_folds(catalog)] == [("brick_1",), ("sponge_1",)]


def test_cy101_folds_are_the_kfold_rule() -> None:
    import dataclasses

    cy = load_catalog()
    assert make_folds(dataclasses.replace(cy, splits=kfold_splits(cy))) == make_folds(cy)


def test_text_files_become_the_objects_descriptions(tmp_path) -> None:
    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1]))
    (root / "slide" / "sponge_1" / "text.txt").write_text("a grippy yellow sponge\n\nsomething soft\n")
    catalog = dataset_catalog(DatasetConfig(layout="native", root=str(root)))
    assert catalog.descriptions == {"sponge_1": ("a grippy yellow sponge", "something soft")}


def _rename(spec: dict, kind: str, old: str, new: str) -> dict:
    """``spec`` with the behavior / object / modality ``old`` renamed ``new`` everywhere it is
    used."""
    spec = copy.deepcopy(spec)
    spec[kind] = {new if k == old else k: v for k, v in spec[kind].items()}
    field = {"objects": "objects", "modalities": "modalities"}.get(kind)
    for e in spec["behaviors"].values():
        if field:
            e[field] = [new if x == old else x for x in e[field]]
    return spec


@pytest.mark.parametrize("kind, old, new", [
    ("behaviors", "slide", "../../x"),
    ("behaviors", "slide", ".."),
    ("objects", "sponge_1", "sponge/1"),
    ("objects", "sponge_1", "sponge\\1"),
    ("modalities", "wrench", "wre\x07nch"),
    ("behaviors", "slide", " slide"),
    ("behaviors", "slide", "s" * 101),
])
def test_an_unsafe_name_in_a_spec_is_refused_naming_the_file_and_the_name(tmp_path, kind, old, new) -> None:
    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1]))
    (root / METADATA).write_text(json.dumps(_rename(robot_spec(OBJECTS, [1]), kind, old, new)))
    with pytest.raises(SpecError) as e:
        NativeDataset(root)
    assert str(root / METADATA) in str(e.value) and repr(new)[:100] in str(e.value) and kind in str(e.value)


def test_an_unsafe_category_is_refused(tmp_path) -> None:
    spec = robot_spec(OBJECTS, [1])
    spec["objects"]["sponge_1"]["category"] = "../sponge"
    root = _write(tmp_path / "d", spec)
    with pytest.raises(SpecError, match=r"objects.sponge_1.category: unsafe category name '\.\./sponge'"):
        NativeDataset(root)


def test_a_v1_spec_with_an_unsafe_behavior_or_object_is_refused(tmp_path) -> None:
    meta = {"format": "mosaic-native", "version": 1, "behaviors": {"../tap": {"objects": ["ball_blue"]}}}
    (tmp_path / METADATA).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"mosaic_dataset.json: behaviors: unsafe behavior name '\.\./tap'"):
        NativeDataset(tmp_path)
    meta["behaviors"] = {"tap": {"objects": ["a/../../b"]}}
    (tmp_path / METADATA).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"behaviors.tap.objects: unsafe object name 'a/\.\./\.\./b'"):
        NativeDataset(tmp_path)


@pytest.mark.parametrize("name", ["../../x", "L/" + "../" * 10 + "{victim}/evil", "L/../../victim/evil"])
def test_train_on_a_behavior_named_as_a_path_writes_nothing_outside(tmp_path, capsys, name) -> None:
    """A behavior named as a path (through a link ``L`` that stays inside the dataset root) is
    refused before anything is written: neither the victim's files nor anything beside the dataset
    or the run."""
    from mosaic.cli import main

    name = name.format(victim=str(tmp_path / "victim").lstrip("/"))
    root = _write(tmp_path / "data", robot_spec(OBJECTS, [1]))
    (root / "sub").mkdir()
    (root / "L").symlink_to(root / "sub")
    spec = _rename(robot_spec(OBJECTS, [1]), "behaviors", "slide", name)
    (root / METADATA).write_text(json.dumps(spec))
    def outside_run() -> list:
        return sorted(p for p in tmp_path.rglob("*") if not p.is_relative_to(tmp_path / "run"))

    before = outside_run()
    rc = main(["train", "--dataset", "native", "--data", str(root), "--out", str(tmp_path / "run"),
               "--epochs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and str(root / METADATA) in err and f"unsafe behavior name {name!r}" in err
    assert not (tmp_path / "victim" / "evil.json").exists() and not (tmp_path / "x.json").exists()
    assert outside_run() == before  # nothing written beside the data, in it, or anywhere else but the run's lock


def _zeros_member(path, name: str, shape: tuple[int, ...]) -> None:
    """Add ``name`` to the zip at ``path``: an ``.npy`` of zeros of ``shape``, streamed (never in
    memory whole) and compressed to a few hundred kB."""
    import zipfile

    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "|u1", "fortran_order": False, "shape": shape})
    chunk = bytes(1 << 20)
    left = int(np.prod(shape))
    with zipfile.ZipFile(path, "a", zipfile.ZIP_DEFLATED) as zf, zf.open(name, "w", force_zip64=True) as f:
        f.write(header.getvalue())
        while left:
            f.write(chunk[:min(left, len(chunk))])
            left -= min(left, len(chunk))


def _rebuilt_with_zeros(root, frames: int):
    """Trial 1 of squeeze/sponge_1 rewritten: its wrench as it was, its camera ``frames`` zero
    frames (compressed)."""
    f = trial_file(root, "squeeze", "sponge_1", 1)
    with np.load(f) as z:
        wrench = z["wrench"]
    write_native_trial(f, {"wrench": wrench})
    _zeros_member(f, "camera.npy", (frames, 24, 32, 3))
    assert f.stat().st_size < 1 << 20
    return f


def test_a_small_trial_whose_frames_decompress_to_far_more_is_refused_unread(tmp_path, monkeypatch) -> None:
    """A trial of a few hundred kB whose camera member decompresses to 64 MB (a 6 MB file of 6 GB,
    scaled down): refused from its header, before it is decompressed, naming the file and member; by
    the duration its rate allows (970.9 s at 30 fps) and by the cap on any member's size."""
    import mosaic.data.layouts.native as native
    from mosaic.data.loading import check_dataset

    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1, 2]))
    f = _rebuilt_with_zeros(root, (64 << 20) // (24 * 32 * 3))
    monkeypatch.setattr(np, "load", None)  # nothing may be read: the trials are judged from their headers
    defective = NativeDataset(root).issues("squeeze").defective
    assert defective == [f"sponge_1_t1 ({f.name}: camera lasts 970.9 s at its declared rate, more than the 300 s a "
                         "trial may last)"]
    monkeypatch.setattr(native, "MAX_MEMBER_BYTES", 16 << 20)
    defective = NativeDataset(root).issues("squeeze").defective
    assert len(defective) == 1 and f"sponge_1_t1 ({f.name} unreadable: camera.npy declares shape (29127, 24, 32, " \
                                    "3) (67108608 bytes of uint8), more than the 16777216 bytes" in defective[0]
    monkeypatch.undo()
    report, rc = check_dataset("native", root)
    assert rc == 1 and report["behaviors"]["squeeze"]["usable_trials"] == 7


@pytest.mark.parametrize(("rate", "message"), [
    (1e-6, "brick_1_t1 (trial_1.npz: camera lasts 6e+07 s at its declared rate, more than the 300 s a trial may "
           "last)"),
    (120, "brick_1_t1 (trial_1.npz: wrench lasts 2 s but camera 0.5 s at their declared rates (is a rate wrong?))"),
])
def test_a_declared_rate_the_recordings_disagree_with_refuses_their_trials(tmp_path, rate, message) -> None:
    """``rate: 1e-6`` made train allocate 37-86 GiB: a trial's modalities must last what their rates
    say, the same time (within 25%) and at most 300 s; each refused trial names the modality."""
    spec = robot_spec(OBJECTS, [1, 2])
    root = _write(tmp_path / "d", spec)
    spec["modalities"]["camera"]["rate"] = rate
    (root / METADATA).write_text(json.dumps(spec))
    ds = NativeDataset(root)
    assert ds.trials("squeeze") == [] and ds.issues("squeeze").defective[0] == message
    assert len(ds.trials("slide")) == 8  # the wrench alone lasts what its rate says
    with pytest.raises(ValueError, match="no usable trial of squeeze"):
        ds.timing("squeeze")


def test_a_rate_beyond_the_documented_maximum_is_refused(tmp_path) -> None:
    def fast(spec):
        spec["modalities"]["wrench"]["rate"] = 1e7

    assert "modalities.wrench.rate: must be a positive number (fps / Hz) <= 1e+06, got 10000000.0" in _bad(tmp_path,
                                                                                                            fast)


def test_unknown_fields_inside_a_behavior_or_an_object_are_refused(tmp_path) -> None:
    """``"trails"`` in a behavior and ``"propertys"`` in an object were ignored (the docs say
    refused)."""
    def trails(spec):
        spec["behaviors"]["squeeze"]["trails"] = [1, 2]

    def propertys(spec):
        spec["objects"]["sponge_1"]["propertys"] = {"Friction": ["grippy"]}

    assert "behaviors.squeeze: unknown fields trails" in _bad(tmp_path / "b", trails)
    assert "objects.sponge_1: unknown fields propertys" in _bad(tmp_path / "o", propertys)


@pytest.mark.parametrize(("value", "message"), [
    (["squeeze", "knock"], "interactive: behavior 'knock' is not in 'behaviors'"),
    ("squeeze", "interactive: must be a list of behavior names, got 'squeeze'"),
])
def test_a_wrong_interactive_value_is_refused_naming_the_field(tmp_path, value, message) -> None:
    """A behavior not in the dataset, or a string for the list, silently dropped the "All behaviors"
    row."""
    def f(spec):
        spec["interactive"] = value

    assert message in _bad(tmp_path, f)


def test_behavior_names_that_differ_only_by_case_are_refused(tmp_path) -> None:
    """``tap`` and ``TAP`` printed as one "Tap" row."""
    def f(spec):
        spec["behaviors"]["SQUEEZE"] = copy.deepcopy(spec["behaviors"]["squeeze"])

    assert "behaviors: names 'squeeze' and 'SQUEEZE' differ only by case" in _bad(tmp_path, f)


def test_a_splits_file_outside_the_dataset_root_is_refused(tmp_path) -> None:
    (tmp_path / "s.yaml").write_text("fold_0: {train: [sponge_1], test: [brick_1]}\n"
                                     "fold_1: {train: [brick_1], test: [sponge_1]}\n")

    def outside(spec):
        spec["splits"] = {"file": str(tmp_path / "s.yaml")}

    def relative(spec):
        spec["splits"] = {"file": "../s.yaml"}

    assert "splits.file" in _bad(tmp_path / "a", outside) and "outside the dataset root" in _bad(tmp_path / "a",
                                                                                                   outside)
    assert "outside the dataset root" in _bad(tmp_path / "r", relative)


def _rewrite(root, behavior: str, obj: str, k: int, **arrays) -> None:
    f = trial_file(root, behavior, obj, k)
    with np.load(f, allow_pickle=False) as z:
        held = {m: z[m] for m in z.files}
    write_native_trial(f, {**held, **arrays})


def test_a_shape_mismatch_leaves_out_each_bad_trial_naming_every_file(tmp_path) -> None:
    """A shape mismatch stopped the whole run naming only the first bad file, while the docs say
    such trials are "defective; left out": they are left out, each named with its file and both
    shapes, in the loader, in ``data check`` (exit 1) and in ``train``."""
    from mosaic.data.loading import check_dataset

    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1, 2]))
    wide = np.zeros((60, 48, 64, 3), np.uint8)
    _rewrite(root, "squeeze", "sponge_1", 2, camera=wide)
    _rewrite(root, "squeeze", "brick_2", 1, camera=wide)
    ds = NativeDataset(root)
    assert len(ds.trials("squeeze")) == 6
    assert ds.issues("squeeze").defective == [
        "brick_2_t1 (trial_1.npz: camera of shape [60, 48, 64, 3], declared [None, 24, 32, 3] "
        "(modalities.camera.shape))",
        "sponge_1_t2 (trial_2.npz: camera of shape [60, 48, 64, 3], declared [None, 24, 32, 3] "
        "(modalities.camera.shape))"]
    report, rc = check_dataset("native", root)
    assert rc == 1 and [d[:11] for d in report["behaviors"]["squeeze"]["defective"]] == ["brick_2_t1 ", "sponge_1_t2"]
    spec = robot_spec(OBJECTS, [1, 2])
    spec["modalities"]["wrench"]["channels"] = ["fx", "fy"]  # the spec wrong: every trial named
    (root / METADATA).write_text(json.dumps(spec))
    ds = NativeDataset(root)
    assert ds.trials("slide") == [] and len(ds.issues("slide").defective) == 8
    assert all("wrench of shape [200, 6], declared [None, 2]" in d for d in ds.issues("slide").defective)
    with pytest.raises(ValueError, match="no usable trial of slide"):
        ds.timing("slide")


def test_float_frames_are_refused_naming_the_file_and_dtype_in_the_loader_and_data_check(tmp_path) -> None:
    """Float frames in [0, 1] passed ``data check`` as usable and were dropped by ``train`` without
    a name: they are a defective trial everywhere, named with the file and the dtype (from the
    ``.npy`` header, unread)."""
    from mosaic.data.loading import check_dataset

    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1, 2]))
    _rewrite(root, "squeeze", "sponge_1", 1, camera=np.random.default_rng(0).random((60, 24, 32, 3)))
    ds = NativeDataset(root)
    assert len(ds.trials("squeeze")) == 7
    assert ds.issues("squeeze").defective == [
        "sponge_1_t1 (trial_1.npz: camera has dtype float64; frames must be uint8 (0-255): scale float frames in "
        "[0, 1] by 255 and convert them)"]
    report, rc = check_dataset("native", root)
    squeeze = report["behaviors"]["squeeze"]
    assert rc == 1 and squeeze["usable_trials"] == 7 and "float64" in squeeze["defective"][0]


def _native_cfg(root, tmp_path):
    from mosaic.config import RunConfig, TrainConfig

    return RunConfig(out=str(tmp_path / "run"), dataset=DatasetConfig(layout="native", root=str(root),
                                                                      cache_dir=str(tmp_path / "c")),
                     train=TrainConfig(epochs=1), text_cache=str(tmp_path / "t"))


def test_train_runs_the_checks_of_data_check_before_any_extraction(tmp_path, monkeypatch, capsys) -> None:
    """``data check`` found in 1.5 s what ``train`` reached after 90 s of extraction: train checks
    the recordings' headers first, naming every defective trial, and a behavior without a usable one
    is an error before anything is extracted or written."""
    from mosaic import pipeline

    def extraction(*a, **k):
        raise AssertionError("extraction started")

    monkeypatch.setattr(pipeline, "load_dataset", extraction)
    root = _write(tmp_path / "d", robot_spec(OBJECTS, [1, 2]))
    _rewrite(root, "squeeze", "sponge_1", 1, camera=np.ones((60, 24, 32, 3), np.float32))
    with pytest.raises(AssertionError, match="extraction started"):
        pipeline.train_run(_native_cfg(root, tmp_path), progress=False)
    assert "squeeze: 1 trial defective, left out: sponge_1_t1 (trial_1.npz: camera has dtype float32" in \
        capsys.readouterr().err
    for o in OBJECTS:
        for k in (1, 2):
            _rewrite(root, "squeeze", o, k, camera=np.ones((60, 48, 64, 3), np.uint8))
    with pytest.raises(ValueError, match=r"no usable trial of squeeze \(brick_1_t1 \(trial_1.npz: camera of shape "
                                         r"\[60, 48, 64, 3\], declared"):
        pipeline.train_run(_native_cfg(root, tmp_path), progress=False)
    assert not (tmp_path / "run" / "config.json").exists()


def test_a_time_series_declared_at_a_tenth_of_its_rate(tmp_path, monkeypatch, capsys) -> None:
    """A wrench declared at 25 Hz (really 250) trained 10x longer inputs with no warning: with a
    camera in the trial its trials are defective (their durations disagree); alone (no modality to
    compare with) a warning in ``data check`` and in ``train``, naming the modality, its rate and
    the duration it gives."""
    from mosaic import pipeline
    from mosaic.data.loading import check_dataset

    spec = robot_spec(OBJECTS, [1, 2], hz=25)
    root = _write(tmp_path / "d", spec, hz=250)
    ds = NativeDataset(root)
    assert ds.trials("squeeze") == [] and ds.issues("squeeze").defective[0] == (
        "brick_1_t1 (trial_1.npz: wrench lasts 20 s but camera 2 s at their declared rates (is a rate wrong?))")
    note = ("slide: wrench's declared rate (25 Hz) is confirmed by no other modality (no usable trial records wrench "
            "with another timed modality); at it, its trials last 20 s on average (check modalities.wrench.rate)")
    assert ds.notes("slide") == [note] and ds.notes("squeeze") == []
    report, _ = check_dataset("native", root)
    assert report["behaviors"]["slide"]["notes"] == [note]

    def extraction(*a, **k):
        raise AssertionError("extraction started")

    monkeypatch.setattr(pipeline, "load_dataset", extraction)
    cfg = dataclasses.replace(_native_cfg(root, tmp_path), behaviors=["slide"])
    with pytest.raises(AssertionError, match="extraction started"):
        pipeline.train_run(cfg, progress=False)
    assert f"warning: {note}" in capsys.readouterr().err
    good = _write(tmp_path / "g", robot_spec(OBJECTS, [1, 2]))  # the camera confirms the wrench's rate
    assert NativeDataset(good).notes("slide") == []
