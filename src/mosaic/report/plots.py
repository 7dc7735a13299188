"""Figures of a run's results (PNG): category accuracy per behavior and fetch success per level."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.baselines.published import FETCH_LEVELS
from mosaic.catalog import behavior_display
from mosaic.io import atomic_path
from mosaic.report.tables import TABLE_I_ORDER


def plot_results(category: list[dict], fetch: list[dict], out: Path, probe: str = "mlp") -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    methods = sorted({r["method"] for r in category})
    if category:
        fig, ax = plt.subplots(figsize=(10, 4))
        idx = {(r["method"], r["behavior"]): r for r in category if r["probe"] == probe}
        xs = np.arange(len(TABLE_I_ORDER))
        w = 0.8 / max(len(methods), 1)
        for i, m in enumerate(methods):
            vals = [idx.get((m, b), {}).get("mean", np.nan) for b in TABLE_I_ORDER]
            errs = [idx.get((m, b), {}).get("std", 0) for b in TABLE_I_ORDER]
            ax.bar(xs + i * w, vals, w, yerr=errs, label=m, capsize=2)
        ax.set_xticks(xs + w * (len(methods) - 1) / 2,
                      ["all" if b == "all" else behavior_display(b) for b in TABLE_I_ORDER], rotation=30)
        ax.set_ylabel("category accuracy (%)")
        ax.set_ylim(0, 100)
        ax.legend(ncol=len(methods), loc="upper center", bbox_to_anchor=(0.5, 1.12), frameon=False)
        fig.tight_layout()
        written.append(_save(fig, out / "category.png"))
        plt.close(fig)
    fetch = [r for r in fetch if r.get("wording", "original") == "original"]
    if fetch:
        fig, ax = plt.subplots(figsize=(12, 4))
        keys = sorted({(r["condition"], r["method"]) for r in fetch})
        idx = {(r["condition"], r["method"], r["commands"]): r["target"] for r in fetch}
        xs = np.arange(len(FETCH_LEVELS))
        w = 0.8 / max(len(keys), 1)
        for i, (c, m) in enumerate(keys):
            ax.bar(xs + i * w, [idx.get((c, m, lvl), np.nan) for lvl in FETCH_LEVELS], w, label=f"{c} {m}")
        ax.set_xticks(xs + w * (len(keys) - 1) / 2, [lvl.replace("L5/", "") for lvl in FETCH_LEVELS],
                      rotation=30)
        ax.set_ylabel("target selected (%)")
        ax.set_ylim(0, 100)
        n_d = {r["commands"]: len(r["distractors"]) for r in fetch}
        for j, lvl in enumerate(FETCH_LEVELS):  # chance per level: one target among 1 + its distractors
            if lvl in n_d:
                ax.hlines(100 / (1 + n_d[lvl]), j - 0.1, j + 0.9, colors="grey", linestyles="--", lw=0.8)
        ax.legend(fontsize=8, ncol=len(keys), loc="upper center", bbox_to_anchor=(0.5, 1.12), frameon=False)
        fig.tight_layout()
        written.append(_save(fig, out / "fetch.png"))
        plt.close(fig)
    return written


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path
