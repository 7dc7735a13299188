"""The foundation subcommands: ``data check``, ``describe``, ``commands generate`` (``data
download``: tests/data)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mosaic.catalog import BEHAVIORS, get_fold, load_catalog
from mosaic.cli import main
from mosaic.text.commands import load_commands

MODALITIES = {"audio": 100, "flow": 10, "haptics": 70, "surf": 128, "vibro": 100}


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _check_report(doc: dict) -> None:
    assert list(doc) == ["behaviors"]
    b = doc["behaviors"]
    assert list(b) == list(BEHAVIORS)
    for name, r in b.items():
        assert {"modalities", "trials", "nan_values", "dropped_rows", "missing_trials"} <= set(r), name
        assert isinstance(r["trials"], int) and isinstance(r["nan_values"], int)
        assert all(isinstance(d, int) for d in r["modalities"].values())
    assert b["tap"]["modalities"] == MODALITIES
    assert b["grasp"]["modalities"] == {**MODALITIES, "fingers": 6}
    assert b["look"]["modalities"] == {"color": 512, "surf": 128}
    assert b["tap"]["trials"] == 498 and b["push"]["trials"] == 500 and b["look"]["trials"] == 498
    assert b["hold"]["dropped_rows"] == ["haptics:smallstuffedanimal_otter_t3"]
    assert b["hold"]["nan_values"] == 100
    assert sum(r["nan_values"] for r in b.values()) == 100
    assert "basket_cylinder_t5" in b["look"]["missing_trials"] and "ball_blue_t1" in b["look"]["missing_trials"]
    assert "noodle_1_t1" in b["tap"]["missing_trials"]
    assert b["push"]["missing_trials"] == []
    assert "haptics:no_object_t1" in b["tap"]["excluded_rows"]
    assert {n: r["display"] for n, r in b.items()} == load_catalog().behaviors  # each row names its display name
    assert b["crush"]["display"] == "press" and b["tap"]["display"] == "tap"


def test_data_check_json(capsys: pytest.CaptureFixture[str], real_data: Path) -> None:
    rc, out, err = _run(capsys, "data", "check", "--data", str(real_data), "--json")
    assert rc == 0
    _check_report(json.loads(out))  # exactly one JSON document: json.loads refuses trailing text
    assert out.count('"behaviors"') == 1


def test_data_check_text(capsys: pytest.CaptureFixture[str], real_data: Path) -> None:
    rc, out, _ = _run(capsys, "data", "check", "--data", str(real_data))
    assert rc == 0
    assert "hold [hold]: 498 trials kept" in out
    assert "crush [press]: 499 trials kept" in out
    assert "haptics:smallstuffedanimal_otter_t3" in out
    assert "NaN values: 100 in the files, 0 in kept trials" in out
    assert re.search(r"tap \[tap\]: 498 trials kept.*\n.*\n.*\n\s+missing trials: 2: basket_cylinder_t5, noodle_1_t1",
                     out)


def test_data_check_through_environment(
    capsys: pytest.CaptureFixture[str], real_data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MOSAIC_DATA", str(real_data))
    rc, out, _ = _run(capsys, "data", "check", "--json")
    assert rc == 0
    _check_report(json.loads(out))


def test_data_check_without_data_says_how_to_get_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rc, out, err = _run(capsys, "data", "check", "--data", str(tmp_path / "none"), "--json")
    assert rc != 0
    assert out == ""
    assert "mosaic data download" in err and str(tmp_path / "none") in err
    assert "Traceback" not in err
    # with no --data and no MOSAIC_DATA the per-user cache is where it looks
    monkeypatch.delenv("MOSAIC_DATA", raising=False)
    monkeypatch.setenv("MOSAIC_CACHE", str(tmp_path / "cache"))
    rc, _, err = _run(capsys, "data", "check")
    assert rc != 0
    assert str(tmp_path / "cache" / "data" / "cy101") in err and "mosaic data download" in err


def test_describe(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "describe", "ball_base", "--behavior", "tap", "-n", "5", "--seed", "1", "--json",
                      "--recipe", "paper")
    assert rc == 0
    doc = json.loads(out)
    assert list(doc) == ["tap"] and len(doc["tap"]) == 5 and len(set(doc["tap"])) == 5
    for t in doc["tap"]:
        assert t.startswith("Performing tap action on a ball with properties: ")
    rc, out2, _ = _run(capsys, "describe", "ball_base", "--behavior", "tap", "-n", "5", "--seed", "1",
                       "--recipe", "paper")
    assert rc == 0 and out2.splitlines() == doc["tap"]
    rc, out3, _ = _run(capsys, "describe", "cannedfood_chili", "--behavior", "press", "-n", "3", "--json",
                       "--recipe", "paper")
    assert rc == 0 and list(json.loads(out3)) == ["crush"]
    assert all(t.startswith("Performing press action on a canned food") for t in json.loads(out3)["crush"])


def test_describe_every_behavior(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "describe", "weight_1", "-n", "2", "--json", "--recipe", "paper")
    assert rc == 0
    doc = json.loads(out)
    assert list(doc) == list(BEHAVIORS)
    assert doc["low_drop"][0].startswith("Performing drop action on a weight container")


@pytest.mark.parametrize(("argv", "message"), [
    (["describe", "ball_nope"], "unknown object 'ball_nope'"),
    (["describe", "ball_base", "--behavior", "squeeze"], "unknown behavior 'squeeze'"),
    (["commands", "generate", "--level", "5", "--out", "x.yaml"], "level 5 needs a property type"),
])
def test_clear_errors(capsys: pytest.CaptureFixture[str], argv: list[str], message: str, tmp_path: Path,
                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(capsys, *argv)
    assert rc == 2
    assert message in err and err.startswith("mosaic: error:")
    assert "Traceback" not in err
    assert not (tmp_path / "x.yaml").exists()


def test_commands_generate_writes_the_original_format(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_file = tmp_path / "l5_weight.yaml"
    rc, out, _ = _run(capsys, "commands", "generate", "--level", "5", "--property-type", "Weight", "--seed", "3",
                      "--out", str(out_file))
    assert rc == 0
    assert f"wrote 100 L5/Weight commands (5 folds) to {out_file}" in out
    doc = yaml.safe_load(out_file.read_text())
    assert list(doc) == [f"fold_{k}" for k in range(5)]
    catalog = load_catalog()
    for key, entries in doc.items():
        test = set(get_fold(int(key[5:]), catalog).test)
        assert len(entries) == 20
        for e in entries:
            assert set(e) == {"target_object_name", "target_query", "target_sound_behavior", "distractor_objects"}
            assert e["target_sound_behavior"] is None
            (d,) = [x["distractor_object"] for x in e["distractor_objects"]]
            assert e["target_object_name"] in test and d in test
            m = re.fullmatch(r"(fetch|bring|get) an object that is (.+)", e["target_query"])
            assert m, e
            word = m[2]
            target_w = catalog.get(e["target_object_name"]).properties["Weight"]
            named = [v for v in target_w if word in catalog.synonyms_of("Weight", v)]
            d_w = catalog.get(d).properties["Weight"]
            assert named and any(v not in d_w for v in named), e
    assert sum(map(len, load_commands(out_file, catalog).values())) == 100
    # the same seed writes the same file
    again = tmp_path / "again.yaml"
    assert main(["commands", "generate", "--level", "5", "--property-type", "Weight", "--seed", "3",
                 "--out", str(again)]) == 0
    assert again.read_bytes() == out_file.read_bytes()


def test_commands_generate_levels_and_n(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for level in (1, 4):
        f = tmp_path / f"l{level}.yaml"
        assert main(["commands", "generate", "--level", str(level), "-n", "7", "--out", str(f)]) == 0
        cmds = load_commands(f, load_catalog())
        assert sorted(cmds) == [0, 1, 2, 3, 4] and all(len(c) == 7 for c in cmds.values())
        assert all(len(c.distractors) == (2 if level == 4 else 1) for cs in cmds.values() for c in cs)
    capsys.readouterr()


def test_installed_console_script(real_data: Path, tmp_path: Path) -> None:
    exe = Path(sys.executable).parent / "mosaic"
    assert exe.exists(), f"the console script is not installed beside {sys.executable}"
    res = subprocess.run([str(exe), "data", "check", "--data", str(real_data), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    _check_report(json.loads(res.stdout))
    res = subprocess.run([str(exe), "data", "check", "--data", str(tmp_path / "none")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "mosaic data download" in res.stderr and res.stdout == ""


def _features_copy(real_data: Path, tmp_path: Path) -> Path:
    root = tmp_path / "cy101"
    (root / "features").mkdir(parents=True)
    for p in (real_data / "features").glob("tap_*.txt"):
        (root / "features" / p.name).write_bytes(p.read_bytes())
    return root


def test_data_check_exits_non_zero_on_a_file_cut_mid_row(capsys: pytest.CaptureFixture[str], real_data: Path,
                                                         tmp_path: Path) -> None:
    import shutil

    root = tmp_path / "cy101"
    shutil.copytree(real_data / "features", root / "features")
    audio = root / "features" / "tap_audio.txt"
    lines = audio.read_text().splitlines(keepends=True)
    audio.write_text("".join(lines[: len(lines) // 2]) + lines[len(lines) // 2][:40])  # half the trials, cut mid-row
    rc, out, _ = _run(capsys, "data", "check", "--data", str(root), "--json")
    assert rc == 1
    doc = json.loads(out)
    assert doc["behaviors"]["tap"]["checksum_mismatch"] == ["tap_audio.txt"]
    assert all(not r["checksum_mismatch"] for b, r in doc["behaviors"].items() if b != "tap")


def test_data_check_reports_missing_and_mismatched_files(real_data: Path, tmp_path: Path) -> None:
    from mosaic.data.check import check_features, format_check

    root = _features_copy(real_data, tmp_path)
    audio = root / "features" / "tap_audio.txt"
    lines = audio.read_text().splitlines(keepends=True)
    audio.write_text("".join(lines[: len(lines) // 2]) + lines[len(lines) // 2][:40])  # cut mid-row
    (root / "features" / "tap_vibro.txt").unlink()
    result, rc = check_features(root, load_catalog(), ["tap"])
    assert rc == 1
    assert result["behaviors"]["tap"]["checksum_mismatch"] == ["tap_audio.txt"]
    assert result["behaviors"]["tap"]["modality_files_missing"] == ["tap_vibro.txt"]
    text = format_check(result)
    assert "modality files missing (in the CY101 manifest): 1: tap_vibro.txt" in text
    assert check_features(real_data, load_catalog(), ["tap"])[1] == 0


def test_train_summarises_what_it_dropped_per_behavior(capsys: pytest.CaptureFixture[str], real_data: Path,
                                                       tmp_path: Path) -> None:
    root = _features_copy(real_data, tmp_path)
    (root / "features" / "tap_vibro.txt").unlink()
    rc = main(["train", "--data", str(root), "--out", str(tmp_path / "run"), "--behaviors", "tap", "--folds", "0",
               "--epochs", "1", "--dim", "16", "--descriptions", "2"])
    err = capsys.readouterr().err
    assert rc == 0
    assert re.search(r"tap: 498 trials kept; 0 rows dropped \(malformed\); 0 non-finite values repaired; "
                     r"2 trials missing; modality files missing: tap_vibro.txt", err), err


def test_reproduce_writes_tables_report_and_screenshot(real_data, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["reproduce", "--data", str(real_data), "--out", str(out), "--behaviors", "look,tap", "--folds", "0",
               "--epochs", "1", "--dim", "16", "--descriptions", "2", "--command-seeds", "1", "--no-baseline",
               "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert {r["method"] for r in doc["fetch"]} == {"mosaic", "mosaic-w/o-sa", "text-reference"}
    assert {(r["method"], r["behavior"]) for r in doc["category"]} >= {("mosaic", "look"), ("mosaic-w/o-sa", "all")}
    assert (out / "tables.md").read_text().startswith("## Table I")
    assert (out / "report.html").stat().st_size > 10_000 and (out / "report" / "screenshot.png").exists()
    # all in one process (no workers: the probes, the baseline and the figures run here): the same
    # run
    one = tmp_path / "one" / "run"  # the same folder name: the page shows it
    assert main(["reproduce", "--data", str(real_data), "--out", str(one), "--behaviors", "look,tap", "--folds", "0",
                 "--epochs", "1", "--dim", "16", "--descriptions", "2", "--command-seeds", "1", "--no-baseline",
                 "--json", "--workers", "1"]) == 0
    assert json.loads(capsys.readouterr().out) == doc
    assert (one / "tables.md").read_text() == (out / "tables.md").read_text()
    page = lambda run: (run / "report.html").read_text().replace(str(run), "RUN")  # noqa: E731
    assert re.sub(r"&quot;(written|workers)&quot;: [^,\n]*", "", page(one)) == \
        re.sub(r"&quot;(written|workers)&quot;: [^,\n]*", "", page(out))


def test_describe_defaults_to_the_training_recipe(capsys: pytest.CaptureFixture[str]) -> None:
    from mosaic.config import TrainConfig
    from mosaic.text.recipes import get_recipe

    rc, out, _ = _run(capsys, "describe", "ball_base", "--behavior", "tap", "-n", "8", "--seed", "1", "--json")
    assert rc == 0
    recipe = TrainConfig().descriptions_recipe
    assert recipe == "factored-cat2"
    texts = get_recipe(recipe)("ball_base", "tap", 8, 1, catalog=load_catalog())
    assert json.loads(out) == {"tap": list(dict.fromkeys(texts))}  # its texts, each once
    assert not any(t.startswith("Performing") for t in json.loads(out)["tap"])


def _run_of_its_own(root: Path, recipe: str) -> object:
    """A run directory of a dataset of its own: 2 categories of 2 objects, one behavior, 2 folds."""
    import dataclasses

    from mosaic.catalog import Catalog, kfold_splits
    from mosaic.config import RunConfig, TrainConfig
    from mosaic.io import write_json
    from mosaic.rundir import RunDir, write_run_config

    cat = Catalog.from_json({"name": "toys", "behaviors": {"squeeze": "squish"}, "objects": {
        f"{c}_{i}": {"category": c, "properties": {"Color": [f"{c}{i}"]}} for c in ("toy", "box") for i in (1, 2)}})
    cat = dataclasses.replace(cat, splits=kfold_splits(cat, 2))
    write_run_config(RunConfig(out=str(root), train=TrainConfig(descriptions_recipe=recipe)))
    write_json(RunDir(root).catalog_path, cat.to_json())
    return cat


def test_describe_and_commands_of_a_runs_dataset(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    run = tmp_path / "run"
    cat = _run_of_its_own(run, "paper")
    rc, out, _ = _run(capsys, "describe", "toy_1", "--run", str(run), "-n", "3", "--json")  # the run's recipe
    assert rc == 0
    doc = json.loads(out)
    assert list(doc) == ["squeeze"]  # the run's dataset's behaviors, its phrases
    assert sorted(doc["squeeze"]) == ["Performing squish action on a toy with properties: color toy1",
                                      "Performing squish action on a toy with properties: toy1"]
    rc, _, err = _run(capsys, "describe", "ball_base", "--run", str(run))
    assert rc == 2 and "unknown object 'ball_base'" in err
    rc, _, err = _run(capsys, "describe", "toy_1", "--behavior", "tap", "--run", str(run))
    assert rc == 2 and "unknown behavior 'tap'; the toys dataset has: squeeze" in err
    f = tmp_path / "l1.yaml"
    rc, out, _ = _run(capsys, "commands", "generate", "--level", "1", "-n", "2", "--run", str(run), "--out", str(f))
    assert rc == 0 and f"wrote 4 L1 commands (2 folds) to {f}" in out
    cmds = load_commands(f, cat)
    assert sorted(cmds) == [0, 1]
    for k, cs in cmds.items():
        test = set(get_fold(k, cat).test)
        assert all(c.target in test and set(c.distractors) <= test for c in cs)
    rc, _, err = _run(capsys, "commands", "generate", "--level", "5", "--property-type", "Weight", "--run", str(run),
                      "--out", str(tmp_path / "l5.yaml"))
    assert rc == 2 and "one of the toys dataset's: Color" in err


def test_describe_of_a_folder_that_is_not_a_run(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, _, err = _run(capsys, "describe", "ball_base", "--run", str(tmp_path))
    assert rc != 0 and "is not a trained run (no catalog.json)" in err and "Traceback" not in err
