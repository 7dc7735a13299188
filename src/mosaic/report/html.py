"""``mosaic report RUN``: one self-contained HTML page of a run (figures embedded, no network, no script).

It holds the run's config and versions; Table I and II with 95% intervals over folds (and the paper's numbers
beside ours when the run is on the real CY101 features, the only data they are comparable with); training
curves; confusion matrices; fetch per level with what each behavior alone achieves; latent maps; behavior
selection curves. Every figure is also written as PNG and SVG under ``RUN/report/``, and the category and
fetch figures as ``RUN/category.png`` and ``RUN/fetch.png``.
"""

from __future__ import annotations

import base64
import html
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mosaic.baselines.published import FETCH_LEVELS, published_category, published_fetch
from mosaic.catalog import INTERACTIVE_BEHAVIORS, behavior_display, load_catalog
from mosaic.io import atomic_path, read_json, write_text
from mosaic.report.latent import latent_map, nearest_centroid_accuracy, plot_latent, save_figure
from mosaic.report.plots import chance, fig_category, fig_fetch, pyplot, samples
from mosaic.report.tables import TABLE_I_ORDER, category_notes
from mosaic.rundir import RunDir, eval_text_cache, load_run_config
from mosaic.tasks.fetch import interval95

LATENT_COLORS = ("category", "Material", "Deformability", "Hardness")


def _cell(mean: float | None, folds: list[float] | None = None) -> str:
    if mean is None:
        return "–"
    ci = interval95(folds) if folds else None
    return f"{mean:.1f}" + (f" ± {ci:.1f}" if ci is not None else "")


