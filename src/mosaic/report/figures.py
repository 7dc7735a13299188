"""The report's figures of a run, drawn from what is saved in it and saved under ``RUN/report/``
(PNG + SVG) with an index per group (``figures_before_fetch.json``, ``figures_fetch.json``): what
each group drew and from which inputs. ``build_report`` reuses a group whose index matches the run's
files, else draws it; whoever runs a pipeline may draw a group earlier, in any process
(``reproduce`` draws the first while fetch is scored)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

from mosaic.baselines.published import LATENT_MAP_BEHAVIOR
from mosaic.catalog import Catalog, behavior_display
from mosaic.io import atomic_path, read_json, write_json
from mosaic.report.latent import (
    latent_colors,
    latent_map,
    nearest_centroid_accuracy,
    plot_latent,
    save_figure,
)
from mosaic.report.plots import (
    fig_category,
    fig_contributions,
    fig_fetch,
    fig_interactions,
    fig_selection,
    pyplot,
)
from mosaic.report.tables import probe_label, report_probe
from mosaic.rundir import RunDir, eval_text_cache, load_run_config

#: The figure groups: those that need no fetch result, and those that do.
BEFORE_FETCH, FETCH = "figures_before_fetch", "figures_fetch"
INDEX_VERSION = 1


class Figures:
    """Collects figures: each saved as PNG + SVG under ``folder`` and listed as (section, name,
    caption)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.items: list[tuple[str, str, str]] = []  # (section, name, caption); the PNG is folder / name.png

    def add(self, section: str, name: str, caption: str, fig) -> None:
        import matplotlib.pyplot as plt

        save_figure(fig, self.folder / name)  # drawn once per format; the page embeds the same PNG
        plt.close(fig)
        self.items.append((section, name, caption))

    def copy_png(self, name: str, to: Path) -> None:
        """A saved figure's PNG copied to ``to`` (atomically): the same picture without drawing it
        again."""
        with atomic_path(to) as tmp:
            shutil.copyfile(self.folder / f"{name}.png", tmp)


def _slug(method: str) -> str:
    return method.replace("/", "_")


