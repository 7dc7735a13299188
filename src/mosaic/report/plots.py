"""Figures of a run's results: category accuracy per behavior and fetch success per level, with 95% intervals
over folds (fetch: over folds x command seeds) and each level's chance. The report embeds the same figures."""

from __future__ import annotations

import numpy as np

from mosaic.baselines.published import FETCH_LEVELS
from mosaic.catalog import behavior_display
from mosaic.report.tables import TABLE_I_ORDER
from mosaic.tasks.fetch import interval95


def chance(row: dict) -> float:
    """Fetch chance of a row: one target among 1 + its distractors."""
    return 100.0 / (1 + len(row["distractors"]))


def samples(row: dict) -> list[float]:
    """The values a fetch row's interval is over: every (fold, command seed) outcome, else its folds."""
    return row.get("samples") or row["folds"]


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.fonttype"] = "none"  # SVG text stays text: smaller, editable, written ~2x faster
    import matplotlib.pyplot as plt

    return plt


def fig_category(category: list[dict], probe: str = "mlp"):
    plt = pyplot()
    methods = sorted({r["method"] for r in category})
    idx = {(r["method"], r["behavior"]): r for r in category if r["probe"] == probe}
    order = [b for b in TABLE_I_ORDER if any((m, b) in idx for m in methods)]
    fig, ax = plt.subplots(figsize=(10, 3.8))
    w = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        rows = [idx.get((m, b)) for b in order]
        ax.bar(np.arange(len(order)) + i * w, [r["mean"] if r else np.nan for r in rows], w, label=m,
               yerr=[interval95(r["folds"]) or 0 if r else 0 for r in rows], capsize=2)
    ax.set_xticks(np.arange(len(order)) + w * (len(methods) - 1) / 2,
                  ["all" if b == "all" else behavior_display(b) for b in order], rotation=30)
    ax.set_ylabel("category accuracy (%)")
    ax.set_ylim(0, 100)
    ax.legend(frameon=False, ncol=len(methods))
    fig.tight_layout()
    return fig


def fig_fetch(fetch: list[dict]):
    plt = pyplot()
    fetch = [r for r in fetch if r.get("wording", "original") == "original"]
    keys = sorted({(r["condition"], r["method"]) for r in fetch})
    idx = {(r["condition"], r["method"], r["commands"]): r for r in fetch}
    levels = [lv for lv in FETCH_LEVELS if any((c, m, lv) in idx for c, m in keys)]
    fig, ax = plt.subplots(figsize=(12, 3.8))
    w = 0.8 / max(len(keys), 1)
    for i, (c, m) in enumerate(keys):
        rows = [idx.get((c, m, lv)) for lv in levels]
        ax.bar(np.arange(len(levels)) + i * w, [r["target"] if r else np.nan for r in rows], w, label=f"{c} {m}",
               yerr=[interval95(samples(r)) or 0 if r else 0 for r in rows], capsize=2)
    for j, lv in enumerate(levels):  # chance per level: 1 / (1 + distractors)
        r = next(idx[(c, m, lv)] for c, m in keys if (c, m, lv) in idx)
        ax.hlines(chance(r), j - 0.1, j + 0.9, colors="grey", linestyles="--", lw=0.9)
    ax.set_xticks(np.arange(len(levels)) + w * (len(keys) - 1) / 2, [lv.replace("L5/", "") for lv in levels],
                  rotation=30)
    ax.set_ylabel("target selected (%)")
    ax.set_ylim(0, 100)
    ax.legend(frameon=False, fontsize=7, ncol=min(len(keys), 4))
    fig.tight_layout()
    return fig
