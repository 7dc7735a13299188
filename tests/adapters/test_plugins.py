"""Plugins from outside the package: a lab's installed distribution (a ``*.dist-info`` folder with
``entry_points.txt`` on ``sys.path``: how importlib.metadata finds installed distributions) adds a
dataset layout, the frozen encoders and a fusion; the CLI trains on it (``--dataset lab``),
exports, checks its data, and ``Model.embed`` reads new objects in its layout, each in a fresh
process that knows the plugin only through its entry points. A broken entry point is an error
naming the distribution and the entry point."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.registry import FUSIONS, Registry, RegistryError

TESTS = Path(__file__).resolve().parents[1]
SRC = TESTS.parent / "src"

LAB_LAYOUT = '''
"""A lab's own layout: the native trials, described by lab.json instead of mosaic_dataset.json."""
from pathlib import Path

import mosaic
from mosaic.data.layouts.native import NativeDataset, discover_metadata
from mosaic.data.layouts.spec import load_spec_json, spec_catalog


def _open(root, catalog=None):
    meta = load_spec_json(Path(root) / "lab.json")
    return NativeDataset(root, catalog or spec_catalog(Path(root) / "lab.json", meta), metadata=meta)


def _catalog(config):
    from mosaic.paths import resolve_data_dir

    root = resolve_data_dir(config.root)
    return spec_catalog(root / "lab.json", load_spec_json(root / "lab.json"))


def _new_objects(root, spec):
    meta = discover_metadata(root, spec)
    return NativeDataset(root, spec_catalog(Path(root) / "lab.json", meta, splits=False), metadata=meta)


LAYOUT = mosaic.recordings_layout("lab", _open, _catalog, _new_objects)
'''


def _distribution(site: Path, name: str, entry_points: str) -> None:
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))


@pytest.fixture(scope="module")
def lab(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("plugin")
    site = tmp / "site"
    (site / "lab_plugin").mkdir(parents=True)
    (site / "lab_plugin" / "__init__.py").write_text(LAB_LAYOUT)
    _distribution(site, "lab-plugin", """
        [mosaic.layouts]
        lab = lab_plugin:LAYOUT
        [mosaic.frozen_encoders]
        raw-fake-vision = fakes:FakeVision
        [mosaic.fusions]
        lab-concat = mosaic.models.fusion:ConcatFusion
        """)
    _distribution(site, "broken-plugin", """
        [mosaic.layouts]
        broken = lab_plugin_gone:LAYOUT
        """)
    data = write_robot_dataset(tmp / "data", objects_per_category=3, trials=2, vision_encoder="raw-fake-vision")
    (data / "mosaic_dataset.json").rename(data / "lab.json")
    other = write_robot_dataset(tmp / "other", objects_per_category=1, trials=1, seed=5, vision_encoder="x")
    new = tmp / "new"
    for b in ("squeeze", "slide"):
        shutil.copytree(other / b / "sponge_1", new / b / "sponge_new")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), str(TESTS), str(site)]),
           "MOSAIC_CACHE": str(tmp / "cache")}
    return {"tmp": tmp, "data": data, "new": new, "env": env}


def mosaic(lab, *argv, code: str | None = None) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", code] if code else [sys.executable, "-m", "mosaic", *map(str, argv)]
    return subprocess.run(cmd, env=lab["env"], capture_output=True, text=True, timeout=300)


def test_a_plugin_layout_trains_exports_checks_and_embeds_through_the_cli(lab) -> None:
    run, model = lab["tmp"] / "run", lab["tmp"] / "model"
    r = mosaic(lab, "data", "check", "--dataset", "lab", "--data", lab["data"])
    assert r.returncode == 0 and "totals: 48 of 48 trials usable" in r.stdout, r.stderr[-2000:]
    r = mosaic(lab, "train", "--dataset", "lab", "--data", lab["data"], "--out", run, "--epochs", 2, "--folds", 0,
               "--fusion", "lab-concat", "--dim", 16, "--descriptions", 2, "--commands-per-fold", 5, "--workers", 1,
               "--set", "train.model.encoder_options={wrench: {width: 4}}")
    assert r.returncode == 0, r.stderr[-3000:]
    r = mosaic(lab, "export", run, "--out", model)
    assert r.returncode == 0, r.stderr[-3000:]
    bundle = json.loads((model / "bundle.json").read_text())
    assert bundle["recordings"]["layout"] == "lab" and bundle["method"] == "mosaic-lab-concat"
    r = mosaic(lab, code=f"import mosaic, json; m = mosaic.load_model({str(model)!r}); "
                         f"e = m.embed({str(lab['new'])!r}, cache_dir={str(lab['tmp'] / 'c')!r}); "
                         "print(json.dumps({b: [sorted(set(x.objects.tolist())), list(x.vectors.shape)] "
                         "for b, x in e.items()}))")
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert sorted(out) == ["slide", "squeeze"] and all(v[0] == ["sponge_new"] and v[1][0] == 1
                                                       for v in out.values()), out


def test_a_broken_entry_point_names_its_distribution_and_entry_point(lab) -> None:
    r = mosaic(lab, "data", "check", "--dataset", "broken", "--data", lab["data"])
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "'broken' = 'lab_plugin_gone:LAYOUT'" in r.stderr and "'broken-plugin'" in r.stderr, r.stderr[-2000:]


def test_entry_points_load_lazily_on_first_use(monkeypatch) -> None:
    from importlib import metadata

    seen = []

    def entry_points(group):
        seen.append(group)
        return [metadata.EntryPoint("meanpool", "json:dumps", group)]
    monkeypatch.setattr(metadata, "entry_points", entry_points)
    r = Registry("fusion", "mosaic.fusions")
    assert seen == []  # nothing looked up until the registry is consulted
    assert r.names() == ["meanpool"] and seen == ["mosaic.fusions"]
    assert r.get("meanpool") is json.dumps and "entry point 'meanpool'" in r.origin("meanpool")
    r.names()
    assert seen == ["mosaic.fusions"]  # once
    assert "attention" in FUSIONS and FUSIONS.origin("attention") == "mosaic"
    with pytest.raises(RegistryError, match="unknown fusion"):
        r.get("nope")


def test_a_bundle_of_a_layout_this_mosaic_lacks_names_it(tmp_path) -> None:
    from mosaic.artifacts import ModelFormatError
    from mosaic.artifacts.model import _new_objects

    with pytest.raises(ModelFormatError, match=r"bundle.json: the model was trained on the 'lab' layout, which this "
                                               r"mosaic does not have \(is the plugin that adds it installed\?\)"):
        _new_objects(tmp_path, {"layout": "lab", "modalities": {}}, tmp_path / "bundle.json")
    with pytest.raises(ModelFormatError, match="the features layout reads no folder of new objects"):
        _new_objects(tmp_path, {"layout": "features"}, tmp_path / "bundle.json")
    with pytest.raises(ModelFormatError, match="recordings must be a mapping naming its layout"):
        _new_objects(tmp_path, {"layout": ["x"]}, tmp_path / "bundle.json")


def test_a_layout_entry_that_is_no_layout_names_where_it_comes_from(register) -> None:
    from mosaic.data.loading import get_layout, open_recordings
    from mosaic.registry import LAYOUTS

    register(LAYOUTS, "not-a-layout", object())
    with pytest.raises(RegistryError, match="dataset layout 'not-a-layout' from mosaic is a object, not a "
                                            "mosaic.Layout"):
        open_recordings("not-a-layout", "/anywhere")
    assert get_layout("hdf5").new_objects is not None and get_layout("features").recordings is None
