"""Figures of a run's results: category accuracy per behavior and fetch success per level, with 95%
intervals over folds (fetch: over folds x command seeds) and each level's chance; fetch by each
behavior alone; accuracy against the behaviors performed. Names, rows and levels come from the run's
catalog. The report embeds them."""

from __future__ import annotations

import numpy as np

from mosaic.catalog import Catalog, behavior_display
from mosaic.report.tables import behavior_rows, level_order, shown_conditions
from mosaic.tasks.fetch import interval95


def chance(row: dict) -> float:
    """Fetch chance of a row: one target among 1 + its distractors."""
    return 100.0 / (1 + len(row["distractors"]))


def samples(row: dict) -> list[float]:
    """The values a fetch row's interval is over: every (fold, command seed) outcome, else its
    folds."""
    return row.get("samples") or row["folds"]


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.fonttype"] = "none"  # SVG text stays text: smaller, editable, written ~2x faster
    import matplotlib.pyplot as plt

    return plt


def fig_category(category: list[dict], catalog: Catalog, probe: str = "mlp"):
    """Category accuracy per behavior (Table I's rows) and method, with 95% intervals over folds."""
    plt = pyplot()
    methods = sorted({r["method"] for r in category})
    idx = {(r["method"], r["behavior"]): r for r in category if r["probe"] == probe}
    order = [b for b in behavior_rows(catalog) if any((m, b) in idx for m in methods)]
    fig, ax = plt.subplots(figsize=(10, 3.8))
    w = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        rows = [idx.get((m, b)) for b in order]
        ax.bar(np.arange(len(order)) + i * w, [r["mean"] if r else np.nan for r in rows], w, label=m,
               yerr=[interval95(r["folds"]) or 0 if r else 0 for r in rows], capsize=2)
    ax.set_xticks(np.arange(len(order)) + w * (len(methods) - 1) / 2,
                  ["all" if b == "all" else behavior_display(b, catalog) for b in order], rotation=30)
    ax.set_ylabel("category accuracy (%)")
    ax.set_ylim(0, 100)
    ax.legend(frameon=False, ncol=len(methods))
    fig.tight_layout()
    return fig


def fig_fetch(fetch: list[dict], catalog: Catalog):
    """Target selected per level, a bar per (condition, method) the catalog tells apart; dashed:
    chance."""
    plt = pyplot()
    shown = shown_conditions(catalog)
    fetch = [r for r in fetch if r.get("wording", "original") == "original" and r["condition"] in shown]
    keys = sorted({(r["condition"], r["method"]) for r in fetch})
    idx = {(r["condition"], r["method"], r["level"]): r for r in fetch}
    levels = level_order({r["level"] for r in fetch}, catalog)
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


def fig_contributions(contrib: dict[str, dict[str, float]], fetch: list[dict], method: str, catalog: Catalog):
    """Fetch per level with each interactive behavior alone (``contrib``: ``{level: {behavior:
    %}}``), and with all of them (the ``interactive`` rows)."""
    plt = pyplot()
    levels = level_order(contrib, catalog)
    inter = catalog.interactive_behaviors
    behaviors = sorted({b for v in contrib.values() for b in v}, key=inter.index)
    fig, ax = plt.subplots(figsize=(12, 3.8))
    w = 0.85 / max(len(behaviors), 1)
    for i, b in enumerate(behaviors):
        ax.bar(np.arange(len(levels)) + i * w, [contrib[lv].get(b, np.nan) for lv in levels], w,
               label=behavior_display(b, catalog))
    combined = {r["level"]: r["target"] for r in fetch if r["method"] == method and r["condition"] == "interactive"
                and r.get("wording", "original") == "original"}
    ax.plot(np.arange(len(levels)) + 0.4, [combined.get(lv, np.nan) for lv in levels], "k_", ms=18, mew=2,
            label="all interactive")
    ax.set_xticks(np.arange(len(levels)) + 0.4, [lv.replace("L5/", "") for lv in levels], rotation=30)
    ax.set_ylabel("target selected (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=6, ncol=5, frameon=False)
    ax.set_title(f"{method}: fetch with one behavior alone, and with all interactive behaviors", fontsize=9)
    fig.tight_layout()
    return fig


def fig_selection(rows: list[dict]):
    """Category and fetch (L1-L4) accuracy against the number of behaviors performed
    (``evaluate_behaviors``)."""
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6))
    for m in sorted({r["method"] for r in rows}):
        cat = [r for r in rows if r["task"] == "category" and r["method"] == m]
        a.plot([r["behaviors"] for r in cat], [r["mean"] for r in cat], "o-", label=m)
        for lv in ("L1", "L2", "L3", "L4"):
            f = [r for r in rows if r["task"] == "fetch" and r["method"] == m and r["level"] == lv]
            if f:
                b.plot([r["behaviors"] for r in f], [r["mean"] for r in f], "o-", ms=3, label=f"{m} {lv}")
    a.set_title("category: behaviors added by their combination weight", fontsize=9)
    b.set_title("fetch: each command's best-matching behaviors", fontsize=9)
    for ax in (a, b):
        ax.set_xlabel("behaviors performed")
        ax.set_ylabel("accuracy (%)")
        ax.set_ylim(0, 100)
        ax.legend(fontsize=6, frameon=False)
    fig.tight_layout()
    return fig


def fig_interactions(rows: list[dict], wording: str = "original"):
    """Fetch accuracy against the interactions performed, per level (L1-L4, and the L5 mean): the
    active order, a random order and each command's best fixed behavior subset
    (``mosaic.tasks.fetch_curves``)."""
    plt = pyplot()
    levels = [lv for lv in ("L1", "L2", "L3", "L4") if any(r["level"] == lv for r in rows)]
    fig, axes = plt.subplots(1, len(levels) + 1, figsize=(3.0 * (len(levels) + 1), 3.2), sharey=True)
    styles = {"active": "-", "random": ":", "fixed-subset": "o--"}
    for ax, lv in zip(axes, [*levels, "L5"], strict=True):
        for order, style in styles.items():
            sel = [r for r in rows if r["order"] == order and r["wording"] == wording
                   and (r["level"] == lv or (lv == "L5" and r["level"].startswith("L5/")))]
            by_n: dict[int, list[float]] = {}
            for r in sel:
                by_n.setdefault(r["interactions"], []).append(r["target"])
            if by_n:
                xs = sorted(by_n)
                ax.plot(xs, [np.mean(by_n[x]) for x in xs], style, ms=3, label=order)
        ax.set_title(lv if lv != "L5" else "L5 (mean over types)", fontsize=9)
        ax.set_xlabel("interactions")
        ax.set_ylim(0, 100)
    axes[0].set_ylabel("target selected (%)")
    axes[0].legend(fontsize=6, frameon=False)
    fig.tight_layout()
    return fig