def _table(header: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def table_one_html(category: list[dict], baseline: list[dict], paper: bool, probe: str = "mlp") -> str:
    methods = sorted({r["method"] for r in category})
    idx = {(r["method"], r["behavior"]): r for r in category if r["probe"] == probe}
    base = {r["behavior"]: r for r in baseline}
    pub = published_category()
    header = ["Behavior"]
    if paper:
        header += ["Sinapov 2014 (paper)", "Sinapov 2014 (ours)", "Tatiya 2019 (paper)"]
    for m in methods:
        header += ([f"{m} (paper)"] if paper and m in pub else []) + [f"{m} (ours)"]
    rows = []
    for b in TABLE_I_ORDER:
        if not any((m, b) in idx for m in methods):
            continue
        row = ["All behaviors" if b == "all" else behavior_display(b)]
        if paper:
            row += [_cell((pub["sinapov2014"].get(b) or (None,))[0]),
                    _cell(base[b]["mean"], base[b]["folds"]) if b in base else "–",
                    _cell((pub["tatiya2019"].get(b) or (None,))[0])]
        for m in methods:
            if paper and m in pub:
                row.append(_cell((pub[m].get(b) or (None,))[0]))
            r = idx.get((m, b))
            row.append(_cell(r["mean"], r["folds"]) if r else "–")
        rows.append(row)
    return _table(header, rows)


def table_two_html(fetch: list[dict], paper: bool, wording: str = "original") -> str:
    fetch = [r for r in fetch if r.get("wording", "original") == wording]
    keys = sorted({(r["condition"], r["method"]) for r in fetch})
    idx = {(r["condition"], r["method"], r["commands"]): r for r in fetch}
    pub = published_fetch()
    levels = [lv for lv in FETCH_LEVELS if any((c, m, lv) in idx for c, m in keys)]
    levels += sorted({r["commands"] for r in fetch} - set(levels))
    header = ["Level", "chance"]
    for c, m in keys:
        header += ([f"{c} {m} (paper)"] if paper and (c, m) in pub else []) + [f"{c} {m} (ours)"]
    rows = []
    for lv in levels:
        any_row = next(idx[(c, m, lv)] for c, m in keys if (c, m, lv) in idx)
        row = [lv, f"{chance(any_row):.0f}"]
        for c, m in keys:
            if paper and (c, m) in pub:
                row.append(_cell(pub[(c, m)].get(lv)))
            r = idx.get((c, m, lv))
            row.append(_cell(r["target"], samples(r)) if r else "–")
        rows.append(row)
    return _table(header, rows)


class Figures:
    """Collects figures: each saved as PNG + SVG under ``RUN/report/`` and embedded as a PNG data URI."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.items: list[tuple[str, str, str]] = []  # (section, name, caption); the PNG is folder / name.png

    def add(self, section: str, name: str, caption: str, fig) -> None:
        import matplotlib.pyplot as plt

        save_figure(fig, self.folder / name)  # drawn once per format; the page embeds the same PNG
        plt.close(fig)
        self.items.append((section, name, caption))

    def add_drawn(self, items: list) -> None:
        """Figures another process already saved here (``draw_figures_before_fetch``)."""
        self.items += [tuple(x) for x in items]

    def copy_png(self, name: str, to: Path) -> None:
        """A saved figure's PNG copied to ``to`` (atomically): the same picture without drawing it again."""
        with atomic_path(to) as tmp:
            shutil.copyfile(self.folder / f"{name}.png", tmp)

    def html(self, section: str) -> str:
        return "".join(f'<figure><img alt="{html.escape(c)}" src="{self._uri(n)}"><figcaption>{html.escape(c)}'
                       "</figcaption></figure>" for s, n, c in self.items if s == section)

    def _uri(self, name: str) -> str:
        return "data:image/png;base64," + base64.b64encode((self.folder / f"{name}.png").read_bytes()).decode()


def draw_figures_before_fetch(run_path: str | Path, latent_behavior: str = "push") -> dict:
    """The figures that need no fetch result, saved under ``RUN/report/``: category recognition (also as
    ``RUN/category.png``) and confusion matrices where the category results are there, training curves and
    latent maps. ``{"figures": [(section, name, caption), ...], "latent_notes": [...]}``; ``reproduce`` has a
    worker draw them while fetch is scored, ``build_report`` draws them when nobody did."""
    run = RunDir(run_path)
    figs = Figures(run.root / "report")
    methods = run.methods()
    category = run.read_rows("category")
    if category:
        figs.add("category", "category", "Category recognition per behavior (MLP probe), 95% intervals",
                 fig_category(category))
        figs.copy_png("category", run.root / "category.png")  # the headline figures, beside tables.md
        for m in methods:
            figs.add("confusion", f"confusion_{m.replace('/', '_')}", f"Confusion matrices, {m}",
                     fig_confusion(run, m))
    for m in methods:
        figs.add("curves", f"curves_{m.replace('/', '_')}", f"Training curves, {m}", fig_curves(run, m))
    latent_notes = []
    units = run.trained_units(methods[0]) if methods else {}
    fold0 = min(units) if units else None
    behavior = latent_behavior if fold0 is not None and latent_behavior in units[fold0] else (
        units[fold0][0] if fold0 is not None else None)
    if behavior:
        for kind in ("pca", "autoencoder"):
            lm = latent_map(run, methods[0], behavior, fold0, kind)
            acc = nearest_centroid_accuracy(lm)
            latent_notes.append(f"{kind}: test objects nearest their category's training centroid in 2-D: "
                                f"{acc * 100:.0f}% (chance {100 / len(load_catalog().categories):.0f}%)")
            for color_by in LATENT_COLORS:
                figs.add("latent", f"latent_{behavior}_{kind}_{color_by}", f"{behavior}, {kind}, by {color_by}",
                         plot_latent(lm, color_by))
    return {"figures": figs.items, "latent_notes": latent_notes}


def fig_curves(run: RunDir, method: str):
    """Training loss (and holdout loss) and temperature per epoch, one panel per behavior, a line per fold."""
    plt = pyplot()
    units = run.trained_units(method)
    behaviors = sorted({b for bs in units.values() for b in bs})
    cols = min(5, len(behaviors))
    rows = (len(behaviors) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for ax, b in zip(axes.flat, behaviors, strict=False):
        tax = ax.twinx()
        for k in sorted(units):
            if b not in units[k]:
                continue
            h = read_json(run.unit(method, k, b).with_suffix(".json"))["history"]
            ep = [r["epoch"] for r in h]
            line, = ax.plot(ep, [r["train_loss"] for r in h], lw=1, label=f"fold {k}")
            if "val_loss" in h[0]:
                ax.plot(ep, [r["val_loss"] for r in h], lw=1, ls=":", color=line.get_color())
            tax.plot(ep, [r["temperature"] for r in h], lw=0.6, ls="--", color=line.get_color(), alpha=0.6)
        ax.set_title(behavior_display(b), fontsize=9)
        ax.tick_params(labelsize=6)
        tax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(behaviors):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=6, frameon=False)
    fig.suptitle(f"{method}: training loss (solid), holdout loss (dotted), temperature (dashed, right axis)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def fig_confusion(run: RunDir, method: str, probe: str = "mlp"):
    """Per behavior, the test confusion matrix summed over folds (rows: true category), row-normalised."""
    from mosaic.tasks.category import combine_behaviors, load_predictions

    plt = pyplot()
    preds = load_predictions(run, method, probe)
    cats = load_catalog().categories
    panels = {b: list(preds[b].values()) for b in preds}
    inter = [b for b in INTERACTIVE_BEHAVIORS if b in preds]
    if inter:
        folds = sorted(set.intersection(*(set(preds[b]) for b in inter)))
        panels["all"] = [combine_behaviors({b: preds[b][k] for b in inter}) for k in folds]
    cols = min(4, len(panels))
    rows = (len(panels) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.1 * cols, 3.1 * rows), squeeze=False)
    for ax, (b, ps) in zip(axes.flat, panels.items(), strict=False):
        m = np.zeros((len(cats), len(cats)))
        for p in ps:
            np.add.at(m, (p.labels, p.proba.argmax(1)), 1)
        m = m / np.maximum(m.sum(1, keepdims=True), 1)
        ax.imshow(m, vmin=0, vmax=1, cmap="Blues")
        acc = np.mean([p.accuracy for p in ps]) * 100
        ax.set_title(f"{'all' if b == 'all' else behavior_display(b)} ({acc:.0f}%)", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks(range(len(cats)), cats, fontsize=4)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle(f"{method}, {probe} probe: predicted (columns) vs true category (rows)", fontsize=9)
    fig.tight_layout()
    return fig


def per_behavior_fetch(run: RunDir, method: str, condition_behaviors: list[str]) -> dict[str, dict[str, float]]:
    """``{level: {behavior: target %}}`` when that behavior alone scores the candidates."""
    from mosaic.tasks.fetch import evaluate_fold, fold_reps, run_commands
    from mosaic.text.encoders import load_text_encoder

    cfg = load_run_config(run.root)
    sets = run_commands(run.root, cfg.fetch_seed, cfg.commands_per_fold)
    encoder = load_text_encoder(cfg.train.text_encoder, eval_text_cache(cfg), **cfg.train.text_encoder_options)
    units = run.trained_units(method)
    out: dict[str, dict[str, float]] = {}
    loaded: dict[int, dict] = {}  # fold -> its representations, read once for every level
    for level, by_fold in sets.items():
        rates: dict[str, list[float]] = {}
        for k, cmds in sorted(by_fold.items()):
            if k not in units or not cmds:
                continue
            q = encoder.encode([c.query for c in cmds])
            if k not in loaded:
                loaded[k] = fold_reps(run, method, k, [b for b in condition_behaviors if b in units[k]])
            for b, reps in loaded[k].items():
                rates.setdefault(b, []).append(evaluate_fold(cmds, q, {b: reps}, seed=cfg.fetch_seed + k).target)
        out[level] = {b: float(np.mean(v) * 100) for b, v in rates.items()}
    return out


def fig_contributions(contrib: dict[str, dict[str, float]], fetch: list[dict], method: str):
    plt = pyplot()
    levels = [lv for lv in FETCH_LEVELS if lv in contrib] + sorted(set(contrib) - set(FETCH_LEVELS))
    behaviors = sorted({b for v in contrib.values() for b in v}, key=list(INTERACTIVE_BEHAVIORS).index)
    fig, ax = plt.subplots(figsize=(12, 3.8))
    w = 0.85 / max(len(behaviors), 1)
    for i, b in enumerate(behaviors):
        ax.bar(np.arange(len(levels)) + i * w, [contrib[lv].get(b, np.nan) for lv in levels], w,
               label=behavior_display(b))
    combined = {r["commands"]: r["target"] for r in fetch if r["method"] == method and r["condition"] == "interactive"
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
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6))
    for m in sorted({r["method"] for r in rows}):
        cat = [r for r in rows if r["task"] == "category" and r["method"] == m]
        a.plot([r["behaviors"] for r in cat], [r["mean"] for r in cat], "o-", label=m)
        for lv in ("L1", "L2", "L3", "L4"):
            f = [r for r in rows if r["task"] == "fetch" and r["method"] == m and r["commands"] == lv]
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


CSS = """body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em;color:#222}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;
text-align:right}th{background:#f0f0f0}td:first-child{text-align:left}figure{margin:1em 0}
img{max-width:100%}pre{background:#f7f7f7;padding:0.5em;font-size:11px;overflow-x:auto}"""


def build_report(run_path: str | Path, out: str | Path | None = None, latent_behavior: str = "push",
                 baseline: Callable[[], list[dict]] | None = None,
                 drawn: Callable[[], dict | None] | None = None) -> Path:
    """Write the report (default ``RUN/report.html``); returns its path. ``baseline``: gives the Sinapov
    baseline's rows, called once the figures are drawn (so a baseline still running elsewhere finishes
    meanwhile); default: the rows saved under ``RUN/baselines``. ``drawn``: likewise gives what
    ``draw_figures_before_fetch`` returned in another process (None: draw them here)."""
    from mosaic.tasks.behaviors import behaviors_needed, evaluate_behaviors

    run = RunDir(run_path)
    out = Path(out) if out else run.root / "report.html"
    doc = read_json(run.config_path)
    category, fetch = run.read_rows("category"), run.read_rows("fetch")
    if not category and not fetch:
        raise FileNotFoundError(f"{run.root} has no results yet; run mosaic evaluate category/fetch first")
    incomparable = load_run_config(run.root).not_paper_comparable_because()
    paper = incomparable is None
    figs = Figures(run.root / "report")
    methods = run.methods()
    if fetch:
        figs.add("fetch", "fetch", "Fetch object per level; dashed: chance (1 / (1 + distractors))", fig_fetch(fetch))
        figs.copy_png("fetch", run.root / "fetch.png")
        for m in methods:
            contrib = per_behavior_fetch(run, m, list(INTERACTIVE_BEHAVIORS))
            figs.add("fetch", f"fetch_behaviors_{m.replace('/', '_')}", f"Per-behavior fetch, {m}",
                     fig_contributions(contrib, fetch, m))
    selection = []
    if category and fetch:
        selection = evaluate_behaviors(run.root)
        figs.add("selection", "behavior_selection", "Accuracy vs behaviors performed", fig_selection(selection))
    first = drawn() if drawn is not None else None
    if first is None:
        first = draw_figures_before_fetch(run.root, latent_behavior)
    figs.add_drawn(first["figures"])
    latent_notes = first["latent_notes"]
    if baseline is None:
        base_p = run.root / "baselines" / "sinapov2014" / "results" / "category.json"
        baseline_rows = read_json(base_p) if base_p.exists() else []
    else:
        baseline_rows = baseline()
    notes = category_notes(category)  # what the probes read, how "All behaviors" was weighed: under Table I
    need = [f"{m}: category reaches 95% of its all-behaviors accuracy with "
            f"{behaviors_needed([r for r in selection if r['task'] == 'category' and r['method'] == m])} behaviors"
            for m in methods if any(r["method"] == m for r in selection)]
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>mosaic report: {html.escape(run.root.name)}"
        f"</title><style>{CSS}</style></head><body>",
        f"<h1>mosaic report: {html.escape(str(run.root))}</h1>",
        "<p>" + ("The paper's columns are the published CY101 numbers (Tatiya et al.), comparable with this run."
                 if paper else f"This run {html.escape(incomparable)}: the paper's numbers are not shown, since they "
                 "are not comparable.")
        + " Intervals: 95% t-intervals over folds (fetch: over folds x command seeds). Method 'ceiling': every "
        "representation replaced by its object's mean training target.</p>",
        "<h2>Table I: category recognition (%)</h2>",
        table_one_html(category, baseline_rows, paper) if category else "",
        "".join(f"<p>{html.escape(n)}</p>" for n in notes),
        figs.html("category"),
        "<h2>Table II: fetch object, target selected (%)</h2>", table_two_html(fetch, paper) if fetch else "",
        ("<h3>Table II with the commands paraphrased</h3>" + table_two_html(fetch, False, "paraphrase"))
        if any(r.get("wording") == "paraphrase" for r in fetch) else "",
        figs.html("fetch"),
        "<h2>Training curves</h2>", figs.html("curves"),
        "<h2>Confusion matrices</h2>", figs.html("confusion"),
        "<h2>Latent maps</h2>", "".join(f"<p>{html.escape(n)}</p>" for n in latent_notes), figs.html("latent"),
        "<h2>Behavior selection</h2>", "".join(f"<p>{html.escape(n)}</p>" for n in need), figs.html("selection"),
        "<h2>Config and versions</h2>", f"<pre>{html.escape(json.dumps(doc, indent=2))}</pre>",
        "</body></html>",
    ]
    write_text(out, "\n".join(parts))
    return out
