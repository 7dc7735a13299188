"""``mosaic baseline sinapov2014`` on a small slice of the real CY101 data."""

from __future__ import annotations

import csv
import json
import os

import pytest

from mosaic.cli import main
from mosaic.io import read_json


def _run(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["baseline", "sinapov2014", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module", autouse=True)
def _own_empty_cache(tmp_path_factory):
    """These tests assert "fold k: done": a baseline cache an earlier run left (``.ci/run``'s
    MOSAIC_TEST_CACHE outlives a run) would serve those folds as "reused", so the module has its own
    empty cache."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MOSAIC_CACHE", str(tmp_path_factory.mktemp("sinapov-cache")))
        yield


def test_the_module_starts_from_an_empty_cache_whatever_an_earlier_run_left():
    """``bash .ci/run`` a second time failed here: the first run's baseline folds were reused."""
    cache = os.environ["MOSAIC_CACHE"]
    assert cache != os.environ.get("MOSAIC_TEST_CACHE") and "sinapov-cache" in cache


@pytest.fixture(scope="module")
def tap_look_run(real_data, tmp_path_factory):
    """One fold of tap + look, run once for the tests that only read its results."""
    out = tmp_path_factory.mktemp("sinapov") / "run"
    rc = main(["baseline", "sinapov2014", "--data", str(real_data), "--out", str(out), "--folds", "0",
               "--behaviors", "tap,look", "--json"])
    assert rc == 0
    return out


def test_json_output_is_one_document_with_behavior_and_context_rows(real_data, tmp_path, capsys):
    rc, stdout, stderr = _run(capsys, "--data", str(real_data), "--out", str(tmp_path / "run"), "--folds", "1",
                              "--behaviors", "push,tap", "--json")
    assert rc == 0
    doc = json.loads(stdout)
    assert set(doc) == {"category", "contexts"}
    assert [r["behavior"] for r in doc["category"]] == ["push", "tap", "all"]
    for r in doc["category"]:
        assert set(r) == {"method", "behavior", "probe", "mean", "std", "folds"}
        assert (r["method"], r["probe"], r["std"], len(r["folds"])) == ("sinapov2014", "svm", 0.0, 1)
        assert r["mean"] == r["folds"][0]
        assert 50.0 < r["mean"] <= 100.0  # chance is 5 %
    rows = {r["behavior"]: r["mean"] for r in doc["category"]}
    assert rows["all"] >= min(rows["push"], rows["tap"])
    assert {(r["behavior"], r["modality"]) for r in doc["contexts"]} == {
        (b, m) for b in ("push", "tap") for m in ("audio", "flow", "haptics", "surf", "vibro")}
    assert all(0.0 <= r["mean"] <= 100.0 and set(r) == {"method", "behavior", "modality", "mean", "std", "folds"}
               for r in doc["contexts"])
    assert "fold 1: done" in stderr


def test_run_directory_holds_config_results_and_tables(tap_look_run):
    run = tap_look_run
    doc = read_json(run / "config.json")  # the run-directory conventions of MOSAIC's runs
    config = doc["config"]
    assert config["seed"] == 0 and config["folds"] == [0]
    assert config["behaviors"] == ["look", "tap"]
    assert config["all_combines"] == ["tap"]
    assert {"python", "numpy", "scikit-learn", "mosaic"} <= set(doc["versions"])
    category = read_json(run / "results" / "category.json")
    by = {r["behavior"]: r for r in category}
    assert list(by) == ["look", "tap", "all"]
    assert by["all"]["mean"] == by["tap"]["mean"]  # "all" of one interactive behavior is that behavior
    with open(run / "results" / "category.csv") as f:
        table = list(csv.DictReader(f))
    assert [r["behavior"] for r in table] == ["look", "tap", "all"]
    assert float(table[1]["folds"]) == pytest.approx(by["tap"]["folds"][0], abs=1e-4)
    contexts = read_json(run / "results" / "contexts.json")
    assert {(r["behavior"], r["modality"]) for r in contexts} >= {("look", "color"), ("look", "surf"), ("tap", "vibro")}
    with open(run / "results" / "contexts.csv") as f:
        assert len(list(csv.DictReader(f))) == len(contexts) == 7
    md = (run / "tables.md").read_text()
    assert "| tap | 82.4 | " in md and "| look | 67.7 | " in md
    assert "| all (1 behaviors) | – | " in md
    assert "| Behavior | audio | color | flow | haptics | surf | vibro |" in md
    assert not list(run.rglob("*.tmp"))


def test_finished_folds_are_reused_and_a_new_seed_recomputes(real_data, tap_look_run, capsys):
    run = tap_look_run
    fold_file = run / "folds" / "fold_0.json"
    before = fold_file.stat().st_mtime_ns, read_json(run / "results" / "category.json")
    rc, stdout, stderr = _run(capsys, "--data", str(real_data), "--out", str(run), "--folds", "0",
                              "--behaviors", "look,tap")
    assert rc == 0 and "fold 0: reused" in stderr and "fold 0: done" not in stderr
    assert (fold_file.stat().st_mtime_ns, read_json(run / "results" / "category.json")) == before
    assert "Sinapov 2014 (paper)" in stdout and "| tap | 82.4 |" in stdout  # text mode prints the table
    rc, _, stderr = _run(capsys, "--data", str(real_data), "--out", str(run), "--folds", "0",
                         "--behaviors", "look,tap", "--seed", "3")
    assert rc == 0 and "fold 0: done" in stderr
    assert read_json(fold_file)["key"]["config"]["seed"] == 3


def test_missing_data_gives_the_data_missing_message(tmp_path, capsys):
    rc, stdout, stderr = _run(capsys, "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "run"))
    assert rc == 2 and stdout == ""
    assert "CY101 feature data not found" in stderr and "mosaic data download --dest" in stderr
    assert not (tmp_path / "run").exists()


def test_bad_selection_is_a_clear_error(real_data, tmp_path, capsys):
    rc, _, stderr = _run(capsys, "--data", str(real_data), "--out", str(tmp_path / "run"), "--behaviors", "jump")
    assert rc == 2 and "unknown behavior 'jump'" in stderr
    rc, _, stderr = _run(capsys, "--data", str(real_data), "--out", str(tmp_path / "run"), "--folds", "7")
    assert rc == 2 and "fold 7 out of range" in stderr


def test_a_new_run_directory_reads_finished_folds_from_the_cache_and_a_changed_file_misses_it(
        real_data, tmp_path, monkeypatch, capsys):
    """Every reproduce has a new run directory: the baseline's folds come from the user cache there,
    the same rows as computed; a feature file with other content is another key, so the fold is
    refitted."""
    import shutil

    monkeypatch.setenv("MOSAIC_CACHE", str(tmp_path / "cache"))
    root = tmp_path / "data"
    shutil.copytree(real_data, root)
    args = ("--data", str(root), "--folds", "2", "--behaviors", "tap", "--json")
    rc, first, err = _run(capsys, "--out", str(tmp_path / "a"), *args)
    assert rc == 0 and "fold 2: done" in err
    assert len(list((tmp_path / "cache" / "baselines" / "sinapov2014").glob("*.json"))) == 1
    rc, second, err = _run(capsys, "--out", str(tmp_path / "b"), *args)
    assert rc == 0 and "fold 2: reused" in err and str(tmp_path / "cache") in err and "fold 2: done" not in err
    assert json.loads(second) == json.loads(first)
    assert (tmp_path / "b" / "folds" / "fold_2.json").exists()  # the run directory holds its folds as before
    flow = root / "features" / "tap_flow.txt"
    lines = flow.read_text().splitlines()
    flow.write_text("\n".join(lines[:-1]) + "\n")  # one trial fewer: another content, another key
    rc, _, err = _run(capsys, "--out", str(tmp_path / "c"), *args)
    assert rc == 0 and "fold 2: done" in err
