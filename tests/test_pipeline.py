"""End to end on a slice of the real CY101 data: train, both evaluations, the run directory, resume,
CLI."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from mosaic import __version__
from mosaic.catalog import INTERACTIVE_BEHAVIORS, Fold, get_fold, load_catalog
from mosaic.cli import main
from mosaic.config import DatasetConfig, ModelConfig, ProbeConfig, RunConfig, TrainConfig
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.loading import load_dataset
from mosaic.data.transforms import standardize_modalities
from mosaic.models.mosaic import MosaicModel
from mosaic.pipeline import train_run
from mosaic.rundir import RunDir, cpu_model, load_run_config
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch
from mosaic.tasks.ranking import rank_objects
from mosaic.text.commands import generate_command_set, load_commands, save_commands
from mosaic.training.trainer import embed

BEHAVIORS = ["look", "tap", "push"]
FOLDS = [0, 1]
# the paper's texts and loss: with 2 descriptions each target names the category (a factored recipe
# needs more)
TRAIN = TrainConfig(model=ModelConfig(dim=32, fusion_options={"heads": 2}, hidden=64), epochs=10, n_descriptions=2,
                    threads=1, descriptions_recipe="paper", loss="infonce")
CY101 = load_catalog()


@pytest.fixture(scope="module")
def text_cache(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("text-cache"))


@pytest.fixture(scope="module")
def cfg(tmp_path_factory, real_data: Path, text_cache: str) -> RunConfig:
    return RunConfig(out=str(tmp_path_factory.mktemp("run") / "run"),
                     dataset=DatasetConfig(root=str(real_data)), fusions=["attention"],
                     folds=FOLDS, behaviors=BEHAVIORS, train=TRAIN, probe=ProbeConfig(epochs=20), probes=["mlp"],
                     commands_per_fold=4, text_cache=text_cache)


@pytest.fixture(scope="module")
def run(cfg: RunConfig) -> RunDir:
    return train_run(cfg, progress=False)


@pytest.fixture(scope="module")
def category(run: RunDir) -> list[dict]:
    return evaluate_category(run.root)


@pytest.fixture(scope="module")
def fetch(run: RunDir) -> list[dict]:
    return evaluate_fetch(run.root)


@pytest.fixture(scope="module")
def l1_file(tmp_path_factory) -> Path:
    """20 L1 commands for each trained fold, in the original MOSAIC format."""
    path = tmp_path_factory.mktemp("commands") / "L1.yaml"
    save_commands(path, generate_command_set(1, seed=0, n=20, folds=FOLDS, catalog=CY101))
    return path


@pytest.fixture(scope="module")
def mini(tmp_path_factory, real_data: Path, text_cache: str) -> RunConfig:
    """A second, tiny run (concat fusion, one fold, look only) that tests may modify."""
    cfg = RunConfig(out=str(tmp_path_factory.mktemp("mini") / "run"),
                    dataset=DatasetConfig(root=str(real_data)), fusions=["concat"],
                    folds=[0], behaviors=["look"], train=dataclasses.replace(TRAIN, epochs=2),
                    probe=ProbeConfig(epochs=5), probes=["mlp"], commands_per_fold=2, text_cache=text_cache)
    train_run(cfg, progress=False)
    return cfg


def _row(rows: list[dict], **match) -> dict:
    found = [r for r in rows if all(r[k] == v for k, v in match.items())]
    assert len(found) == 1, (match, rows)
    return found[0]


# --- the learned model
# ------------------------------------------------------------------------------------


def test_category_recognition_beats_chance(category: list[dict]) -> None:
    # 20 categories: chance is 5 %
    assert {(r["method"], r["behavior"], r["probe"]) for r in category} == {
        ("mosaic", b, "mlp") for b in [*BEHAVIORS, "all"]}
    assert _row(category, behavior="tap")["mean"] > 45
    assert _row(category, behavior="push")["mean"] > 45
    assert _row(category, behavior="look")["mean"] > 25
    assert _row(category, behavior="all")["mean"] > 60  # tap + push combined
    for r in category:
        assert len(r["folds"]) == 2
        assert r["mean"] == pytest.approx(np.mean(r["folds"]), abs=0.01)
        assert r["std"] == pytest.approx(np.std(r["folds"]), abs=0.01)


def test_fetch_beats_chance(run: RunDir, l1_file: Path) -> None:
    # L1, one distractor: chance is 50 %
    every = evaluate_fetch(run.root, l1_file)
    assert RunDir(run.root).read_rows("fetch_L1") == every
    assert {(r["condition"], r["level"], r["wording"]) for r in every} == {
        (c, "L1.yaml", w) for c in ("look", "interactive", "all") for w in ("original", "paraphrase")}
    rows = [r for r in every if r["wording"] == "original"]
    inter = _row(rows, condition="interactive")
    assert inter["target"] > 75
    assert _row(rows, condition="look")["target"] > 60
    for r in rows:
        assert len(r["folds"]) == 2 and len(r["distractors"]) == 1
        assert r["target"] + r["distractors"][0] <= 100.0 + 1e-9  # ties count as neither
        assert len(r["samples"]) == 2 * 3  # folds x command seeds (a file: the seeds draw the trials)


def test_fetch_ceiling_command_seeds_and_wordings(run: RunDir, fetch: list[dict]) -> None:
    rows = evaluate_fetch(run.root, condition="interactive", ceiling=True, command_seeds=2)
    assert {(r["method"], r["wording"]) for r in rows} == {
        (m, w) for m in ("mosaic", "text-reference") for w in ("original", "paraphrase")}
    for r in rows:
        assert len(r["folds"]) == 2 and len(r["samples"]) == 4
        assert r["target"] == pytest.approx(np.mean(r["samples"]), abs=0.01)
    assert (run.root / "commands" / "seed_1" / "L1.yaml").exists()  # the second command set, kept beside the first
    ceil = _row(rows, method="text-reference", wording="original", level="L1")
    assert ceil["target"] > 75  # perfect perception: L1 names the category, which every target carries
    plain = evaluate_fetch(run.root, condition="interactive", centre_scores=False, command_seeds=1)
    assert {r["method"] for r in plain} == {"mosaic"} and all(len(r["samples"]) == 2 for r in plain)
    assert all(r["centred"] for r in rows) and not any(r["centred"] for r in plain)  # each row says how it was scored
    run.write_rows("fetch", fetch)  # the default evaluation's rows back, for the tests that read them


# --- the run directory
# ------------------------------------------------------------------------------------


def test_cpu_model_read_from_cpuinfo_else_platform(monkeypatch) -> None:
    import platform

    from mosaic import rundir

    def cpuinfo(*_a, **_k):
        return io.StringIO("processor\t: 0\nmodel name\t: Example CPU 9000\nflags\t: fpu\n")

    monkeypatch.setattr(rundir, "open", cpuinfo, raising=False)
    assert rundir.cpu_model() == "Example CPU 9000"

    def missing(*_a, **_k):
        raise FileNotFoundError("/proc/cpuinfo")

    monkeypatch.setattr(rundir, "open", missing, raising=False)
    assert rundir.cpu_model() == (platform.processor() or platform.machine() or "unknown")


def test_run_directory_contents(run: RunDir, cfg: RunConfig, category: list[dict], fetch: list[dict]) -> None:
    saved = json.loads(run.config_path.read_text())
    assert saved["versions"]["mosaic"] == __version__
    assert saved["versions"]["torch"] == torch.__version__
    assert {"python", "numpy", "scikit-learn", "platform"} <= set(saved["versions"])
    assert saved["versions"]["cpus"] == str(os.cpu_count()) and saved["versions"]["cpu"] == cpu_model() != ""
    # recorded with the layout's default input transforms written out: a later default cannot change
    # its meaning
    assert load_run_config(run.root) == dataclasses.replace(
        cfg, dataset=dataclasses.replace(cfg.dataset, transforms={"color": "colour-marginals"}))
    assert run.methods() == ["mosaic"]
    spec = run.method_config("mosaic")
    assert spec["train"]["model"]["fusion"] == "attention" and spec["train"]["epochs"] == TRAIN.epochs
    assert run.trained_units("mosaic") == {k: sorted(BEHAVIORS) for k in FOLDS}
    for k in FOLDS:
        for b in BEHAVIORS:
            base = run.unit("mosaic", k, b)
            info = json.loads(base.with_suffix(".json").read_text())
            assert len(info["history"]) == TRAIN.epochs and info["holdout"] == []
            assert base.with_suffix(".safetensors").stat().st_size > 0
    # results as JSON and CSV
    assert run.read_rows("category") == category
    assert run.read_rows("fetch") == fetch
    cat_csv = list(csv.DictReader(io.StringIO((run.results_dir / "category.csv").read_text())))
    assert [r["behavior"] for r in cat_csv] == [r["behavior"] for r in category]
    tap = _row(category, behavior="tap")
    assert _row(cat_csv, behavior="tap")["folds"] == ";".join(map(str, tap["folds"]))
    per_fold = run.read_rows("category_folds")
    assert [r["accuracy"] for r in per_fold if r["behavior"] == "tap"] == tap["folds"]
    fetch_csv = list(csv.DictReader(io.StringIO((run.results_dir / "fetch.csv").read_text())))
    # 2 wordings x (look, interactive, all) x (L1-L4 and L5 x 10 property types)
    assert len(fetch_csv) == len(fetch) == 2 * 3 * 14
    # generated commands in the original MOSAIC format
    files = sorted(p.name for p in run.commands_dir.glob("*.yaml"))
    assert len(files) == 14 and "L1.yaml" in files and "L5_Weight.yaml" in files
    doc = yaml.safe_load((run.commands_dir / "L4.yaml").read_text())
    assert list(doc) == [f"fold_{k}" for k in range(5)]
    entry = doc["fold_0"][0]
    assert list(entry) == ["target_object_name", "target_query", "target_sound_behavior", "distractor_objects"]
    assert len(entry["distractor_objects"]) == 2
    assert set(entry["distractor_objects"][0]) == {"distractor_object", "distractor_object_query"}
    assert entry["target_object_name"] in get_fold(0, run.catalog()).test


def test_saved_model_reproduces_saved_representations(run: RunDir, cfg: RunConfig) -> None:
    from safetensors.torch import load_file

    data = load_dataset(cfg.dataset, ["tap"])["tap"]
    objects, trials, reps = run.load_unit("mosaic", 1, "tap")
    np.testing.assert_array_equal(objects, data.objects)
    np.testing.assert_array_equal(trials, data.trials)
    shapes = {m: a.shape[1:] for m, a in data.modalities.items()}
    model = MosaicModel(shapes, reps.shape[1], dataclasses.replace(TRAIN.model, fusion="attention"))
    model.load_state_dict(load_file(str(run.unit("mosaic", 1, "tap").with_suffix(".safetensors"))))
    fit = data.rows_of(get_fold(1, run.catalog()).train)
    x = standardize_modalities(data.modalities, fit)
    np.testing.assert_allclose(embed(model, x), reps, atol=1e-5)
    # the fused vectors saved beside them are the head's input: the model's fuse, one column per
    # token value
    _, _, fused = run.load_unit("mosaic", 1, "tap", "fused")
    assert fused.shape == (len(reps), len(shapes) * TRAIN.model.dim)
    with torch.no_grad():
        z = model.eval().fuse({m: torch.from_numpy(a) for m, a in x.items()})
        head = torch.nn.functional.normalize(model.head(torch.from_numpy(fused)), dim=-1).numpy()
    np.testing.assert_allclose(fused, z.numpy(), atol=1e-5)
    np.testing.assert_allclose(head, reps, atol=1e-5)


def test_resume_does_not_retrain(run: RunDir, cfg: RunConfig, monkeypatch: pytest.MonkeyPatch) -> None:
    npz = sorted(run.root.glob("methods/*/fold*/*.npz"))
    assert len(npz) == len(FOLDS) * len(BEHAVIORS)
    before = {p: p.stat().st_mtime_ns for p in npz}

    def fail(*_a, **_k):
        raise AssertionError("train_members called on a complete run")

    monkeypatch.setattr("mosaic.training.units.train_members", fail)
    train_run(cfg, progress=False)
    assert {p: p.stat().st_mtime_ns for p in npz} == before


def test_resume_trains_only_the_missing_fold(mini: RunConfig, monkeypatch: pytest.MonkeyPatch) -> None:
    import mosaic.training.units as units

    calls = []
    real = units.train_members

    def spy(members, *a, **k):
        calls.append([(m.data.behavior, m.fold.index) for m in members])
        return real(members, *a, **k)

    monkeypatch.setattr(units, "train_members", spy)
    run = RunDir(mini.out)
    look0 = run.unit("mosaic-w/o-sa", 0, "look").with_suffix(".npz")
    mtime = look0.stat().st_mtime_ns
    train_run(dataclasses.replace(mini, folds=[0, 2]), progress=False)
    assert calls == [[("look", 2)]]
    assert look0.stat().st_mtime_ns == mtime
    assert run.trained_units("mosaic-w/o-sa") == {0: ["look"], 2: ["look"]}
    assert (run.root / "methods" / "mosaic-w_o-sa" / "fold2" / "look.npz").exists()  # file-system slug


def test_a_method_saved_without_an_option_is_a_changed_setting(mini: RunConfig) -> None:
    """A method's ``train_config.json`` is compared with the settings asked for as it is: an option
    it lacks is named as changed, and nothing trains or is written (a run of this run format holds
    every option)."""
    from mosaic.io import read_json, write_json

    run = RunDir(mini.out)
    path = run.method_dir("mosaic-w/o-sa") / "train_config.json"
    text = path.read_text()
    held = read_json(path)
    del held["train"]["model"]["input_noise"]
    write_json(path, held)
    try:
        with pytest.raises(ValueError, match=r"train_config\.json was trained with other settings "
                                             r"\(train\.model\.input_noise: None in the run, 0\.0 now\)"):
            train_run(dataclasses.replace(mini, folds=[0, 3]), progress=False)
        assert not run.has_unit("mosaic-w/o-sa", 3, "look")
    finally:
        path.write_text(text)


def test_changed_training_config_into_the_same_run_raises(mini: RunConfig) -> None:
    before = RunDir(mini.out).config_path.read_text()
    changed = dataclasses.replace(mini, train=dataclasses.replace(mini.train, lr=5e-4), probes=["linear"])
    with pytest.raises(ValueError, match="was trained with other settings"):
        train_run(changed, progress=False)
    # the refused run leaves the run directory as it was
    assert RunDir(mini.out).config_path.read_text() == before
    assert load_run_config(mini.out).probes == ["mlp"]
    assert RunDir(mini.out).method_config("mosaic-w/o-sa")["train"]["lr"] == mini.train.lr


def test_corrupt_representation_file(tmp_path: Path, mini: RunConfig, capsys: pytest.CaptureFixture) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(mini.out, out)
    run = RunDir(out)
    npz = run.unit("mosaic-w/o-sa", 0, "look").with_suffix(".npz")
    good = npz.read_bytes()
    for bad in (good[: len(good) // 2], b"", b"not a numpy file at all"):
        npz.write_bytes(bad)
        with pytest.raises(ValueError, match=r"corrupt representation file .*look\.npz.*delete it"):
            run.load_unit("mosaic-w/o-sa", 0, "look")
        with pytest.raises(ValueError, match="corrupt representation file"):
            evaluate_category(out)
    assert main(["evaluate", "category", "--run", str(out), "--json"]) == 2
    captured = capsys.readouterr()
    assert "corrupt representation file" in captured.err and captured.out == ""


def test_damaged_json_files_of_a_run_name_themselves(tmp_path: Path, mini: RunConfig,
                                                     capsys: pytest.CaptureFixture) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(mini.out, out)
    run = RunDir(out)
    spec = run.method_dir("mosaic-w/o-sa") / "train_config.json"
    spec.write_text('{"method": "mosaic-w/o')
    with pytest.raises(ValueError, match=r"corrupt .*train_config\.json: Unterminated string.*delete it"):
        train_run(dataclasses.replace(mini, out=str(out)), progress=False)
    run.catalog_path.write_text("")
    with pytest.raises(ValueError, match=r"corrupt .*catalog\.json: Expecting value"):
        run.catalog()
    assert main(["evaluate", "category", "--run", str(out), "--json"]) == 2  # the CLI: one line, no traceback
    err = capsys.readouterr().err
    assert "catalog.json" in err and "Traceback" not in err


def test_evaluate_fetch_command_folder(run: RunDir, l1_file: Path, tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "easy.yaml").write_bytes(l1_file.read_bytes())
    two = {k: cmds[:3] for k, cmds in load_commands(run.commands_dir / "L2.yaml", run.catalog()).items()}
    save_commands(tmp_path / "L2.yaml", two)
    rows = [r for r in evaluate_fetch(run.root, tmp_path, condition="interactive") if r["wording"] == "original"]
    assert [(r["condition"], r["level"]) for r in rows] == [("interactive", "L2.yaml"),
                                                               ("interactive", "sub/easy.yaml")]
    # the same commands give the same rates whichever way they are given
    single = evaluate_fetch(run.root, l1_file, condition="interactive")
    assert {k: v for k, v in rows[1].items() if k != "level"} == {k: v for k, v in single[0].items()
                                                                     if k != "level"}
    with pytest.raises(FileNotFoundError, match="command file .*missing.yaml does not exist"):
        evaluate_fetch(run.root, tmp_path / "missing.yaml")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no command files"):
        evaluate_fetch(run.root, tmp_path / "empty")
    with pytest.raises(ValueError, match="unknown condition 'smell'"):
        evaluate_fetch(run.root, l1_file, condition="smell")


# --- the command line, in process
# -------------------------------------------------------------------------


def test_cli_evaluate_category_json(run: RunDir, category: list[dict], capsys: pytest.CaptureFixture) -> None:
    capsys.readouterr()
    assert main(["evaluate", "category", "--run", str(run.root), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)  # exactly one JSON document
    assert isinstance(rows, list) and rows == category  # the same seeds: the same numbers
    for r in rows:
        extra = ["combine", "combine_power", "combines"] if r["behavior"] == "all" else []  # how "all" was weighed
        assert list(r) == ["method", "behavior", "probe", "mean", "std", "folds", "features", *extra]
        assert r["features"] == "fused"  # what the probes read (the default)
        assert r["method"] == "mosaic" and r["probe"] == "mlp"
        assert isinstance(r["mean"], float) and all(isinstance(v, float) for v in r["folds"])
    assert _row(rows, behavior="tap")["mean"] > 45


def test_all_behaviors_weighs_each_behavior_by_its_reliability(run: RunDir, category: list[dict], tmp_path: Path,
                                                               capsys: pytest.CaptureFixture) -> None:
    """Each interactive behavior's weight is its inputs' inner cross-validated reliability on the
    fold's training objects (to the power 4), saved with its predictions and in the per-fold rows;
    "all" is their weighted sum. ``--combine train-accuracy`` gives the paper's rule (the probes'
    training accuracies) on a copy of the run."""
    import shutil

    from mosaic.tasks.category import combine_behaviors, load_predictions
    from mosaic.tasks.reliability import input_reliability

    catalog = run.catalog()
    data = load_dataset(load_run_config(run.root).dataset, ["tap", "push"], progress=False)
    preds = load_predictions(run, "mosaic", "mlp")
    for b in ("tap", "push"):
        for k in FOLDS:
            rows = data[b].rows_of(get_fold(k, catalog).train)
            x = np.concatenate([a[rows].reshape(len(rows), -1) for a in data[b].modalities.values()], axis=1)
            labels = np.array([catalog.category_index(o) for o in data[b].objects[rows]])
            r = input_reliability(x, labels, data[b].objects[rows], len(catalog.categories), seed=k)
            assert 0.2 < r < 1.0 and preds[b][k].weight == pytest.approx(r ** 4)
    assert preds["look"][0].weight is None  # "all" combines the interactive behaviors only
    folds = [combine_behaviors({b: preds[b][k] for b in ("tap", "push")}).accuracy * 100 for k in FOLDS]
    assert _row(category, behavior="all")["folds"] == [round(a, 2) for a in folds]
    assert {k: _row(category, behavior="all")[k] for k in ("combine", "combine_power")} == {
        "combine": "reliability", "combine_power": 4.0}
    per_fold = {(r["behavior"], r["fold"]): r for r in run.read_rows("category_folds")}
    assert per_fold[("tap", 0)]["weight"] == round(preds["tap"][0].weight, 4)

    copy = tmp_path / "run"
    shutil.copytree(run.root, copy)
    capsys.readouterr()
    assert main(["evaluate", "category", "--run", str(copy), "--combine", "train-accuracy", "--json"]) == 0
    paper = load_predictions(RunDir(copy), "mosaic", "mlp")
    assert all(paper[b][k].weight is None for b in ("tap", "push") for k in FOLDS)
    by_accuracy = [combine_behaviors({b: paper[b][k] for b in ("tap", "push")}).accuracy * 100 for k in FOLDS]
    rows = json.loads(capsys.readouterr().out)
    assert _row(rows, behavior="all")["folds"] == [round(a, 2) for a in by_accuracy]
    assert _row(rows, behavior="tap") == _row(category, behavior="tap")  # a behavior alone does not change
    assert (_row(rows, behavior="all")["combine"], _row(rows, behavior="all")["combine_power"]) == (
        "train-accuracy", None)


def test_reliability_weights_without_the_data_say_how_to_go_on(run: RunDir, category: list[dict],
                                                               tmp_path: Path) -> None:
    import shutil

    from mosaic.rundir import write_run_config

    copy = tmp_path / "run"
    shutil.copytree(run.root, copy)
    cfg = load_run_config(copy)
    write_run_config(dataclasses.replace(cfg, out=str(copy), dataset=dataclasses.replace(
        cfg.dataset, root=str(tmp_path / "moved"))))
    before = (copy / "results" / "category.json").read_text()
    with pytest.raises(FileNotFoundError, match=r"(?s)could not be read.*--combine train-accuracy"):
        evaluate_category(copy)
    assert (copy / "results" / "category.json").read_text() == before  # nothing written, nothing lost
    rows = evaluate_category(copy, probe_config=dataclasses.replace(cfg.probe, combine="train-accuracy"))
    assert _row(rows, behavior="all")["combine"] == "train-accuracy"


def test_cli_evaluate_category_both_probes(mini: RunConfig, capsys: pytest.CaptureFixture) -> None:
    capsys.readouterr()
    assert main(["evaluate", "category", "--run", mini.out, "--probe", "both", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["behavior"], r["probe"]) for r in rows] == [("look", "mlp"), ("look", "linear")]
    assert main(["evaluate", "category", "--run", mini.out]) == 0  # the human table
    assert "Look" in capsys.readouterr().out
    assert main(["evaluate", "category", "--run", mini.out, "--probe", "mlp,svm"]) == 2
    assert "unknown probe 'svm'; known: mlp, linear, both" in capsys.readouterr().err


def test_cli_evaluate_fetch_json(run: RunDir, fetch: list[dict], capsys: pytest.CaptureFixture) -> None:
    capsys.readouterr()
    assert main(["evaluate", "fetch", "--run", str(run.root), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows == fetch
    for r in rows:
        assert {"method", "condition", "level", "target", "distractors"} <= set(r)
        assert r["condition"] in ("look", "interactive", "all")
    assert {r["level"] for r in rows} >= {"L1", "L4", "L5/Color"}
    assert len(_row(rows, condition="look", level="L4", wording="original")["distractors"]) == 2


def test_ranking_scores_as_the_fetch_evaluation_does(run: RunDir) -> None:
    """Centred (the run's ``fetch_centre``): each behavior's score is one of the object's trials,
    without the fold's mean training target, against the command without the generic commands' mean;
    uncentred: plain."""
    from mosaic.tasks.fetch import TargetSide, centre, trained_objects
    from mosaic.text.encoders import load_text_encoder

    cfg = load_run_config(run.root)
    objects = get_fold(1, run.catalog()).test[:3]
    encoder = load_text_encoder(cfg.train.text_encoder, cfg.text_cache)
    q = encoder.encode(["bring an object that is soft"])[0]
    behaviors = [b for b in INTERACTIVE_BEHAVIORS if b in cfg.behaviors]
    side = TargetSide(cfg, encoder, trained_objects(run), behaviors, run.catalog())
    for centred in (True, False):
        res = rank_objects(run.root, 1, objects, "bring an object that is soft", centre_scores=centred)
        assert res["centred"] is centred
        cq = centre(q, side.command_mean) if centred else q
        for r in res["ranking"]:
            for b, score in r["behaviors"].items():
                names, _, reps = run.load_unit("mosaic", 1, b)
                rows = reps[names == r["object"]]
                rows = centre(rows, side.train_mean(1, b)) if centred else rows
                assert np.abs(rows @ cq - score).min() < 1e-4  # one trial drawn, rounded to 4 decimals


def test_cli_fetch_ranks_objects(run: RunDir, capsys: pytest.CaptureFixture) -> None:
    test0 = get_fold(0, run.catalog()).test
    a, b = test0[0], test0[5]
    train_obj = get_fold(0, run.catalog()).train[0]
    capsys.readouterr()
    args = ["fetch", "--run", str(run.root), "--fold", "0", "--objects", f"{a},{b},{train_obj}", "fetch a ball"]
    assert main([*args, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["method"], res["fold"], res["condition"]) == ("mosaic", 0, "interactive")
    ranking = res["ranking"]
    assert sorted(r["object"] for r in ranking) == sorted([a, b, train_obj])
    totals = [r["total"] for r in ranking]
    assert totals == sorted(totals, reverse=True)
    for r in ranking:
        assert list(r["behaviors"]) == [b for b in INTERACTIVE_BEHAVIORS if b in BEHAVIORS]
        assert r["total"] == pytest.approx(sum(r["behaviors"].values()), abs=2e-4)
        assert r["seen_in_training"] == (r["object"] == train_obj)
    assert res == rank_objects(run.root, 0, [a, b, train_obj], "fetch a ball")
    assert res["centred"] and not rank_objects(run.root, 0, [a, b], "fetch a ball", centre_scores=False)["centred"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert text.startswith("'fetch a ball' (mosaic, fold 0, interactive, centred)")
    assert f"1. {ranking[0]['object']}: total" in text and "[seen in training]" in text
    assert main(["fetch", "--run", str(run.root), "--objects", a, "x"]) == 2
    assert "at least two objects" in capsys.readouterr().err
    assert main(["fetch", "--run", str(run.root), "--objects", f"{a},no_such_thing", "x"]) == 2
    assert "unknown object 'no_such_thing'" in capsys.readouterr().err


def test_not_a_run_directory(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        evaluate_category(tmp_path)
    assert main(["evaluate", "fetch", "--run", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_exported_look_model_applies_the_input_transform(run: RunDir, cfg: RunConfig, tmp_path: Path) -> None:
    """The run records the transforms it applied; an exported look model embeds the *raw* feature
    rows (its colour histogram through its per-channel marginals first) to the run's own
    representations; a wrong shape is checked where the model sees it, after the transform."""
    from mosaic.artifacts import UnitModel, export_model, load_model
    from mosaic.data.layouts.features import load_behavior

    assert load_run_config(run.root).dataset.transforms == {"color": "colour-marginals"}
    info = json.loads(run.unit("mosaic", 0, "look").with_suffix(".json").read_text())
    assert info["input_transforms"] == {"color": "colour-marginals"}
    assert info["input_shapes"] == {"color": [24], "surf": [128]}  # what the model takes: 3 x 8 marginal bins
    assert json.loads(run.unit("mosaic", 0, "tap").with_suffix(".json").read_text())["input_transforms"] == {}
    out = export_model(run.root, tmp_path / "model", fold=0)
    unit = UnitModel(out / "look")
    raw = load_behavior("look", cfg.dataset.root)
    _, _, reps = run.load_unit("mosaic", 0, "look")
    np.testing.assert_allclose(unit.embed_inputs(raw.modalities), reps, atol=1e-5)
    with pytest.raises(ValueError, match=r"look: color: colour marginals need a joint histogram of k\*\*3 bins, "
                                         r"got 500 per row; another input transform for it: dataset.transforms "
                                         r"\(--transforms color=hellinger, or none\)"):
        unit.embed_inputs({"color": raw.modalities["color"][:, :500], "surf": raw.modalities["surf"]})
    with pytest.raises(ValueError, match=r"look: color of shape \(729,\) per trial \(after its input transform "
                                         r"colour-marginals: \(27,\)\), the model takes \(24,\)"):
        unit.embed_inputs({"color": np.ones((2, 729)), "surf": raw.modalities["surf"][:2]})
    with pytest.raises(ValueError, match=r"look: surf of shape \(100,\) per trial, the model takes \(128,\)"):
        unit.embed_inputs({"color": raw.modalities["color"], "surf": raw.modalities["surf"][:, :100]})
    # and their fused vectors, for a classifier of one's own, to the run's own (what its probes
    # read)
    _, _, fused = run.load_unit("mosaic", 0, "look", "fused")
    np.testing.assert_allclose(unit.embed_inputs(raw.modalities, "fused"), fused, atol=1e-5)
    model = load_model(out)
    np.testing.assert_allclose(model.embed({"look": raw.modalities}, features="fused")["look"], fused, atol=1e-5)
    with pytest.raises(ValueError, match="unknown features 'tokens'; known: fused, unified"):
        model.embed(tmp_path / "no_such_folder", features="tokens")  # refused before any recording is read


def test_units_are_split_to_at_most_the_cap_largest_first() -> None:
    """Every member is in exactly one part, no part holds more than the cap, parts keep their
    members' order, the largest come first; no cap (an accelerator): unchanged."""
    from mosaic.training.units import CPU_UNIT_MEMBERS, TrainingUnit, split_units

    units = [TrainingUnit("mosaic", "tc", tuple(("look", k) for k in range(5))),
             TrainingUnit("mosaic", "tc", tuple((b, k) for b in ("tap", "push", "poke", "shake") for k in range(5))),
             TrainingUnit("mosaic-w/o-sa", "tc",
                          tuple((b, k) for b in ("tap", "push", "poke", "shake", "drop") for k in range(5)))]
    assert split_units(units, None) == units
    parts = split_units(units, 10)
    assert [(p.method, len(p.members)) for p in parts] == [("mosaic", 10), ("mosaic", 10), ("mosaic-w/o-sa", 9),
                                                           ("mosaic-w/o-sa", 8), ("mosaic-w/o-sa", 8), ("mosaic", 5)]
    for method, members in (("mosaic", units[0].members + units[1].members), ("mosaic-w/o-sa", units[2].members)):
        assert sorted(m for p in parts if p.method == method for m in p.members) == sorted(members)
    assert parts[0].members == units[1].members[:10] and parts[1].members == units[1].members[10:]  # order kept
    assert split_units(units[:1], 1) == [TrainingUnit("mosaic", "tc", (("look", k),)) for k in range(5)]
    assert CPU_UNIT_MEMBERS >= 5  # a behavior's five folds still train in one step



def test_units_are_scheduledcostliest_first() -> None:
    """By each member's forward FLOPs times its training rows, not by member count: a 5-member
    attention unit of a wider behavior goes before a 10-member concat unit (as grasp's does on
    CY101), equal costs keep their order, and every unit is kept."""
    from mosaic.models.flops import sample_flops
    from mosaic.training.units import TrainingUnit, costliest_first

    objects = np.repeat([f"o{i}" for i in range(4)], 2)
    trials = np.tile([1, 2], 4)

    def behavior(name: str, dims: tuple[int, ...]) -> BehaviorData:
        return BehaviorData(name, objects, trials, {f"m{i}": np.zeros((8, d), np.float32) for i, d in enumerate(dims)})

    data = {"narrow": behavior("narrow", (10, 10)), "wide": behavior("wide", (10, 10, 10, 10, 10, 10))}
    attention, concat = (TrainConfig(model=ModelConfig(dim=32, hidden=64, fusion=f)) for f in ("attention", "concat"))
    folds = [Fold(k, ("o0", "o1", "o2"), ("o3",)) for k in range(10)]
    units = [TrainingUnit("mosaic-w/o-sa", concat, tuple(("narrow", f) for f in folds)),
             TrainingUnit("mosaic-w/o-sa", concat, tuple(("narrow", f) for f in folds)),
             TrainingUnit("mosaic", attention, tuple(("wide", f) for f in folds[:5]))]
    cost = {name: sample_flops(data[name].input_shapes, 6, tc.model)
            for name, tc in (("narrow", concat), ("wide", attention))}
    assert 5 * cost["wide"] > 10 * cost["narrow"]  # the premise: fewer members, more arithmetic
    ordered = costliest_first(units, data, {"narrow": 6, "wide": 6})
    assert [u.method for u in ordered] == ["mosaic", "mosaic-w/o-sa", "mosaic-w/o-sa"]
    assert ordered[1] is units[0] and ordered[2] is units[1]

# --- validation folds
# ---------------------------------------------------------------------------------------


def test_validation_catalog_holds_out_training_objects_and_drops_the_test_objects() -> None:
    from mosaic.catalog import SplitError, load_catalog, make_folds, validation_catalog

    full = load_catalog()
    val = validation_catalog(full, 1, seed=0)
    for f, v in zip(make_folds(full), make_folds(val), strict=True):
        assert set(v.train) | set(v.test) == set(f.train)  # the fold's training objects, split in two
        assert not set(v.train) & set(v.test) and not (set(v.train) | set(v.test)) & set(f.test)
        assert sorted(full.category_of(o) for o in v.test) == sorted(full.categories)  # one per category
    assert make_folds(validation_catalog(full, 1, seed=0)) == make_folds(val)  # seeded
    assert make_folds(validation_catalog(full, 1, seed=1)) != make_folds(val)
    assert len(make_folds(validation_catalog(full, 2))[0].test) == 2 * len(full.categories)
    with pytest.raises(SplitError, match="cannot hold out 4 training objects per category .*at most 4"):
        validation_catalog(full, 4)  # 4 training objects per category: none would be left to fit
    from mosaic.config import ConfigError

    with pytest.raises(ConfigError, match="exclude each other"):
        RunConfig(out="x", validation=1, all_objects=True).validate()
    with pytest.raises(ConfigError, match="validation"):
        RunConfig(out="x", validation=-1).validate()


def test_a_validation_run_never_touches_the_test_objects(real_data: Path, text_cache: str, tmp_path: Path) -> None:
    """Trained without the held-out objects, and both evaluations score those, never the fold's test
    objects."""
    cfg = RunConfig(out=str(tmp_path / "run"), dataset=DatasetConfig(root=str(real_data)), fusions=["concat"],
                    folds=[0], behaviors=["tap", "push"], train=dataclasses.replace(TRAIN, epochs=2),
                    probe=ProbeConfig(epochs=5), probes=["mlp"], commands_per_fold=3, command_seeds=1,
                    text_cache=text_cache, validation=1)
    run = train_run(cfg, progress=False)
    fold, test = get_fold(0, run.catalog()), set(get_fold(0, CY101).test)
    held = set(fold.test)
    assert len(held) == 20 and held <= set(get_fold(0, CY101).train)
    info = json.loads(run.unit("mosaic-w/o-sa", 0, "tap").with_suffix(".json").read_text())
    assert set(info["training_objects"]) == set(fold.train) and not set(info["training_objects"]) & (held | test)
    evaluate_category(run.root)
    with np.load(run.results_dir / "predictions" / "mosaic-w_o-sa_mlp.npz") as z:
        scored = set(z["tap/0/objects"].tolist())
    assert scored == held  # every held-out object's trials, no test object's
    evaluate_fetch(run.root)
    catalog = run.catalog()  # the validation folds: fold 0 tests its held-out training objects
    named = {c.target for f in (run.commands_dir).glob("*.yaml") for c in load_commands(f, catalog)[0]}
    named |= {d for f in run.commands_dir.glob("*.yaml") for c in load_commands(f, catalog)[0]
              for d in c.distractors}
    assert named and named <= held
    with pytest.raises(ValueError, match="validation"):  # its models are not to be scored on the test folds
        train_run(dataclasses.replace(cfg, validation=0), progress=False)
    assert not load_run_config(run.root).paper_comparable()


def test_a_modality_ablation_trains_on_the_chosen_modalities_only(real_data: Path, text_cache: str,
                                                                 tmp_path: Path) -> None:
    """``dataset.modalities``: each behavior's models see only the chosen modalities it has, on the
    same trials; the choice is part of the method's settings (a resume without it is refused) and of
    the report's caveat."""
    ds = DatasetConfig(root=str(real_data), modalities=["surf", "audio"])
    cfg = RunConfig(out=str(tmp_path / "run"), dataset=ds, fusions=["concat"], folds=[0], behaviors=["look", "tap"],
                    train=dataclasses.replace(TRAIN, epochs=1), probes=["mlp"], text_cache=text_cache)
    assert not cfg.paper_comparable()
    run = train_run(cfg, progress=False)
    full = load_dataset(DatasetConfig(root=str(real_data)), ["look", "tap"], progress=False)
    for b, want in (("look", ["surf"]), ("tap", ["audio", "surf"])):
        info = json.loads(run.unit("mosaic-w/o-sa", 0, b).with_suffix(".json").read_text())
        assert info["modalities"] == want and list(info["input_shapes"]) == want
        objects, _, _ = run.load_unit("mosaic-w/o-sa", 0, b)
        assert objects.tolist() == full[b].objects.tolist()  # the same trials as with every modality
    with pytest.raises(ValueError, match="modalities"):
        train_run(dataclasses.replace(cfg, dataset=DatasetConfig(root=str(real_data))), progress=False)


def test_evaluating_an_incomplete_run_is_refused_unless_partial(mini: RunConfig, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture) -> None:
    """A run stopped before every planned unit is trained is not evaluated as if complete."""
    run = tmp_path / "run"
    shutil.copytree(mini.out, run)
    doc = json.loads((run / "config.json").read_text())
    doc["config"]["behaviors"] = ["look", "tap"]  # planned, never trained
    (run / "config.json").write_text(json.dumps(doc))
    assert main(["evaluate", "category", "--run", str(run)]) == 2
    err = capsys.readouterr().err
    from mosaic.rundir import untrained_units

    missing = untrained_units(RunDir(run), load_run_config(run))
    assert missing and all(m.endswith(" tap") for m in missing)
    assert f"{run} is incomplete: {len(missing)} of its planned units are not trained (first: {missing[0]})" in err
    assert not (run / "results" / "category.json").exists() or "partial" not in (run / "results" /
                                                                               "category.json").read_text()
    assert main(["evaluate", "category", "--run", str(run), "--partial", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows and all(r["partial"] is True for r in rows) and {r["behavior"] for r in rows} == {"look"}


def test_evaluating_a_run_another_process_writes_is_refused(mini: RunConfig, capsys: pytest.CaptureFixture) -> None:
    import subprocess
    import sys

    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from mosaic.rundir import RunDir, run_lock\n"
                               f"with run_lock(RunDir({mini.out!r})):\n    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["evaluate", "fetch", "--run", mini.out]) == 2
        assert f"{mini.out} is in use by pid {holder.pid}" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
