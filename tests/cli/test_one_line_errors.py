"""Bad inputs that used to end in a traceback (issue 37, item 7) are one line ``mosaic: error: ...``
naming the file, field or unit, exit 2: wrong-typed synonyms in a native spec, ``--device mps``
where there is none, the disk full while training (the run stays resumable to the same files), Ray's
retries exhausted."""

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


def _unit_files(run) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted((run / "methods").rglob("fold*/*"))}


def _full_disk_errors():
    import errno

    from safetensors import SafetensorError

    return {"OSError": OSError(errno.ENOSPC, "No space left on device"),  # what a plain write raises
            # what safetensors raised on a full disk: its own error, not an OSError (it used to be a
            # traceback)
            "SafetensorError": SafetensorError('Error while serializing: IoError(Os { code: 28, kind: StorageFull, '
                                               'message: "No space left on device" })')}


@pytest.mark.parametrize("error", ["OSError", "SafetensorError"])
def test_disk_full_while_training_is_one_line_and_the_run_resumes_to_the_same_files(tmp_path, capsys, monkeypatch,
                                                                                    error) -> None:
    """The disk fills while the second unit's weights are written (``RunDir.save_unit``): one line
    naming the unit and the file, exit 2; the first unit stays saved, nothing half-written is left,
    and running the same command again gives unit files byte for byte those of a run the disk never
    stopped."""
    import safetensors.torch

    root, _ = _wrench_dataset(tmp_path / "data")

    def train(out) -> int:
        return main(["train", "--dataset", "native", "--data", str(root), "--out", str(out), "--epochs", "2",
                     "--folds", "0,1", "--fusion", "attention", "--dim", "16", "--descriptions", "2",
                     "--workers", "1"])

    assert train(tmp_path / "undisturbed") == 0
    undisturbed = _unit_files(tmp_path / "undisturbed")
    assert len(undisturbed) == 6  # npz, safetensors, json of slide in folds 0 and 1

    real, calls = safetensors.torch.save_file, []

    def full_at_the_second(*a, **k):
        calls.append(a[1])
        if len(calls) == 2:
            raise _full_disk_errors()[error]
        return real(*a, **k)

    monkeypatch.setattr(safetensors.torch, "save_file", full_at_the_second)
    run = tmp_path / "run"
    err = one_line_error(capsys, ["train", "--dataset", "native", "--data", str(root), "--out", str(run),
                                  "--epochs", "2", "--folds", "0,1", "--fusion", "attention", "--dim", "16",
                                  "--descriptions", "2", "--workers", "1"])
    assert "cannot save the trained unit mosaic fold" in err and "No space left on device" in err
    assert "slide.safetensors" in err and "run the same command again to resume" in err
    saved = _unit_files(run)
    assert len(saved) == 3 and all(undisturbed[f] == b for f, b in saved.items())  # the first unit, whole
    assert not [p for p in run.rglob("*.tmp")]  # nothing half-written
    monkeypatch.undo()
    assert train(run) == 0
    assert _unit_files(run) == undisturbed


def _always_dies(*args):
    """Kills its worker process every time (a node lost again and again)."""
    import os

    os._exit(1)


def test_ray_retries_exhausted_are_one_line_naming_the_unit(tmp_path, capsys, monkeypatch) -> None:
    """A training unit whose Ray worker dies on every try: after the retries, one line naming the
    unit (method, fold, behavior) and the way on, exit 2 (was ray's WorkerCrashedError
    traceback)."""
    import sys

    ray = pytest.importorskip("ray")

    import mosaic.engines
    import mosaic.pipeline

    # the workers cannot import this test module: its functions travel by value
    pytest.importorskip("ray.cloudpickle").register_pickle_by_value(sys.modules[__name__])
    monkeypatch.setattr(mosaic.engines, "MAX_RETRIES", 1)  # two deaths are enough to tell
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        monkeypatch.setattr(mosaic.pipeline, "train_unit", _always_dies)
        root, _ = _wrench_dataset(tmp_path / "data")
        err = one_line_error(capsys, ["train", "--dataset", "native", "--data", str(root), "--out",
                                      str(tmp_path / "run"), "--epochs", "1", "--folds", "0", "--fusion",
                                      "attention", "--engine", "ray", "--device", "cpu"])
        assert "mosaic: error: mosaic fold 0 slide: its Ray worker was lost 2 times (WorkerCrashedError" in err
        assert "run the same command again to resume" in err

        from mosaic.engines import RayEngine, WorkerLostError

        class Unit:
            def describe(self) -> str:
                return "mosaic fold 3 squeeze"

        with pytest.raises(WorkerLostError, match=r"^mosaic fold 3 squeeze: its Ray worker was lost 2 times "
                                                  r"\(WorkerCrashedError"):
            list(RayEngine().map(_always_dies, [(Unit(),)]))
        with pytest.raises(WorkerLostError, match=r"^_always_dies \(call 1\): its Ray worker was lost"):
            list(RayEngine().map(_always_dies, [(1,)]))
    finally:
        ray.shutdown()


def test_a_yaml_alias_bomb_splits_file_is_one_line_from_train(tmp_path) -> None:
    """A native dataset whose ``splits.file`` is a 456-byte alias bomb (a MemoryError after 36 s,
    once): ``train`` refuses it at once, one line naming the file, in a child whose memory is capped
    (a bound that does not hold fails there)."""
    from bounded import run_capped

    root, spec = _wrench_dataset(tmp_path / "data")
    bomb = ['&a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']  # 9**9 strings once expanded
    bomb += [f"&a{i} [{','.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    (root / "splits.yaml").write_text(f"fold_0: {{train: [{', '.join(bomb)}], test: [sponge_1]}}\n")
    assert (root / "splits.yaml").stat().st_size < 500
    (root / METADATA).write_text(json.dumps({**spec, "splits": {"file": "splits.yaml"}}))
    r = run_capped(f"""
        import sys
        from mosaic.cli import main
        sys.exit(main(["train", "--dataset", "native", "--data", {str(root)!r}, "--out", {str(tmp_path / "run")!r},
                       "--epochs", "1"]))
        """, memory=6 << 30, timeout=120)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("mosaic: error:")]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert "splits.yaml" in lines[0] and "more than 1000000 YAML nodes" in lines[0]
