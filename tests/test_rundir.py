"""The run directory under faults: locks, data fingerprints, resolved paths, failed commands,
diverged units."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import socket
import sys
from pathlib import Path

import numpy as np
import pytest

from mosaic.cli import main
from mosaic.config import DatasetConfig, ModelConfig, ProbeConfig, RunConfig, TrainConfig
from mosaic.io import read_json
from mosaic.pipeline import train_run
from mosaic.rundir import (
    RUN_FORMAT,
    RunDir,
    RunFormatError,
    RunLockedError,
    load_run_config,
    run_lock,
)

TINY = TrainConfig(model=ModelConfig(dim=16, fusion_options={"heads": 2}, hidden=32), epochs=1, n_descriptions=2)


@pytest.fixture(scope="module")
def tap_data(tmp_path_factory, real_data: Path) -> Path:
    """A private copy of the tap feature files (tests may change them, and restore them)."""
    root = tmp_path_factory.mktemp("data") / "cy101"
    (root / "features").mkdir(parents=True)
    for p in (real_data / "features").glob("tap_*.txt"):
        shutil.copy(p, root / "features" / p.name)
    return root


@pytest.fixture(scope="module")
def text_cache(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("text"))


def _cfg(out: Path, data: str | None, text_cache: str, **kw) -> RunConfig:
    return RunConfig(out=str(out), dataset=DatasetConfig(root=data), fusions=kw.pop("fusions", ["attention"]),
                     folds=kw.pop("folds", [0]),
                     behaviors=["tap"], train=kw.pop("train", TINY), probe=ProbeConfig(epochs=2), probes=["linear"],
                     text_cache=text_cache, **kw)


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tap_data: Path, text_cache: str) -> RunConfig:
    cfg = _cfg(tmp_path_factory.mktemp("run") / "run", str(tap_data), text_cache)
    train_run(cfg, progress=False)
    return cfg


# --- 1. a run directory is locked
# ----------------------------------------------------------------------------
def test_concurrent_run_is_refused_naming_the_holder(tmp_path: Path, tap_data: Path, text_cache: str) -> None:
    cfg = _cfg(tmp_path / "run", str(tap_data), text_cache)
    with run_lock(RunDir(cfg.out)):
        with pytest.raises(RunLockedError, match=rf"in use by pid {os.getpid()} on {socket.gethostname()}"):
            train_run(dataclasses.replace(cfg, train=dataclasses.replace(TINY, epochs=2)), progress=False)
    assert not (tmp_path / "run" / "config.json").exists()  # the refused run wrote nothing


def test_stale_lock_file_of_a_dead_process_is_taken_over(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    run.root.mkdir()
    run.lock_path.write_text(f"pid=999999999\nhost={socket.gethostname()}\nsince=yesterday\n")
    with run_lock(run):
        assert f"pid={os.getpid()}" in run.lock_path.read_text()
    assert run.lock_path.read_text() == ""


def test_the_run_lock_needs_neither_fcntl_nor_pread(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The lock used ``fcntl`` and ``os.pread``, so mosaic could not train on Windows: it is
    ``filelock``'s portable lock now (as on Windows: no ``fcntl`` module, no ``os.pread``), refusal
    and release as before."""
    import filelock  # noqa: F401  (its platform backend chosen before fcntl goes)

    monkeypatch.setitem(sys.modules, "fcntl", None)
    monkeypatch.delattr(os, "pread", raising=False)
    monkeypatch.delattr(os, "pwrite", raising=False)
    run = RunDir(tmp_path / "run")
    with run_lock(run):
        assert f"pid={os.getpid()}" in run.lock_path.read_text()
        with pytest.raises(RunLockedError, match=rf"in use by pid {os.getpid()} on {socket.gethostname()}"):
            with run_lock(run):
                pass
    assert run.lock_path.read_text() == ""
    with run_lock(run):  # released
        pass


