"""``mosaic demo`` end to end on the smallest setting (fake frozen encoders, one fold, one
epoch)."""

from __future__ import annotations

import json
import tempfile

import pytest

from mosaic.cli import main

pytestmark = pytest.mark.usefixtures("fake_encoders")


def test_demo_runs_the_whole_raw_pipeline(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    rc = main(["demo", "--out", str(out), "--vision-encoder", "raw-fake-vision", "--audio-encoder", "raw-fake-audio",
               "--objects", "10", "--behaviors", "look,tap", "--epochs", "1", "--folds", "0", "--commands", "2",
               "--descriptions", "3", "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    tables = (out / "tables.md").read_text()
    assert res["run"] == str(out) and tables.startswith("## Table I")
    assert "(paper)" not in tables and "(ours)" in tables  # synthetic data: no CY101 numbers beside it
    cat = {(r["method"], r["behavior"], r["probe"]) for r in res["category"]}
    assert {("mosaic", "look", "mlp"), ("mosaic-w/o-sa", "tap", "linear"), ("mosaic", "all", "mlp")} <= cat
    levels = {r["level"] for r in res["fetch"]}
    assert "L2" in levels and all(not lv.endswith(".yaml") for lv in levels)
    assert {r["condition"] for r in res["fetch"]} == {"look", "interactive", "all"}
    config = json.loads((out / "config.json").read_text())["config"]
    assert config["dataset"]["layout"] == "binary" and config["dataset"]["vision_encoder"] == "raw-fake-vision"
    assert not list(scratch.glob("mosaic-demo-*"))  # the synthetic data and its feature cache are removed
