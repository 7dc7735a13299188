"""Table I's columns: the published ones only where comparable, the baseline's only where it ran."""

from __future__ import annotations

from mosaic.catalog import load_catalog
from mosaic.report.tables import table_one

CY101 = load_catalog()

CATEGORY = [{"method": m, "behavior": b, "probe": "mlp", "mean": v, "std": 1.0}
            for m, v in (("mosaic", 90.0), ("mosaic-w/o-sa", 80.0)) for b in ("tap", "all")]
BASELINE = [{"method": "sinapov2014", "behavior": "tap", "probe": "svm", "mean": 84.5, "std": 2.4}]


def _header(table: str) -> list[str]:
    return [c.strip() for c in table.splitlines()[0].strip("|").split("|")]


def test_table_one_columns_follow_what_is_comparable_and_what_ran() -> None:
    full = table_one(CATEGORY, CY101, BASELINE, paper=True)
    assert _header(full) == ["Behavior", "Sinapov 2014 (paper)", "Sinapov 2014 (ours)", "Tatiya 2019 (paper)",
                             "MOSAIC-w/o-SA (paper)", "MOSAIC-w/o-SA (ours)", "MOSAIC (paper)", "MOSAIC (ours)"]
    assert "| Tap | 82.4 | 84.5 ± 2.4 |" in full  # the paper's Sinapov tap, then ours
    assert _header(table_one(CATEGORY, CY101, [], paper=True)) == [
        "Behavior", "Sinapov 2014 (paper)", "Tatiya 2019 (paper)", "MOSAIC-w/o-SA (paper)", "MOSAIC-w/o-SA (ours)",
        "MOSAIC (paper)", "MOSAIC (ours)"]
    off = table_one(CATEGORY, CY101, [], paper=False)
    assert _header(off) == ["Behavior", "MOSAIC-w/o-SA (ours)", "MOSAIC (ours)"]
    assert "| Tap | 80.0 ± 1.0 | 90.0 ± 1.0 |" in off


def test_table_two_says_how_fetch_was_scored() -> None:
    from mosaic.report.tables import render_tables, scoring_note

    row = {"method": "mosaic", "condition": "interactive", "level": "L1", "wording": "original", "target": 99.0,
           "interval95": 1.0, "distractors": [1.0], "folds": [99.0], "samples": [99.0]}
    assert "Scored centred:" in render_tables(CATEGORY, [{**row, "centred": True}], CY101)
    assert scoring_note([{**row, "centred": False}]) == "Scored uncentred (plain cosine)."
    # rows written before they said, or mixed ones, get no claim
    assert scoring_note([row]) is None and scoring_note([{**row, "centred": True}, {**row, "centred": False}]) is None
