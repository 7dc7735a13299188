"""The restricted unpickler admits numpy arrays and plain containers and runs nothing else."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from mosaic.data.layouts.unpickle import (
    CorruptPickleError,
    UnsafePickleError,
    safe_load,
    safe_load_array,
    safe_loads,
)


class _Boom:
    """Unpickling this would run ``os.system`` and create a marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _Eval:
    def __reduce__(self):
        return (eval, ("__import__('os').getcwd()",))


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_numpy_arrays_and_containers_round_trip(protocol):
    obj = {
        "vision": np.arange(2 * 3 * 4 * 3, dtype=np.uint8).reshape(2, 3, 4, 3),
        "audio": np.linspace(-1, 1, 7, dtype=np.float32),
        "haptic": np.arange(14, dtype=">f8").reshape(7, 2).T,  # non-native byte order, non-contiguous
        "meta": {"avg_frames": np.float64(12.5), "shape": (240, 320, 3), "trials": ["trial-0", "trial-1"]},
        "ids": {"ball": np.int64(3)},
        "set": {1, 2},
        "bytes": b"\x00\xff",
    }
    back = safe_loads(pickle.dumps(obj, protocol=protocol))
    np.testing.assert_array_equal(back["vision"], obj["vision"])
    assert back["vision"].dtype == np.uint8
    np.testing.assert_array_equal(back["haptic"], obj["haptic"])
    assert back["meta"]["avg_frames"] == 12.5 and back["meta"]["shape"] == (240, 320, 3)
    assert back["ids"]["ball"] == 3 and back["set"] == {1, 2} and back["bytes"] == b"\x00\xff"


def test_malicious_pickle_runs_no_code_and_names_file_and_global(tmp_path):
    marker = tmp_path / "pwned"
    bad = tmp_path / "vision.bin"
    bad.write_bytes(pickle.dumps(_Boom(marker)))
    with pytest.raises(UnsafePickleError) as err:
        safe_load(bad)
    assert not marker.exists()
    msg = str(err.value)
    assert str(bad) in msg
    assert "system" in err.value.refused and err.value.refused.split(".")[0] in ("posix", "nt", "os")
    # the same bytes through plain pickle really would have run the command
    pickle.loads(bad.read_bytes())
    assert marker.exists()


def test_malicious_pickle_nested_inside_a_dict_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    with pytest.raises(UnsafePickleError):
        safe_loads(pickle.dumps({"ok": np.zeros(3), "bad": [_Boom(marker)]}))
    assert not marker.exists()


def test_builtins_eval_and_foreign_classes_are_refused():
    with pytest.raises(UnsafePickleError, match="builtins.eval"):
        safe_loads(pickle.dumps(_Eval()))
    with pytest.raises(UnsafePickleError, match="pathlib"):
        safe_loads(pickle.dumps(Path("/etc")))


def test_codecs_encode_only_for_latin1():
    ok = safe_loads(pickle.dumps(np.arange(3, dtype=np.int16), protocol=2))
    np.testing.assert_array_equal(ok, [0, 1, 2])
    evil = b"c_codecs\nencode\n(Vabc\nVrot13\ntR."
    with pytest.raises(CorruptPickleError, match="rot13"):
        safe_loads(evil)


def test_garbage_and_truncated_pickles_are_corrupt_not_crashes(tmp_path):
    with pytest.raises(CorruptPickleError):
        safe_loads(b"this is not a pickle")
    data = pickle.dumps(np.zeros((10, 10)))
    p = tmp_path / "audio.bin"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptPickleError, match="audio.bin"):
        safe_load(p)


def test_safe_load_array_refuses_non_arrays_and_object_arrays(tmp_path):
    p = tmp_path / "haptic.bin"
    p.write_bytes(pickle.dumps({"not": "an array"}))
    with pytest.raises(CorruptPickleError, match="expected a numpy array"):
        safe_load_array(p)
    p.write_bytes(pickle.dumps(np.array(["a", "b"])))
    with pytest.raises(CorruptPickleError, match="numeric"):
        safe_load_array(p)
    p.write_bytes(pickle.dumps(np.array([1, "x"], dtype=object)))
    with pytest.raises(CorruptPickleError, match="numeric"):
        safe_load_array(p)


def _shared_bomb(levels: int = 9, ways: int = 10):
    """A list shared ``ways`` ways at each of ``levels`` levels: ways**levels references, a few
    hundred bytes."""
    node: list = ["lol"]
    for _ in range(levels):
        node = [node] * ways
    return node


def test_a_metadata_file_sharing_one_list_a_billion_ways_is_refused_at_once(tmp_path: Path) -> None:
    from bounded import run_capped

    meta = {"push": {"objects": _shared_bomb(), "trials": ["trial-0"], "modalities": {"vision": {"avg_frames": 9}}}}
    (tmp_path / "dataset_metadata.bin").write_bytes(pickle.dumps(meta, protocol=2))
    assert (tmp_path / "dataset_metadata.bin").stat().st_size < 1100
    r = run_capped(f"""
        from mosaic.data.check import check_dataset_dir
        from mosaic.data.layouts.binary import BinaryDataset
        report, rc = check_dataset_dir(BinaryDataset, {str(tmp_path)!r}, "binary")
        print("RC", rc, report.get("error"))
        """, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "RC 3" in r.stdout and "dataset_metadata.bin: refused: more than 1000000 objects once its shared " \
                                  "references are followed" in r.stdout


def test_pickle_expansion_and_allocation_caps(monkeypatch: pytest.MonkeyPatch) -> None:
    import mosaic.data.layouts.unpickle as unpickle

    monkeypatch.setattr(unpickle, "MAX_PICKLE_OBJECTS", 1000)
    monkeypatch.setattr(unpickle, "MAX_CONSTRUCTED_BYTES", 1000)  # small: nothing large is tried on older code
    assert len(safe_loads(pickle.dumps(_shared_bomb(levels=2)))) == 10  # 111 objects: well within
    with pytest.raises(UnsafePickleError, match="meta.bin: refused: more than 1000 objects"):
        safe_loads(pickle.dumps(_shared_bomb(levels=3)), "meta.bin")
    loop: list = []
    loop.append(loop)
    with pytest.raises(UnsafePickleError, match="refused: more than 1000 objects"):
        safe_loads(pickle.dumps(loop))

    class _Alloc:
        def __init__(self, f, *args):
            self.f, self.args = f, args

        def __reduce__(self):
            return (self.f, self.args)

    reconstruct = np.ndarray.__reduce__(np.zeros(1))[0]  # numpy's own _reconstruct, as pickles name it
    for bomb in (_Alloc(bytearray, 10**5), _Alloc(np.ndarray, (100, 100)), _Alloc(reconstruct, np.ndarray, (10**5,),
                                                                                   b"b")):
        with pytest.raises(UnsafePickleError, match=r"x.bin: refused: .* would allocate \d+ bytes \(at most 1000\)"):
            safe_loads(pickle.dumps(bomb, protocol=2), "x.bin")
    assert safe_loads(pickle.dumps(np.arange(10**4), protocol=2)).shape == (10**4,)  # data in the file: no cap
