"""A robot that is not CY101, end to end: its own behaviors, a 6-channel 100 Hz time series, 30 fps
frames, 4 categories x 3 objects, a property type CY101 lacks (Friction); trained with both fusions,
evaluated."""

from __future__ import annotations

import json

import pytest
from fakes import FAKE_ENCODERS

from mosaic.config import DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.pipeline import train_run
from mosaic.registry import FROZEN_ENCODERS
from mosaic.rundir import RunDir
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch


@pytest.fixture(scope="module")
def fake_encoders_module():
    for name, cls in FAKE_ENCODERS.items():
        FROZEN_ENCODERS.register(name, cls)
    yield
    for name in FAKE_ENCODERS:
        FROZEN_ENCODERS.unregister(name)


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory, fake_encoders_module):
    tmp = tmp_path_factory.mktemp("robot")
    data = write_robot_dataset(tmp / "data", vision_encoder="raw-fake-vision")
    train = TrainConfig(epochs=25, batch_size=32, n_descriptions=5, seed=0,
                        model=ModelConfig(dim=32, hidden=64, fusion_options={"heads": 2},
                                          encoder_options={"wrench": {"width": 8}}))
    cfg = RunConfig(out=str(tmp / "run"), dataset=DatasetConfig(layout="native", root=str(data),
                                                                cache_dir=str(tmp / "frozen")),
                    train=train, probes=["linear"], text_cache=str(tmp / "text"), command_seeds=1,
                    commands_per_fold=10)
    train_run(cfg, progress=False)
    return cfg


def test_run_carries_the_datasets_catalog_behaviors_and_folds(robot_run) -> None:
    run = RunDir(robot_run.out)
    saved = json.loads(run.config_path.read_text())["config"]
    assert saved["behaviors"] == ["squeeze", "slide"] and saved["folds"] == [0, 1, 2]
    catalog = run.catalog()
    assert catalog.name == "synthetic-robot" and "Friction" in catalog.property_types
    assert len(catalog.splits) == 3 and all(len(te) == 4 for _, te in catalog.splits)
    assert sorted(run.trained_units("mosaic")) == [0, 1, 2]
    assert set(run.methods()) == {"mosaic", "mosaic-w/o-sa"}


def test_category_and_fetch_beat_chance_on_the_robot(robot_run) -> None:
    category = {(r["method"], r["behavior"]): r["mean"] for r in evaluate_category(robot_run.out)}
    fetch = {(r["method"], r["condition"], r["level"]): r for r in evaluate_fetch(robot_run.out)
             if r["wording"] == "original"}
    print("category", category)
    print("fetch", {k: v["target"] for k, v in fetch.items()})
    for method in ("mosaic", "mosaic-w/o-sa"):
        assert category[(method, "all")] > 50.0  # chance: 25 %
        assert fetch[(method, "interactive", "L1")]["target"] > 60.0  # chance: 50 %
    assert any(k[2] == "L5/Friction" for k in fetch)  # commands over the dataset's own property type


_RELOAD = """
import sys, numpy as np
sys.path.insert(0, {tests!r})
from fakes import FAKE_ENCODERS
from mosaic.registry import FROZEN_ENCODERS
for n, c in FAKE_ENCODERS.items():
    FROZEN_ENCODERS.register(n, c)
import mosaic
model = mosaic.load_model({bundle!r})
emb = model.embed({data!r}, cache_dir={cache!r})
np.savez({out!r}, **{{b + "/" + k: getattr(e, k) for b, e in emb.items() for k in ("objects", "trials", "vectors")}})
ranking = mosaic.fetch("bring an object that is heavy", emb, model, text_cache={text!r})
print("TOP", ranking[0]["object"], sorted(ranking[0]["behaviors"]))
"""