def group_inputs(run: RunDir, group: str, latent_behavior: str | None = None) -> str:
    """A digest of what a group's figures are drawn from: the run's config, catalog, trained units,
    category results and predictions (and fetch results for ``FETCH``), by path, size and
    modification time."""
    results = ["category.json"] + (["fetch.json", "fetch_curve.json"] if group == FETCH else [])
    paths = [run.config_path, run.catalog_path, *(run.results_dir / r for r in results)]
    paths += sorted((run.results_dir / "predictions").glob("*")) + sorted((run.root / "methods").rglob("*"))
    h = hashlib.sha256(json.dumps([INDEX_VERSION, group, latent_behavior]).encode())
    for p in paths:
        if p.is_file():
            st = p.stat()
            h.update(f"{p.relative_to(run.root)}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


def _save_group(run: RunDir, group: str, inputs: str, figs: Figures, notes: list[str]) -> dict:
    drawn = {"inputs": inputs, "figures": [list(x) for x in figs.items], "notes": notes}
    write_json(run.root / "report" / f"{group}.json", drawn)
    return drawn


def saved_group(run: RunDir, group: str, latent_behavior: str | None = None) -> dict | None:
    """A group's index as saved in ``RUN/report`` when it is up to date (its inputs unchanged, every
    figure's PNG there), else None."""
    path = run.root / "report" / f"{group}.json"
    if not path.exists():
        return None
    drawn = read_json(path)
    if drawn.get("inputs") != group_inputs(run, group, latent_behavior):
        return None
    if not all((run.root / "report" / f"{n}.png").exists() for _, n, _ in drawn["figures"]):
        return None
    return drawn


def latent_behavior_of(run: RunDir, method: str, requested: str | None = None) -> str | None:
    """The behavior of the latent maps: ``requested``, else the paper's dataset's
    (``LATENT_MAP_BEHAVIOR``) or the run's first interactive behavior trained in its first fold
    (else that fold's first); None without trained units."""
    units = run.trained_units(method)
    if not units:
        return None
    trained = units[min(units)]
    if requested is not None:
        if requested not in trained:
            raise ValueError(f"no trained {requested!r} unit for the latent maps; trained: {', '.join(trained)}")
        return requested
    interactive = [b for b in run.catalog().interactive_behaviors if b in trained]
    return LATENT_MAP_BEHAVIOR if LATENT_MAP_BEHAVIOR in interactive else (interactive or trained)[0]


def draw_figures_before_fetch(run_path: str | Path, latent_behavior: str | None = None) -> dict:
    """The figures that need no fetch result, saved under ``RUN/report/`` with their index: category
    recognition (also as ``RUN/category.png``) and confusion matrices where the category results are
    there, training curves and latent maps (of ``latent_behavior``, see ``latent_behavior_of``).
    Returns the index: ``{"inputs": ..., "figures": [[section, name, caption], ...], "notes":
    [...]}``."""
    run = RunDir(run_path)
    catalog, methods = run.catalog(), run.methods()
    behavior = latent_behavior_of(run, methods[0], latent_behavior) if methods else None
    inputs = group_inputs(run, BEFORE_FETCH, behavior)
    figs = Figures(run.root / "report")
    category = run.read_rows("category")
    if category:
        probe = report_probe(category)
        caption = f"Category recognition per behavior ({probe_label(probe)} probe), 95% intervals"
        figs.add("category", "category", caption, fig_category(category, catalog, probe))
        figs.copy_png("category", run.root / "category.png")  # the headline figures, beside tables.md
        for m in methods:
            figs.add("confusion", f"confusion_{_slug(m)}", f"Confusion matrices, {m}",
                     fig_confusion(run, m, catalog, probe))
    for m in methods:
        figs.add("curves", f"curves_{_slug(m)}", f"Training curves, {m}", fig_curves(run, m, catalog))
    notes = _latent_figures(run, figs, methods[0], behavior, catalog) if behavior else []
    return _save_group(run, BEFORE_FETCH, inputs, figs, notes)


def _latent_figures(run: RunDir, figs: Figures, method: str, behavior: str, catalog: Catalog) -> list[str]:
    """Latent maps of ``behavior`` in the first fold, by category and property type; their notes."""
    fold0 = min(run.trained_units(method))
    notes = []
    for kind in ("pca", "autoencoder"):
        lm = latent_map(run, method, behavior, fold0, kind)
        acc = nearest_centroid_accuracy(lm, catalog)
        notes.append(f"{kind}: test objects nearest their category's training centroid in 2-D: "
                     f"{acc * 100:.0f}% (chance {100 / len(catalog.categories):.0f}%)")
        for color_by in latent_colors(catalog):
            figs.add("latent", f"latent_{behavior}_{kind}_{color_by}", f"{behavior}, {kind}, by {color_by}",
                     plot_latent(lm, color_by, catalog))
    return notes


def draw_fetch_figures(run_path: str | Path) -> dict:
    """The figures of the fetch results, saved under ``RUN/report/`` with their index: fetch per
    level (also as ``RUN/fetch.png``), per method fetch by each interactive behavior alone, and
    behavior selection (which needs the category results too; its notes: how many behaviors reach
    95% of the all-behaviors accuracy)."""
    from mosaic.tasks.behaviors import behaviors_needed, evaluate_behaviors

    run = RunDir(run_path)
    catalog, methods = run.catalog(), run.methods()
    inputs = group_inputs(run, FETCH)
    figs = Figures(run.root / "report")
    category, fetch = run.read_rows("category"), run.read_rows("fetch")
    notes = []
    if fetch:
        figs.add("fetch", "fetch", "Fetch object per level; dashed: chance (1 / (1 + distractors))",
                 fig_fetch(fetch, catalog))
        figs.copy_png("fetch", run.root / "fetch.png")
        for m in methods:
            contrib = per_behavior_fetch(run, m, catalog.interactive_behaviors)
            figs.add("fetch", f"fetch_behaviors_{_slug(m)}", f"Per-behavior fetch, {m}",
                     fig_contributions(contrib, fetch, m, catalog))
    curve = run.read_rows("fetch_curve")
    if curve:
        figs.add("fetch", "fetch_interactions", "Fetch accuracy vs interactions performed (calibrated scorer, "
                 "interactive behaviors): the active order, a random order, each command's best fixed behavior subset",
                 fig_interactions(curve))
    if category and fetch:
        selection = evaluate_behaviors(run.root, report_probe(category))
        figs.add("selection", "behavior_selection", "Accuracy vs behaviors performed", fig_selection(selection))
        notes = [f"{m}: category reaches 95% of its all-behaviors accuracy with "
                 f"{behaviors_needed([r for r in selection if r['task'] == 'category' and r['method'] == m])} "
                 "behaviors" for m in methods if any(r["method"] == m for r in selection)]
    return _save_group(run, FETCH, inputs, figs, notes)


def report_figures(run_path: str | Path, latent_behavior: str | None = None) -> tuple[list, list[str], list[str]]:
    """Every figure of the report, reused from ``RUN/report`` where up to date, else drawn here:
    ``(figures, latent notes, selection notes)``."""
    run = RunDir(run_path)
    methods = run.methods()
    behavior = latent_behavior_of(run, methods[0], latent_behavior) if methods else None
    before = saved_group(run, BEFORE_FETCH, behavior) or draw_figures_before_fetch(run.root, behavior)
    after = saved_group(run, FETCH) or draw_fetch_figures(run.root)
    figures = [tuple(x) for x in after["figures"] + before["figures"]]
    return figures, before["notes"], after["notes"]


def fig_curves(run: RunDir, method: str, catalog: Catalog):
    """Training loss (and holdout loss) and temperature per epoch, one panel per behavior, a line
    per fold."""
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
            h = list(run.unit_info(method, k, b).history)
            ep = [r["epoch"] for r in h]
            line, = ax.plot(ep, [r["train_loss"] for r in h], lw=1, label=f"fold {k}")
            if "val_loss" in h[0]:
                ax.plot(ep, [r["val_loss"] for r in h], lw=1, ls=":", color=line.get_color())
            tax.plot(ep, [r["temperature"] for r in h], lw=0.6, ls="--", color=line.get_color(), alpha=0.6)
        ax.set_title(behavior_display(b, catalog), fontsize=9)
        ax.tick_params(labelsize=6)
        tax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(behaviors):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=6, frameon=False)
    fig.suptitle(f"{method}: training loss (solid), holdout loss (dotted), temperature (dashed, right axis)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def fig_confusion(run: RunDir, method: str, catalog: Catalog, probe: str = "mlp"):
    """Per behavior (and the interactive behaviors combined), the test confusion matrix summed over
    folds (rows: the catalog's categories, true), row-normalised."""
    from mosaic.tasks.category import combine_behaviors, load_predictions

    plt = pyplot()
    preds = load_predictions(run, method, probe)
    cats = catalog.categories
    panels = {b: list(preds[b].values()) for b in preds}
    inter = [b for b in catalog.interactive_behaviors if b in preds]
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
        ax.set_title(f"{'all' if b == 'all' else behavior_display(b, catalog)} ({acc:.0f}%)", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks(range(len(cats)), cats, fontsize=4)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle(f"{method}, {probe} probe: predicted (columns) vs true category (rows)", fontsize=9)
    fig.tight_layout()
    return fig


def per_behavior_fetch(run: RunDir, method: str, behaviors: list[str]) -> dict[str, dict[str, float]]:
    """``{level: {behavior: target %}}`` when each of ``behaviors`` (those trained) alone scores the
    candidates."""
    from mosaic.tasks.fetch import evaluate_fold, fold_reps, run_commands
    from mosaic.text.encoders import run_text_encoder

    cfg = load_run_config(run.root)
    sets = run_commands(run.root, cfg.fetch_seed, cfg.commands_per_fold)
    encoder = run_text_encoder(cfg, eval_text_cache(cfg))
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
                loaded[k] = fold_reps(run, method, k, [b for b in behaviors if b in units[k]])
            for b, reps in loaded[k].items():
                rates.setdefault(b, []).append(evaluate_fold(cmds, q, {b: reps}, seed=cfg.fetch_seed + k).target)
        out[level] = {b: float(np.mean(v) * 100) for b, v in rates.items()}
    return out
