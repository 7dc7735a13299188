"""Bad input on the command line: one line ``mosaic: error: ...``, exit 2, nothing written to the
run."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from mosaic.cli import main

TINY = ["--behaviors", "tap", "--folds", "0", "--epochs", "1", "--dim", "16", "--descriptions", "2"]


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    rc = main(list(argv))
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()  # progress lines (e.g. the load summary) may come before the error
    assert lines[-1].startswith("mosaic: error:") and "Traceback" not in err
    assert sum("mosaic: error:" in ln for ln in lines) == 1
    return lines[-1]


@pytest.mark.parametrize(("flags", "message"), [
    (["--lr", "inf"], "train.lr must be a finite number, got inf"),
    (["--epochs", "0"], "train.epochs must be at least 1, got 0"),
    (["--batch-size", "0"], "train.batch_size must be at least 1, got 0"),
    (["--batch-size", "-1"], "train.batch_size must be at least 1, got -1"),
    (["--dim", "0"], "train.model.dim must be in 1..4096, got 0"),
    (["--dim", "-1"], "train.model.dim must be in 1..4096, got -1"),
    (["--holdout", "9"], "train.holdout_per_category must be in 0..3, got 9"),
    (["--behaviors", ","], "behaviors must be a non-empty list"),
    (["--seed", "-1"], "train.seed must be in 0..4294967295, got -1"),
    (["--descriptions", "0"], "train.n_descriptions must be in 1..1000, got 0"),
])
def test_out_of_range_option_is_refused_before_anything_is_written(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, real_data: Path, flags: list[str], message: str) -> None:
    out = tmp_path / "run"
    err = _error(capsys, "train", "--data", str(real_data), "--out", str(out), *TINY, *flags)
    assert message in err
    assert not (out / "config.json").exists()


@pytest.mark.parametrize("under", [False, True])
def test_out_that_is_a_file(capsys: pytest.CaptureFixture[str], tmp_path: Path, real_data: Path, under: bool) -> None:
    f = tmp_path / "f"
    f.write_text("")
    err = _error(capsys, "train", "--data", str(real_data), "--out", str(f / "run" if under else f), *TINY)
    assert f"{f} is a file" in err


def test_commands_generate_out_dir(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    err = _error(capsys, "commands", "generate", "--level", "1", "--out", str(tmp_path))
    assert str(tmp_path) in err


def test_mosaic_cache_that_is_a_file(capsys: pytest.CaptureFixture[str], tmp_path: Path, real_data: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    cache = tmp_path / "cache"
    cache.write_text("")
    monkeypatch.setenv("MOSAIC_CACHE", str(cache))
    err = _error(capsys, "train", "--data", str(real_data), "--out", str(tmp_path / "run"), *TINY)
    assert "cannot be created" in err and "MOSAIC_CACHE" in err


def test_corrupt_text_cache_is_rebuilt_and_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mosaic.text.cache import TextEmbeddingCache, cache_file_name

    (tmp_path / cache_file_name("enc")).write_bytes(b"not a database" * 100)
    cache = TextEmbeddingCache(tmp_path, "enc", 4)
    assert len(cache) == 0
    assert "was corrupt" in capsys.readouterr().err
    assert (tmp_path / (cache_file_name("enc") + ".corrupt")).exists()
    sqlite3.connect(cache.path).execute("SELECT COUNT(*) FROM emb")
