"""Where data and caches live (``mosaic.paths``) and atomic writes (``mosaic.io``)."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from mosaic.io import InvalidJSONError, atomic_path, read_json, write_json, write_text
from mosaic.paths import (
    DataMissingError,
    default_data_dir,
    how_to_get_data,
    require_features_dir,
    resolve_data_dir,
    user_cache_dir,
)

# ---- paths
# --------------------------------------------------------------------------------------------------


def test_cache_dir_precedence(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("MOSAIC_CACHE", str(tmp_path / "mc"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert user_cache_dir() == tmp_path / "mc"
    monkeypatch.delenv("MOSAIC_CACHE")
    assert user_cache_dir() == tmp_path / "xdg" / "mosaic"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache_dir() == tmp_path / "home" / ".cache" / "mosaic"
    assert default_data_dir() == tmp_path / "home" / ".cache" / "mosaic" / "data" / "cy101"


def test_data_dir_precedence(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("MOSAIC_CACHE", str(tmp_path / "mc"))
    monkeypatch.setenv("MOSAIC_DATA", str(tmp_path / "env"))
    assert resolve_data_dir(tmp_path / "arg") == tmp_path / "arg"
    assert resolve_data_dir(str(tmp_path / "arg")) == tmp_path / "arg"
    assert resolve_data_dir() == tmp_path / "env"
    monkeypatch.delenv("MOSAIC_DATA")
    assert resolve_data_dir() == tmp_path / "mc" / "data" / "cy101"


def test_require_features_dir(real_data: Path, tmp_path: Path) -> None:
    assert require_features_dir(real_data) == real_data / "features"
    with pytest.raises(DataMissingError) as e:
        require_features_dir(tmp_path)
    assert str(e.value) == how_to_get_data(tmp_path)
    assert f"mosaic data download --dest {tmp_path}" in str(e.value)


# ---- atomic writes
# ------------------------------------------------------------------------------------------


def test_write_text_and_json_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "dir" / "r.json"
    write_json(path, {"a": np.int64(3), "b": np.float32(0.5), "c": np.arange(3), "p": Path("/x"), "s": "é"})
    assert read_json(path) == {"a": 3, "b": 0.5, "c": [0, 1, 2], "p": "/x", "s": "é"}
    assert path.read_text(encoding="utf-8").endswith("\n")
    write_text(path, "second")
    assert path.read_text() == "second"
    assert sorted(p.name for p in path.parent.iterdir()) == ["r.json"]  # no temporary files left
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        write_json(tmp_path / "bad.json", {"x": object()})
    assert not (tmp_path / "bad.json").exists()


def test_a_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "keep.txt"
    path.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_new_files_get_the_usual_mode(tmp_path: Path) -> None:
    """A result written atomically is as readable as one written with ``open`` (mkstemp alone gives
    0600)."""
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "new.txt", "x")
        (tmp_path / "plain.txt").write_text("x")
    finally:
        os.umask(old)
    mode = stat.S_IMODE((tmp_path / "new.txt").stat().st_mode)
    assert mode == stat.S_IMODE((tmp_path / "plain.txt").stat().st_mode) == 0o644


def test_existing_files_keep_their_mode(tmp_path: Path) -> None:
    path = tmp_path / "shared.json"
    path.write_text("{}")
    path.chmod(0o664)
    write_json(path, {"k": 1})
    assert stat.S_IMODE(path.stat().st_mode) == 0o664
    assert json.loads(path.read_text()) == {"k": 1}


def test_a_file_that_is_not_json_is_an_error_naming_it(tmp_path: Path) -> None:
    from mosaic.rundir import RunDir

    write_json(tmp_path / "results" / "fetch.json", [{"target": 1.0}])
    whole = (tmp_path / "results" / "fetch.json").read_bytes()
    (tmp_path / "results" / "fetch.json").write_bytes(whole[: len(whole) // 2])  # a truncated copy, say
    with pytest.raises(InvalidJSONError, match=r"results/fetch\.json is not valid JSON \(.*line") as e:
        RunDir(tmp_path).read_rows("fetch")
    assert isinstance(e.value, ValueError) and e.value.path == tmp_path / "results" / "fetch.json"
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InvalidJSONError, match="binary.json is not valid JSON"):
        read_json(tmp_path / "binary.json")
