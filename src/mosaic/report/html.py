"""``mosaic report RUN``: one self-contained HTML page of a run (figures embedded, no network, no
script).

It holds the run's config and versions; Table I and II with 95% intervals over folds (and the
paper's numbers beside ours when the run is on the real CY101 features, the only data they are
comparable with); training curves; confusion matrices; fetch per level with what each behavior alone
achieves; latent maps; behavior selection curves. Every figure is also written as PNG and SVG under
``RUN/report/``, and the category and fetch figures as ``RUN/category.png`` and ``RUN/fetch.png``.
Behaviors, categories, property types and levels are the run's catalog's (``RUN/catalog.json``). """

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from mosaic.baselines.published import published_category, published_fetch
from mosaic.catalog import Catalog
from mosaic.io import read_json, write_text
from mosaic.report.figures import report_figures
from mosaic.report.plots import chance, samples
from mosaic.report.tables import (
    baseline_rows,
    behavior_name,
    behavior_rows,
    category_notes,
    level_order,
    report_probe,
    shown_conditions,
)
from mosaic.rundir import RunDir, load_run_config
from mosaic.tasks.fetch import interval95


def _cell(mean: float | None, folds: list[float] | None = None) -> str:
    if mean is None:
        return "–"
    ci = interval95(folds) if folds else None
    return f"{mean:.1f}" + (f" ± {ci:.1f}" if ci is not None else "")


def _table(header: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def table_one_html(category: list[dict], baseline: list[dict], catalog: Catalog, paper: bool, probe: str = "mlp"
                   ) -> str:
    """Table I: a row per behavior of the catalog with results, then ``All behaviors``."""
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
    for b in behavior_rows(catalog):
        if not any((m, b) in idx for m in methods):
            continue
        row = [behavior_name(b, catalog)]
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


def table_two_html(fetch: list[dict], catalog: Catalog, paper: bool, wording: str = "original") -> str:
    """Table II: a row per level with results, a column per (condition, method) the catalog tells
    apart."""
    shown = shown_conditions(catalog)
    fetch = [r for r in fetch if r.get("wording", "original") == wording and r["condition"] in shown]
    keys = sorted({(r["condition"], r["method"]) for r in fetch})
    idx = {(r["condition"], r["method"], r["level"]): r for r in fetch}
    pub = published_fetch()
    levels = level_order({r["level"] for r in fetch}, catalog)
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


def _figures_html(folder: Path, figures: list[tuple[str, str, str]], section: str) -> str:
    """A section's figures, each its saved PNG embedded as a data URI."""
    return "".join(f'<figure><img alt="{html.escape(c)}" src="{_uri(folder / f"{n}.png")}"><figcaption>'
                   f"{html.escape(c)}</figcaption></figure>" for s, n, c in figures if s == section)


def _uri(png: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode()


CSS = """body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em;color:#222}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;
text-align:right}th{background:#f0f0f0}td:first-child{text-align:left}figure{margin:1em 0}
img{max-width:100%}pre{background:#f7f7f7;padding:0.5em;font-size:11px;overflow-x:auto}"""


def build_report(run_path: str | Path, out: str | Path | None = None, latent_behavior: str | None = None) -> Path:
    """Write the report of a finished run (default ``RUN/report.html``) from what is saved in it:
    its results, catalog, config, the Sinapov baseline's rows (``RUN/baselines``), and the figures
    under ``RUN/report`` where their index is up to date (else drawn here, see
    ``mosaic.report.figures``). ``latent_behavior``: of the latent maps (default the run's first
    interactive behavior). Returns the page's path."""
    run = RunDir(run_path)
    out = Path(out) if out else run.root / "report.html"
    category, fetch = run.read_rows("category"), run.read_rows("fetch")
    if not category and not fetch:
        raise FileNotFoundError(f"{run.root} has no results yet; run mosaic evaluate category/fetch first")
    figures, latent_notes, need = report_figures(run.root, latent_behavior)
    write_text(out, "\n".join(_page(run, category, fetch, figures, latent_notes, need)))
    return out


def _page(run: RunDir, category: list[dict], fetch: list[dict], figures: list, latent_notes: list[str],
          need: list[str]) -> list[str]:
    incomparable = load_run_config(run.root).not_paper_comparable_because()
    paper = incomparable is None
    catalog = run.catalog()

    def figs(section: str) -> str:
        return _figures_html(run.root / "report", figures, section)

    return [
        f"<!doctype html><html><head><meta charset='utf-8'><title>mosaic report: {html.escape(run.root.name)}"
        f"</title><style>{CSS}</style></head><body>",
        f"<h1>mosaic report: {html.escape(str(run.root))}</h1>",
        "<p>" + ("The paper's columns are the published CY101 numbers (Tatiya et al.), comparable with this run."
                 if paper else f"This run {html.escape(incomparable)}: the paper's numbers are not shown, since they "
                 "are not comparable.")
        + " Intervals: 95% t-intervals over folds (fetch: over folds x command seeds). Method 'text-reference' "
        "(older runs: 'ceiling'): every representation replaced by its object's mean training target; a reference, "
        "not an upper bound (learned models beat it on some levels).</p>",
        "<h2>Table I: category recognition (%)</h2>",
        table_one_html(category, baseline_rows(run), catalog, paper, report_probe(category)) if category else "",
        "".join(f"<p>{html.escape(n)}</p>" for n in category_notes(category)),  # what the probes read, how
        figs("category"),  # "All behaviors" was weighed: under Table I
        "<h2>Table II: fetch object, target selected (%)</h2>", table_two_html(fetch, catalog, paper) if fetch else "",
        ("<h3>Table II with the commands paraphrased</h3>" + table_two_html(fetch, catalog, False, "paraphrase"))
        if any(r.get("wording") == "paraphrase" for r in fetch) else "",
        figs("fetch"),
        "<h2>Training curves</h2>", figs("curves"),
        "<h2>Confusion matrices</h2>", figs("confusion"),
        "<h2>Latent maps</h2>", "".join(f"<p>{html.escape(n)}</p>" for n in latent_notes), figs("latent"),
        "<h2>Behavior selection</h2>", "".join(f"<p>{html.escape(n)}</p>" for n in need), figs("selection"),
        "<h2>Config and versions</h2>", f"<pre>{html.escape(json.dumps(read_json(run.config_path), indent=2))}</pre>",
        "</body></html>",
    ]
