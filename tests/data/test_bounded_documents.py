"""Every YAML/JSON file mosaic reads goes through one bounded reader (``mosaic.io.read_yaml`` /
``read_json``): alias bombs, oversized and deeply nested files are one-line errors naming the file,
never a MemoryError or a RecursionError."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from bounded import run_capped

from mosaic.io import DocumentError, InvalidJSONError, read_json, read_yaml


def alias_bomb(levels: int = 9) -> str:
    """A few hundred bytes of YAML: a flow list whose last item expands to 9**levels strings."""
    items = ['&a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    items += [f"&a{i} [{','.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels)]
    return f"[{', '.join(items)}]"


def _refused_capped(call: str, path: Path, use: str) -> str:
    """Run ``call`` (a statement reading ``path``, ``use`` with an alias bomb) in a child of 1 GiB;
    its output."""
    path.write_text(use.format(bomb=alias_bomb()) + "\n")
    assert path.stat().st_size < 500
    t0 = time.perf_counter()
    r = run_capped(f"""
        import sys
        from pathlib import Path
        path = Path({str(path)!r})
        try:
            {call}
        except ValueError as e:
            print("ERROR", e)
        """, timeout=60)
    assert time.perf_counter() - t0 < 60
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def test_a_yaml_alias_bomb_config_is_refused_at_once(tmp_path: Path) -> None:
    out = _refused_capped("from mosaic.config import load_config; load_config(path)", tmp_path / "bomb.yaml",
                          "folds: {bomb}")
    assert "cannot parse config file" in out and "more than 1000000 YAML nodes once its aliases are expanded" in out


def test_a_yaml_alias_bomb_splits_file_is_refused_at_once(tmp_path: Path) -> None:
    out = _refused_capped("from mosaic.catalog import load_catalog, read_splits_file; "
                          "read_splits_file(path, load_catalog())", tmp_path / "splits.yaml",
                          "fold_0: {{train: {bomb}, test: [cup_blue]}}")
    assert "splits.yaml: cannot read the splits file" in out and "more than 1000000 YAML nodes" in out


def test_a_recursive_alias_is_refused(tmp_path: Path) -> None:
    (tmp_path / "loop.yaml").write_text("a: &a [1, *a]\n")
    with pytest.raises(DocumentError, match="loop.yaml: refused: more than"):
        read_yaml(tmp_path / "loop.yaml")


def test_a_repeated_key_anywhere_in_a_yaml_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "c.yaml").write_text("train:\n  epochs: 3\n  epochs: 4\n")
    with pytest.raises(DocumentError, match=r"c.yaml: key 'epochs' appears twice"):
        read_yaml(tmp_path / "c.yaml")


def test_deeply_nested_json_is_a_one_line_error_naming_the_file(tmp_path: Path) -> None:
    from mosaic.config import load_config
    from mosaic.data.layouts.spec import SpecError, load_spec_json

    deep = tmp_path / "config.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InvalidJSONError, match=r"config.json is not valid JSON \(nested too deeply\)"):
        read_json(deep)
    with pytest.raises(ValueError, match="cannot parse config file .*nested too deeply"):
        load_config(deep)
    with pytest.raises(SpecError, match=r"config.json: not valid JSON \(nested too deeply\)"):
        load_spec_json(deep)
    (tmp_path / "deep.yaml").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(DocumentError, match="deep.yaml: not valid YAML"):
        read_yaml(tmp_path / "deep.yaml")


def test_a_document_over_the_size_cap_is_refused_unread(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mosaic.io

    monkeypatch.setattr(mosaic.io, "MAX_DOCUMENT_BYTES", 100)
    monkeypatch.setattr(mosaic.io, "MAX_YAML_BYTES", 100)
    (tmp_path / "big.json").write_text(json.dumps(["x" * 200]))
    with pytest.raises(InvalidJSONError, match=r"big.json is not valid JSON \(refused: 204 bytes \(at most 100\)\)"):
        read_json(tmp_path / "big.json")
    (tmp_path / "big.yaml").write_text("a: " + "x" * 200)
    with pytest.raises(DocumentError, match=r"big.yaml: refused: 203 bytes"):
        read_yaml(tmp_path / "big.yaml")


def test_a_yaml_value_that_cannot_be_built_names_the_file(tmp_path: Path) -> None:
    (tmp_path / "c.yaml").write_text("a: 2020-13-45\n")
    with pytest.raises(DocumentError, match=r"c.yaml: not valid YAML \(month must be in 1..12\)"):
        read_yaml(tmp_path / "c.yaml")
