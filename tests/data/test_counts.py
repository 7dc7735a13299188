"""What loading counts is what it did: non-finite values (inf as NaN) counted as repaired, dropped
rows named."""

from __future__ import annotations

import numpy as np

from mosaic.config import DatasetConfig, RunConfig
from mosaic.data.behavior_data import BehaviorReport, assemble
from mosaic.pipeline import _load_summary


def test_inf_values_are_counted_with_nan_as_non_finite_values_repaired() -> None:
    """inf values were replaced but counted as "0 NaN values repaired"."""
    rows = {"m": [np.array([1.0, np.inf, -np.inf]), np.array([np.nan, 2.0, 3.0])]}
    data = assemble("tap", [("a", 1), ("b", 1)], rows, {"m": (3,)}, BehaviorReport())
    assert data.report.nan_values_kept == 3
    line = _load_summary(RunConfig(out="run", dataset=DatasetConfig(layout="native")), "tap", data.report, {})
    assert "3 non-finite values repaired" in line and "NaN values" not in line


def test_the_train_summary_names_the_rows_it_dropped() -> None:
    """``train`` said "1 rows dropped (malformed)" without a name."""
    report = BehaviorReport(trials=7, dropped_rows=["sponge_1_t1 (trial_1.npz: camera has dtype float32; ...)"])
    line = _load_summary(RunConfig(out="run", dataset=DatasetConfig(layout="native")), "squeeze", report, {})
    assert "1 rows dropped (malformed): sponge_1_t1 (trial_1.npz: camera has dtype float32" in line