def test_export_reload_in_a_fresh_process_gives_the_same_representations(robot_run, tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    import numpy as np

    from mosaic.artifacts import export_model

    bundle = export_model(robot_run.out, tmp_path / "bundle", method="mosaic", fold=0)
    cfg = json.loads((bundle / "squeeze" / "config.json").read_text())
    assert cfg["input_shapes"]["wrench"] == [99, 6] and cfg["frozen_encoders"]["camera"]["id"] == "raw-fake-vision"
    assert "Friction" in (bundle / "squeeze" / "README.md").read_text()
    out = tmp_path / "reps.npz"
    code = _RELOAD.format(tests=str(Path(__file__).parents[1]), bundle=str(bundle), data=robot_run.dataset.root,
                          cache=str(tmp_path / "cache2"), out=str(out), text=robot_run.text_cache)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "TOP" in done.stdout and "['slide', 'squeeze']" in done.stdout
    run = RunDir(robot_run.out)
    with np.load(out) as z:
        for b in ("squeeze", "slide"):
            objects, trials, reps = run.load_unit("mosaic", 0, b)
            assert z[f"{b}/objects"].tolist() == objects.tolist() and z[f"{b}/trials"].tolist() == trials.tolist()
            np.testing.assert_allclose(z[f"{b}/vectors"], reps, atol=1e-6)


def test_a_version_mismatch_on_load_is_a_clear_error(robot_run, tmp_path) -> None:
    from mosaic.artifacts import ModelFormatError, export_model, load_model

    bundle = export_model(robot_run.out, tmp_path / "b", method="mosaic-w/o-sa", fold=1)
    cfg = json.loads((bundle / "slide" / "config.json").read_text())
    (bundle / "slide" / "config.json").write_text(json.dumps({**cfg, "version": 99}))
    with pytest.raises(ModelFormatError, match="version 99"):
        load_model(bundle)


def test_cli_export_and_fetch_new_trials_with_the_model(robot_run, tmp_path, capsys) -> None:
    from mosaic.cli import main

    bundle = tmp_path / "cli-bundle"
    assert main(["export", robot_run.out, "--out", str(bundle), "--method", "mosaic", "--fold", "0"]) == 0
    assert (bundle / "squeeze" / "model.safetensors").exists() and (bundle / "slide" / "README.md").exists()
    capsys.readouterr()
    assert main(["fetch", "bring an object that is heavy", "--model", str(bundle), "--trials",
                 robot_run.dataset.root, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["method"] == "mosaic" and len(res["ranking"]) == 12  # every object of the recordings, ranked
    assert all(set(r["behaviors"]) == {"squeeze", "slide"} for r in res["ranking"])
    totals = [r["total"] for r in res["ranking"]]
    assert totals == sorted(totals, reverse=True)
    assert res["centred"]  # as the run's fetch evaluation scored
    assert main(["fetch", "bring an object that is heavy", "--model", str(bundle), "--trials",
                 robot_run.dataset.root, "--json", "--no-centre"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert not plain["centred"] and plain["ranking"] != res["ranking"]


def test_all_objects_trains_on_every_object_for_deployment(robot_run, tmp_path) -> None:
    import numpy as np

    from mosaic.artifacts import export_model
    from mosaic.cli import main

    run = tmp_path / "deploy"
    assert main(["train", "--config", str(RunDir(robot_run.out).config_path), "--out", str(run), "--all-objects",
                 "--fusion", "concat", "--epochs", "2"]) == 0
    bundle = export_model(run, tmp_path / "deployed", method="mosaic-w/o-sa")
    cfg = json.loads((bundle / "squeeze" / "config.json").read_text())
    assert len(cfg["training_objects"]) == 12  # no test fold held out
    # its fetch centring is the mean training target over every object, not fold 0's training
    # objects'
    centring = json.loads((bundle / "bundle.json").read_text())["centring"]
    _, fold0 = _run_centring(robot_run, 0, ["squeeze"])
    every = _run_targets(robot_run, ["squeeze"]).reps["squeeze"].mean(0)
    np.testing.assert_allclose(centring["target_means"]["squeeze"], every, atol=1e-6)
    assert not np.allclose(every, fold0["squeeze"], atol=1e-3)


def _run_targets(cfg: RunConfig, behaviors: list[str]):
    """The run's training targets (``TargetSide``), computed from the run itself."""
    from mosaic.rundir import eval_text_cache, load_run_config
    from mosaic.tasks.fetch import TargetSide, trained_objects
    from mosaic.text.encoders import load_text_encoder

    run, rcfg = RunDir(cfg.out), load_run_config(cfg.out)
    return TargetSide(rcfg, load_text_encoder(rcfg.train.text_encoder, eval_text_cache(rcfg)), trained_objects(run),
                      behaviors, run.catalog())


def _run_centring(cfg: RunConfig, fold: int, behaviors: list[str]):
    """The means ``evaluate_fetch`` centres fold ``fold`` with."""
    side = _run_targets(cfg, behaviors)
    return side.command_mean, {b: side.train_mean(fold, b) for b in behaviors}


def test_an_exported_model_fetches_centred_as_the_run_was_evaluated(robot_run, tmp_path) -> None:
    import numpy as np

    from mosaic.artifacts import export_model, fetch, load_model
    from mosaic.tasks.fetch import centre
    from mosaic.text.encoders import load_text_encoder

    assert robot_run.fetch_centre  # the default design scores fetch centred
    bundle = export_model(robot_run.out, tmp_path / "b", method="mosaic", fold=1)
    model = load_model(bundle)
    command_mean, target_means = _run_centring(robot_run, 1, ["slide", "squeeze"])
    np.testing.assert_array_equal(model.centring.command_mean, command_mean)
    for b in ("slide", "squeeze"):
        np.testing.assert_array_equal(model.centring.target_means[b], target_means[b])
    run = RunDir(robot_run.out)
    candidates: dict = {}
    for b in ("squeeze", "slide"):
        objects, _, reps = run.load_unit("mosaic", 1, b)
        for o in sorted(set(objects.tolist()))[:5]:
            candidates.setdefault(o, {})[b] = reps[objects == o]
    command = "bring an object that is heavy"
    q = load_text_encoder(robot_run.train.text_encoder, robot_run.text_cache).encode([command])[0]
    centred, plain = (fetch(command, candidates, model, text_cache=robot_run.text_cache, centre=c)
                      for c in (None, False))
    for ranking, cq, mean_of in ((centred, centre(q, command_mean), lambda b: target_means[b]),
                                 (plain, q, lambda b: None)):
        for r in ranking:
            for b, score in r["behaviors"].items():
                want = float((centre(candidates[r["object"]][b], mean_of(b)) @ cq).mean())
                assert score == pytest.approx(want, abs=2e-6)
    assert [r["behaviors"] for r in centred] != [r["behaviors"] for r in plain]
    # the model card says how the bundle fetches and how each fetch figure of the run was scored
    assert "Fetch with this bundle is scored centred" in (bundle / "slide" / "README.md").read_text()
    from mosaic.artifacts.export import _model_card

    row = {"task": "fetch", "level": "L1", "condition": "interactive", "wording": "original", "target": 90.0}
    card = _model_card(json.loads((bundle / "slide" / "config.json").read_text()), model.catalog,
                       [{**row, "centred": True}, {**row, "level": "L2", "centred": False},
                        {"task": "category", "behavior": "slide", "probe": "mlp", "mean": 80.0, "features": "fused"},
                        {"task": "category", "behavior": "all", "probe": "linear", "mean": 85.0,
                         "features": "unified"}])
    assert "fetch L1, interactive: target 90.0% (centred)" in card
    assert "fetch L2, interactive: target 90.0% (uncentred)" in card
    # and what each category figure's probe read
    assert "category, slide, mlp probe on the fused vectors: 80.0%" in card
    assert "category, all, linear probe on the unified representations: 85.0%" in card


def test_a_bundle_without_centring_fetches_uncentred_and_says_so(robot_run, tmp_path) -> None:
    import numpy as np

    from mosaic.artifacts import ModelFormatError, export_model, fetch, load_model

    bundle = export_model(robot_run.out, tmp_path / "b", method="mosaic", fold=0)
    doc = json.loads((bundle / "bundle.json").read_text())
    (bundle / "bundle.json").write_text(json.dumps({k: v for k, v in doc.items() if k != "centring"}))
    model = load_model(bundle)
    assert model.centring is None
    reps = {"obj": {"slide": np.eye(1, 384, 0, dtype=np.float32)}}
    assert fetch("bring an object that is heavy", reps, model, text_cache=robot_run.text_cache)[0]["object"] == "obj"
    with pytest.raises(ValueError, match="carries no fetch centring"):
        fetch("bring an object that is heavy", reps, model, text_cache=robot_run.text_cache, centre=True)
    short = {**doc, "centring": {**doc["centring"], "command_mean": doc["centring"]["command_mean"][:10]}}
    (bundle / "bundle.json").write_text(json.dumps(short))
    with pytest.raises(ModelFormatError, match="command_mean are not 384-d"):
        load_model(bundle)
    missing = {**doc, "centring": {**doc["centring"], "target_means": {}}}
    (bundle / "bundle.json").write_text(json.dumps(missing))
    with pytest.raises(ModelFormatError, match="no mean for"):
        load_model(bundle)


def test_a_damaged_model_folder_is_a_clear_error_naming_the_file(robot_run, tmp_path) -> None:
    import torch
    from safetensors.torch import load_file, save_file

    from mosaic.artifacts import ModelFormatError, export_model, load_model

    bundle = export_model(robot_run.out, tmp_path / "b", method="mosaic", fold=0)
    weights, config, top = (bundle / "slide" / "model.safetensors", bundle / "slide" / "config.json",
                            bundle / "bundle.json")
    good = {f: f.read_bytes() for f in (weights, config, top)}
    cfg = json.loads(good[config])
    unreadable = r"cannot read weights file .*slide/model\.safetensors .*export the model again"
    state = load_file(str(weights))
    name = next(iter(state))
    save_file({**state, name: torch.zeros(3, 3)}, str(tmp_path / "misfit.safetensors"))  # one tensor reshaped
    damage = [
        (weights, (tmp_path / "misfit.safetensors").read_bytes(), r"slide/model\.safetensors does not fit .*config"),
        (weights, good[weights][: len(good[weights]) // 2], unreadable),
        (weights, b"not a checkpoint", unreadable),
        (weights, None, r"slide/model\.safetensors \(the weights\) is missing; export the model again"),
        (config, good[config][:40], r"slide/config\.json is not valid JSON"),
        (config, b"[1, 2]", r"slide/config\.json: not a mosaic model config \(format 'list'\)"),
        (config, json.dumps({k: v for k, v in cfg.items() if k != "modalities"}).encode(),
         r"slide/config\.json: incomplete model config \(KeyError: 'modalities'\)"),
        (top, json.dumps({k: v for k, v in json.loads(good[top]).items() if k != "catalog"}).encode(),
         r"bundle\.json: incomplete bundle \(KeyError: 'catalog'\)"),
    ]
    for path, content, message in damage:
        if content is None:
            path.unlink()
        else:
            path.write_bytes(content)
        with pytest.raises(ModelFormatError, match=message):
            load_model(bundle)
        path.write_bytes(good[path])
    assert load_model(bundle).behaviors == ["squeeze", "slide"]  # restored, it loads
    # a damaged checkpoint in the run is caught when exporting, with how to retrain it
    unit = RunDir(robot_run.out).unit("mosaic", 0, "slide").with_suffix(".safetensors")
    saved = unit.read_bytes()
    try:
        unit.write_bytes(saved[:100])
        retrain = r"weights file .*slide\.safetensors .*delete .*slide\.npz and run mosaic train"
        with pytest.raises(ModelFormatError, match=retrain):
            export_model(robot_run.out, tmp_path / "c", method="mosaic", fold=0)
    finally:
        unit.write_bytes(saved)


# --- model folders: written whole or not at all, never mixed
# ---------------------------------------------------
def _tree(folder) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _leftovers(out) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.export-")
                  and not p.name.endswith("-lock"))


@pytest.mark.parametrize("fail_at", ["README.md of the second unit", "the rename into place"])
def test_a_re_export_that_fails_midway_leaves_the_previous_export_as_it_was(robot_run, tmp_path, monkeypatch,
                                                                            fail_at) -> None:
    import errno
    import os

    import mosaic.artifacts.export as artifacts

    out = export_model_(robot_run, tmp_path / "b", fold=0)
    before = _tree(out)
    calls = {"n": 0}

    def full(real, at: int):  # the disk is full at the at-th call
        def f(*a, **k):
            calls["n"] += 1
            if calls["n"] == at:
                raise OSError(errno.ENOSPC, "No space left on device")
            return real(*a, **k)
        return f

    if fail_at.startswith("README"):
        monkeypatch.setattr(artifacts, "write_text", full(artifacts.write_text, 2))
    else:  # the old export moved aside, then the new one cannot come in
        monkeypatch.setattr(artifacts.os, "rename", full(os.rename, 2))
    with pytest.raises(OSError, match="No space left"):
        export_model_(robot_run, out, fold=1)
    monkeypatch.undo()
    assert _tree(out) == before and _leftovers(out) == []
    from mosaic.artifacts import load_model

    model = load_model(out)
    assert model.doc["fold"] == 0 and all(u.config["fold"] == 0 for u in model.units.values())


def export_model_(robot_run, out, fold: int):
    from mosaic.artifacts import export_model

    return export_model(robot_run.out, out, method="mosaic", fold=fold)


def test_an_export_killed_between_its_renames_is_put_back_by_the_next(robot_run, tmp_path) -> None:
    import os

    from mosaic.artifacts import load_model
    from mosaic.artifacts.export import _aside

    out = export_model_(robot_run, tmp_path / "b", fold=0)
    os.rename(out, _aside(out, "old"))  # what SIGKILL between the two renames leaves
    (tmp_path / ".b.export-new").mkdir()
    export_model_(robot_run, out, fold=1)
    assert load_model(out).doc["fold"] == 1 and _leftovers(out) == []


def test_a_model_folder_mixing_two_exports_is_refused_naming_the_file(robot_run, tmp_path) -> None:
    import shutil

    from mosaic.artifacts import ModelFormatError, load_model

    a, b = export_model_(robot_run, tmp_path / "a", fold=0), export_model_(robot_run, tmp_path / "b", fold=1)
    good = _tree(a)
    doc = json.loads((a / "bundle.json").read_text())
    assert doc["units"]["slide"]["fold"] == 0 and set(doc["units"]["slide"]["sha256"]) == {"config.json",
                                                                                          "model.safetensors"}
    shutil.copy(b / "slide" / "model.safetensors", a / "slide" / "model.safetensors")  # fold 1's weights
    with pytest.raises(ModelFormatError, match=r"a/slide/model\.safetensors is not the file exported with .*a/"
                                               r"bundle\.json \(its sha256 differs"):
        load_model(a)
    shutil.copy(b / "slide" / "config.json", a / "slide" / "config.json")  # the whole unit of fold 1
    with pytest.raises(ModelFormatError, match=r"a/slide/config\.json is a unit of fold 1, .*a/bundle\.json of 0"):
        load_model(a)
    (a / "bundle.json").write_text(json.dumps({k: v for k, v in doc.items() if k != "units"}))  # an older bundle
    with pytest.raises(ModelFormatError, match=r"a/slide/config\.json is a unit of fold 1"):
        load_model(a)
    for f, content in good.items():
        (a / f).write_bytes(content)
    assert load_model(a).behaviors == ["squeeze", "slide"]  # restored, it loads
    (a / "bundle.json").write_text(json.dumps({**doc, "units": {**doc["units"], "slide": {"fold": 1}}}))
    with pytest.raises(ModelFormatError, match=r"bundle\.json: units\.slide records fold 1, the bundle is of fold 0"):
        load_model(a)


def test_a_second_export_to_the_same_folder_meanwhile_is_refused(robot_run, tmp_path) -> None:
    import threading

    from filelock import FileLock

    from mosaic.artifacts import load_model
    from mosaic.artifacts.export import _aside

    out = tmp_path / "b"
    with FileLock(str(_aside(out, "lock"))):  # another export holds the folder
        with pytest.raises(ValueError, match=r"another export to .*b is under way"):
            export_model_(robot_run, out, fold=0)
    assert not out.exists()
    results: list = []

    def export(fold: int) -> None:
        try:
            results.append(export_model_(robot_run, out, fold=fold))
        except ValueError as e:
            results.append(e)

    threads = [threading.Thread(target=export, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(r == out or "under way" in str(r) for r in results) and out in results
    model = load_model(out)  # whichever came last, whole
    assert {u.config["fold"] for u in model.units.values()} == {model.doc["fold"]} and _leftovers(out) == []


def test_an_export_never_replaces_a_folder_that_is_not_a_model(robot_run, tmp_path) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(ValueError, match=r"mine is a folder that holds no model"):
        export_model_(robot_run, tmp_path / "mine", fold=0)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_a_bundle_whose_behavior_is_a_path_is_refused(robot_run, tmp_path) -> None:
    from mosaic.artifacts import load_model

    out = export_model_(robot_run, tmp_path / "b", fold=0)
    doc = json.loads((out / "bundle.json").read_text())
    for bad in ("../../other/squeeze", str(tmp_path / "b" / "squeeze")):
        (out / "bundle.json").write_text(json.dumps({**doc, "behaviors": [bad]}))
        with pytest.raises(ValueError, match=r"b/bundle\.json: behaviors: unsafe behavior name"):
            load_model(out)


def test_model_embed_names_the_float_frames_it_leaves_out(robot_run, tmp_path) -> None:
    """Float frames in [0, 1] were dropped by ``Model.embed`` without a word: the trial is left out
    (as ``train`` and ``data check`` leave it out) with a warning naming the file and the dtype."""
    import shutil

    import numpy as np

    from mosaic.artifacts import export_model, load_model
    from mosaic.data.layouts.native import trial_file
    from mosaic.data.writers import write_native_trial

    data = tmp_path / "data"
    shutil.copytree(robot_run.dataset.root, data)
    f = trial_file(data, "squeeze", "sponge_1", 1)
    with np.load(f, allow_pickle=False) as z:
        held = {m: z[m] for m in z.files}
    write_native_trial(f, {**held, "camera": held["camera"].astype(np.float32) / 255})
    model = load_model(export_model(robot_run.out, tmp_path / "bundle", method="mosaic", fold=0))
    with pytest.warns(UserWarning, match=r"squeeze: 1 trials left out \(defective\): sponge_1_t1 \(trial_1.npz: "
                                         r"camera has dtype float32; frames must be uint8"):
        emb = model.embed(data, cache_dir=tmp_path / "cache")
    assert ("sponge_1", 1) not in set(zip(emb["squeeze"].objects.tolist(), emb["squeeze"].trials.tolist(), strict=True))
    assert ("sponge_1", 1) in set(zip(emb["slide"].objects.tolist(), emb["slide"].trials.tolist(), strict=True))


@pytest.mark.parametrize(("field", "value", "message"), [
    ("dim", "abc", r"bundle\.json: text_encoder\.dim must be an integer > 0, got 'abc'"),
    ("behaviors", "squeeze", r"bundle\.json: behaviors must be a non-empty list of names, got 'squeeze'"),
])
def test_a_bundle_field_of_the_wrong_type_names_the_file(robot_run, tmp_path, field, value, message) -> None:
    """``text_encoder.dim: "abc"`` named no file; a string ``behaviors`` was taken letter by
    letter."""
    from mosaic.artifacts import ModelFormatError, export_model, load_model

    bundle = export_model(robot_run.out, tmp_path / "b", method="mosaic", fold=0)
    doc = json.loads((bundle / "bundle.json").read_text())
    if field == "dim":
        doc["text_encoder"]["dim"] = value
    else:
        doc[field] = value
    (bundle / "bundle.json").write_text(json.dumps(doc))
    with pytest.raises(ModelFormatError, match=message):
        load_model(bundle)


def test_fetch_with_no_candidates_is_refused(robot_run, tmp_path) -> None:
    """An empty candidate list printed "0 candidates" and exited 0."""
    import numpy as np

    import mosaic
    from mosaic.artifacts import Embedded, export_model, load_model

    model = load_model(export_model(robot_run.out, tmp_path / "b", method="mosaic", fold=0))
    empty = {"squeeze": Embedded(np.array([], str), np.array([], np.int64), np.zeros((0, 32), np.float32),
                                 "unified")}
    for candidates in ({}, empty):
        with pytest.raises(ValueError, match="no candidates to rank"):
            mosaic.fetch("bring an object that is heavy", candidates, model, text_cache=robot_run.text_cache)


@pytest.mark.parametrize(("file", "field", "value", "message"), [
    ("bundle.json", ("centring", "command_mean"), "nan", r"centring\.command_mean holds non-finite values"),
    ("squeeze/config.json", ("standardisation", "wrench", "mean"), "nan", r"standardisation\.wrench\.mean holds "
                                                                          r"non-finite"),
    ("squeeze/config.json", ("standardisation", "wrench", "std"), [1.0], r"standardisation\.wrench\.std has 1 "
                                                                         r"values, input_shapes\.wrench makes 6"),
    ("bundle.json", ("text_encoder", "options"), {"path": "OTHER"}, r"bundle\.json: text_encoder minilm \(384-d, "
                                                                    r"options .*\) is not the one .*squeeze/config"),
])
def test_fetch_with_an_exported_folder_changed_in_one_field_is_refused(robot_run, tmp_path, capsys, file, field,
                                                                       value, message) -> None:
    """A real export with NaN centring or statistics printed an all-``+nan`` ranking with exit 0; a
    statistics vector of length 1 and a bundle text encoder pointing at another model changed the
    ranking with exit 0. The units' checksums are dropped from the bundle (as an older mosaic wrote
    it) so that only the field differs."""
    import re

    from mosaic.cli import main

    out = export_model_(robot_run, tmp_path / "b", fold=0)
    bundle = json.loads((out / "bundle.json").read_text())
    (out / "bundle.json").write_text(json.dumps({k: v for k, v in bundle.items() if k != "units"}))
    doc = json.loads((out / file).read_text())
    node = doc
    for k in field[:-1]:
        node = node[k]
    old = node[field[-1]]
    node[field[-1]] = ([float("nan")] * len(old) if value == "nan" else
                       {"path": str(tmp_path / "another-model")} if value == {"path": "OTHER"} else value)
    (out / file).write_text(json.dumps(doc))
    capsys.readouterr()
    rc = main(["fetch", "bring an object that is heavy", "--model", str(out), "--trials", robot_run.dataset.root])
    captured = capsys.readouterr()
    assert rc == 2 and "nan" not in captured.out, captured.out
    assert captured.err.startswith("mosaic: error:") and captured.err.count("\n") == 1 and str(out / file) in \
        captured.err and re.search(message, captured.err), captured.err
