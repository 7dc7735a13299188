"""Data fingerprints: a behavior added to a run is no change of the data."""

from __future__ import annotations

from mosaic.config import DatasetConfig
from mosaic.data.fingerprint import changed_inputs, fingerprint
from mosaic.data.synthetic.robot import write_robot_dataset


def test_adding_a_behavior_to_a_run_is_no_change(tmp_path) -> None:
    """"the data changed since ... was trained: squeeze/x/trial_1.npz changed ()" appeared when a
    behavior was added: its files were recorded owned by no behavior, and only the owner
    differed."""
    root = write_robot_dataset(tmp_path / "data")
    cfg = DatasetConfig(layout="native", root=str(root))
    recorded = fingerprint(cfg, ["slide"])
    now = fingerprint(cfg, ["slide", "squeeze"])
    assert changed_inputs(recorded, now, ["slide", "squeeze"]) == []
    f = next((root / "squeeze").rglob("trial_1.npz"))
    f.write_bytes(f.read_bytes() + b"x")  # a real change is still named, with what differs
    why = changed_inputs(recorded, fingerprint(cfg, ["slide", "squeeze"]), ["slide", "squeeze"])
    assert len(why) == 1 and why[0].startswith(f"{f.relative_to(root)} changed (size ")