@pytest.mark.parametrize("alive", [False, True])
def test_where_file_locks_are_unsupported_a_stale_lock_is_taken_over_and_a_live_one_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, alive: bool) -> None:
    import errno

    import filelock

    def unsupported(self, *a, **k):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(filelock.FileLock, "acquire", unsupported)
    run = RunDir(tmp_path / "run")
    run.root.mkdir()
    holder = os.getppid() if alive else 999999999
    run.lock_path.write_text(f"pid={holder}\nhost={socket.gethostname()}\nsince=yesterday\n")
    if alive:
        with pytest.raises(RunLockedError, match=rf"in use by pid {holder} on {socket.gethostname()} \(since "
                                                  r"yesterday\)"):
            with run_lock(run):
                pass
    else:
        with run_lock(run):
            assert f"pid={os.getpid()}" in run.lock_path.read_text()


# --- 2. resuming on changed data
# -------------------------------------------------------------------------------
def test_resume_after_the_data_changed_is_refused_naming_the_file(trained: RunConfig, tap_data: Path) -> None:
    audio = tap_data / "features" / "tap_audio.txt"
    full = audio.read_bytes()
    lines = full.splitlines(keepends=True)
    try:
        audio.write_bytes(b"".join(lines[: len(lines) // 2]))
        with pytest.raises(ValueError, match=r"features/tap_audio.txt changed \(size"):
            train_run(dataclasses.replace(trained, folds=[0, 1]), progress=False)
    finally:
        audio.write_bytes(full)
    assert RunDir(trained.out).trained_units("mosaic") == {0: ["tap"]}
    assert "features/tap_audio.txt" in read_json(RunDir(trained.out).inputs_path)["files"]


# --- 6. resolved paths, the differing setting named, nothing written by a failed command
# ----------------------
def test_relative_and_environment_data_paths_are_the_same_run(trained: RunConfig, tap_data: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tap_data.parent)
    train_run(dataclasses.replace(trained, dataset=DatasetConfig(root=f"./{tap_data.name}")), progress=False)
    monkeypatch.setenv("MOSAIC_DATA", str(tap_data))
    train_run(dataclasses.replace(trained, dataset=DatasetConfig(root=None)), progress=False)
    assert load_run_config(trained.out).dataset.root == str(tap_data.resolve())


def test_other_settings_name_the_differing_setting(trained: RunConfig) -> None:
    with pytest.raises(ValueError, match=r"train.epochs: 1 in the run, 2 now"):
        train_run(dataclasses.replace(trained, train=dataclasses.replace(TINY, epochs=2)), progress=False)


def test_failed_command_leaves_the_folder_usable(tmp_path: Path, tap_data: Path, text_cache: str) -> None:
    out = tmp_path / "run"
    with pytest.raises(FileNotFoundError, match="not found"):
        train_run(_cfg(out, str(tmp_path / "typo"), text_cache), progress=False)
    with pytest.raises(ValueError, match="train.epochs must be at least 1"):
        train_run(_cfg(out, str(tap_data), text_cache, train=dataclasses.replace(TINY, epochs=0)), progress=False)
    assert not (out / "config.json").exists() and not list(out.glob("methods/*/train_config.json"))
    train_run(_cfg(out, str(tap_data), text_cache), progress=False)  # the corrected command is accepted
    assert RunDir(out).has_unit("mosaic", 0, "tap")


@pytest.mark.parametrize("under", [False, True])
def test_out_that_is_a_file_is_a_clear_error(tmp_path: Path, text_cache: str, under: bool) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValueError, match=r"is a file, not a folder"):
        train_run(_cfg(f / "run" if under else f, None, text_cache), progress=False)


# --- 4. nothing non-finite is saved or read as finished
# --------------------------------------------------------
def test_non_finite_representations_are_never_saved(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    with pytest.raises(ValueError, match="fold 0 tap: non-finite representations; not saved"):
        run.save_unit("mosaic", 0, "tap", np.array(["a"]), np.array([1]), np.full((1, 4), np.nan), {}, {})
    assert not run.has_unit("mosaic", 0, "tap")


def test_non_finite_representation_file_is_refused(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    p = run.unit("mosaic", 0, "tap").with_suffix(".npz")
    p.parent.mkdir(parents=True)
    np.savez(p, objects=np.array(["a"]), trials=np.array([1]), reps=np.full((1, 4), np.nan, np.float32))
    with pytest.raises(ValueError, match="non-finite representations"):
        run.load_unit("mosaic", 0, "tap")


def test_corrupt_run_config_names_the_file(tmp_path: Path) -> None:
    (tmp_path / "config.json").write_text(f'{{"run_format": {RUN_FORMAT}, "config": {{"out": "x", '
                                          '"train": {"epochs": "many"}}}')
    with pytest.raises(ValueError, match=r"config.json: train.epochs must be an integer, got 'many'"):
        load_run_config(tmp_path)
    (tmp_path / "config.json").write_text("\x00garbage")
    with pytest.raises(ValueError, match=r"corrupt run config .*config.json"):
        load_run_config(tmp_path)


def test_unit_file_without_the_vectors_asked_for_is_a_corrupt_file(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    p = run.unit("mosaic", 0, "tap").with_suffix(".npz")
    p.parent.mkdir(parents=True)
    np.savez(p, objects=np.array(["a"]), trials=np.array([1]), reps=np.ones((1, 4), np.float32))
    assert run.load_unit("mosaic", 0, "tap")[2].tolist() == [[1.0] * 4]
    with pytest.raises(ValueError, match=r"corrupt representation file .*fold0/tap\.npz: .*fused.*; delete it and "
                                         r"run again to retrain"):
        run.load_unit("mosaic", 0, "tap", "fused")
    with pytest.raises(ValueError, match="unknown unit features 'tokens'; known: unified, fused"):
        run.load_unit("mosaic", 0, "tap", "tokens")


# --- 7. a run of another run format is refused
# ----------------------------------------------------------------
def test_a_fresh_run_records_the_run_format(trained: RunConfig) -> None:
    doc = read_json(RunDir(trained.out).config_path)
    assert RUN_FORMAT == 1 and doc["run_format"] == 1
    assert list(doc) == ["run_format", "config", "versions", "written"]


def _other_format(trained: RunConfig, tmp_path: Path, version: int | None) -> Path:
    """A copy of the trained run whose ``config.json`` has no run format (``version`` None) or
    ``version``."""
    copy = tmp_path / "old"
    shutil.copytree(trained.out, copy)
    doc = read_json(copy / "config.json")
    doc.pop("run_format")
    doc["versions"]["mosaic"] = "0.0.9"
    if version is not None:
        doc["run_format"] = version
    (copy / "config.json").write_text(json.dumps(doc))
    return copy


def _refusal(copy: Path, version: int | None) -> str:
    why = "None (written before runs had one)" if version is None else str(version)
    return re.escape(f"{copy / 'config.json'}: run format version {why}; this mosaic (") + r"[^)]+" + re.escape(
        ") reads run format version 1: train into a new --out, or use the mosaic version that wrote it (0.0.9)")


@pytest.mark.parametrize("version", [None, RUN_FORMAT + 1])
def test_a_run_of_another_format_is_refused_by_load_run_config(trained: RunConfig, tmp_path: Path,
                                                               version: int | None) -> None:
    copy = _other_format(trained, tmp_path, version)
    with pytest.raises(RunFormatError, match=_refusal(copy, version)):
        load_run_config(copy)


@pytest.mark.parametrize("version", [None, RUN_FORMAT + 1])
def test_a_run_of_another_format_is_refused_by_evaluate(trained: RunConfig, tmp_path: Path, version: int | None,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    copy = _other_format(trained, tmp_path, version)
    assert main(["evaluate", "category", "--run", str(copy)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("mosaic: error: ")
    assert re.fullmatch(_refusal(copy, version), err[-1].removeprefix("mosaic: error: "))
    assert not (copy / "results").exists()


@pytest.mark.parametrize("version", [None, RUN_FORMAT + 1])
def test_resuming_a_run_of_another_format_is_refused_before_anything_is_written(
        trained: RunConfig, tmp_path: Path, version: int | None) -> None:
    copy = _other_format(trained, tmp_path, version)
    before = {p.relative_to(copy): p.read_bytes() for p in sorted(copy.rglob("*")) if p.is_file()}
    with pytest.raises(RunFormatError, match=_refusal(copy, version)):
        train_run(dataclasses.replace(trained, out=str(copy), folds=[0, 1]), progress=False)
    assert {p.relative_to(copy): p.read_bytes() for p in sorted(copy.rglob("*")) if p.is_file()} == before


# --- nothing written outside the run
# ---------------------------------------------------------------------------
def _save(run: RunDir, method: str, behavior: str) -> None:
    import torch

    from mosaic.records import UnitInfo

    info = UnitInfo((), {}, {}, {}, (), (), (), None, 1.0)
    run.save_unit(method, 0, behavior, np.array(["a"]), np.array([1]), np.ones((1, 4)), {"w": torch.zeros(2)}, info)


@pytest.mark.parametrize("behavior", ["../../x", "L/../../../victim/evil", "..", "a\x00b", "tap "])
def test_a_unit_named_as_a_path_is_refused_and_nothing_is_written(tmp_path: Path, behavior: str) -> None:
    run = RunDir(tmp_path / "run")
    with pytest.raises(ValueError, match=r"unsafe behavior name"):
        _save(run, "mosaic", behavior)
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


def test_a_method_named_as_a_path_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unsafe method name '\.\.'"):
        RunDir(tmp_path).method_dir("..")
    assert RunDir(tmp_path).method_dir("mosaic-w/o-sa") == tmp_path / "methods" / "mosaic-w_o-sa"


def test_a_run_folder_linked_outside_the_run_is_refused_naming_it(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    (tmp_path / "victim").mkdir()
    (run.root / "methods" / "mosaic").mkdir(parents=True)
    (run.root / "methods" / "mosaic" / "fold0").symlink_to(tmp_path / "victim")
    with pytest.raises(ValueError, match=r"fold0/tap resolves to .*victim/tap, outside the run directory"):
        _save(run, "mosaic", "tap")
    assert list((tmp_path / "victim").iterdir()) == []


def test_a_run_catalog_with_an_unsafe_name_is_refused_naming_the_file(tmp_path: Path) -> None:
    from mosaic.catalog import load_catalog
    from mosaic.io import write_json

    doc = load_catalog().subset(["ball_blue", "ball_base"]).to_json()
    run = RunDir(tmp_path)
    for key, bad in [("behaviors", {"../../x": "tap"}), ("objects", {"a/b": doc["objects"]["ball_blue"]})]:
        write_json(run.catalog_path, {**doc, key: bad})
        with pytest.raises(ValueError, match=rf"{run.catalog_path}: catalog: {key}: unsafe"):
            run.catalog()


def test_config_json_records_every_fusion_the_run_holds(tmp_path: Path, tap_data: Path, text_cache: str) -> None:
    """After ``train --fusion concat`` into a run holding attention models, ``config.json`` recorded
    only ``[concat]``: it records the union, in the registry's order, whatever order the fusions
    were trained in."""
    cfg = _cfg(tmp_path / "run", str(tap_data), text_cache, fusions=["concat"])
    train_run(cfg, progress=False)
    assert load_run_config(cfg.out).fusions == ["concat"]
    train_run(dataclasses.replace(cfg, fusions=["attention"]), progress=False)
    assert load_run_config(cfg.out).fusions == ["attention", "concat"]
    train_run(dataclasses.replace(cfg, fusions=["concat"]), progress=False)  # nothing to train: still both
    assert load_run_config(cfg.out).fusions == ["attention", "concat"]
    assert set(RunDir(cfg.out).methods()) == {"mosaic", "mosaic-w/o-sa"}


def test_plotting_a_run_of_another_format_is_refused(trained: RunConfig, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    import mosaic

    copy = _other_format(trained, tmp_path, None)
    assert main(["plot", "latent", str(copy), "--behavior", trained.behaviors[0]]) == 2
    assert re.fullmatch(_refusal(copy, None), capsys.readouterr().err.strip().removeprefix("mosaic: error: "))
    assert mosaic.RunFormatError is RunFormatError  # the public API names it
