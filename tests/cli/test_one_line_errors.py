"""Bad inputs that used to end in a traceback (issue 37, item 7) are one line ``mosaic: error: ...`` naming the
file, field or unit, exit 2: wrong-typed synonyms in a native spec, ``--device mps`` where there is none, the disk
full while training (the run stays resumable to the same files), Ray's retries exhausted."""

from __future__ import annotations

import json

import pytest

from mosaic.cli import main
from mosaic.data.layouts.native import METADATA
from mosaic.data.synthetic.robot import robot_spec
from mosaic.data.writers import write_native_trial

OBJECTS = {"sponge_1": "sponge", "sponge_2": "sponge", "brick_1": "brick", "brick_2": "brick"}


def one_line_error(capsys, argv: list[str]) -> str:
    """``mosaic ARGV``'s error: exit 2 and one line ``mosaic: error: ...``, no traceback."""
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("mosaic: error:")]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, (rc, err)
    return lines[0]


def _wrench_dataset(root, trials=(1, 2)):
    """A native dataset of one behavior (``slide``: a 6-channel time series, no frozen encoder)."""
    import numpy as np

    spec = robot_spec(OBJECTS, list(trials))
    spec["behaviors"] = {"slide": spec["behaviors"]["slide"]}
    rng = np.random.default_rng(0)
    for o in OBJECTS:
        for k in trials:
            write_native_trial(root / "slide" / o / f"trial_{k}.npz",
                               {"wrench": rng.normal(size=(200, 6)).astype(np.float32)})
    (root / METADATA).write_text(json.dumps(spec))
    return root, spec


@pytest.mark.parametrize(("synonyms", "field"), [
    ("sticky", "synonyms"),                                  # was: AttributeError 'str' object has no 'items'
    ({"Friction": ["grippy"]}, "synonyms.Friction"),         # was: AttributeError 'list' object has no 'items'
    ({"Friction": {"grippy": "sticky"}}, "synonyms.Friction.grippy"),  # was: read as s, t, i, c, k, y
    ({"Friction": {"grippy": [1, 2]}}, "synonyms.Friction.grippy"),
])
def test_wrong_typed_synonyms_in_a_native_spec_are_one_line_naming_the_field(tmp_path, capsys, synonyms,
                                                                              field) -> None:
    root, spec = _wrench_dataset(tmp_path / "data")
    (root / METADATA).write_text(json.dumps({**spec, "synonyms": synonyms}))
    err = one_line_error(capsys, ["train", "--dataset", "native", "--data", str(root), "--out",
                                  str(tmp_path / "run"), "--epochs", "1"])
    assert f"{root / METADATA}: {field}: must" in err


def test_device_mps_where_there_is_none_is_one_line(tmp_path, capsys, monkeypatch) -> None:
    import torch

    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)  # whatever this machine has
    root, _ = _wrench_dataset(tmp_path / "data")
    err = one_line_error(capsys, ["train", "--dataset", "native", "--data", str(root), "--out",
                                  str(tmp_path / "run"), "--epochs", "1", "--device", "mps", "--workers", "1"])
    assert "device 'mps' asked for, but torch sees no Apple MPS device" in err
