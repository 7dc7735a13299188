"""The paper's two result tables in Markdown, with the published numbers beside ours; rows, columns
and names from the run's catalog."""

from __future__ import annotations

from pathlib import Path

from mosaic.baselines.published import (
    FETCH_LEVELS,
    published_behaviors,
    published_category,
    published_fetch,
)
from mosaic.catalog import Catalog, behavior_display, n_folds
from mosaic.io import read_json, write_text
from mosaic.rundir import RunDir, load_run_config
from mosaic.tasks.fetch import conditions_of


def behavior_rows(catalog: Catalog) -> list[str]:
    """Table I's rows: the catalog's behaviors (those in the paper's table first, in its order),
    then ``all``."""
    names = catalog.behavior_names
    paper = [b for b in published_behaviors() if b in names]
    return paper + [b for b in names if b not in paper] + ["all"]


def behavior_name(behavior: str, catalog: Catalog) -> str:
    """A Table I row's name: ``All behaviors`` or the behavior's display name in the catalog."""
    return "All behaviors" if behavior == "all" else behavior_display(behavior, catalog)


def level_order(levels, catalog: Catalog) -> list[str]:
    """Fetch levels (``L1``..``L4``, ``L5/<type>``) in table order: by level, L5 by the catalog's
    property types."""
    types = list(catalog.property_types)

    def key(level: str) -> tuple:
        head, _, ptype = level.partition("/")
        return head, types.index(ptype) if ptype in types else len(types), ptype

    return sorted(set(levels), key=key)


def shown_conditions(catalog: Catalog) -> list[str]:
    """The fetch conditions worth a column (``conditions_of``): those with behaviors, each with
    other behaviors than every condition before it (no ``all`` column that repeats
    ``interactive``)."""
    out, seen = [], []
    for name, behaviors in conditions_of(catalog).items():
        if behaviors and set(behaviors) not in seen:
            out.append(name)
            seen.append(set(behaviors))
    return out


def report_probe(category: list[dict]) -> str:
    """The probe Table I and the figures show: the paper's ``mlp`` where the run has it, else the
    first."""
    probes = sorted({r["probe"] for r in category if "probe" in r})
    return "mlp" if "mlp" in probes or not probes else probes[0]


def probe_label(probe: str) -> str:
    """A probe's name in titles (``mlp`` -> ``MLP``)."""
    return {"mlp": "MLP"}.get(probe, probe)


def _cell(mean: float | None, std: float | None = None) -> str:
    if mean is None:
        return "-"
    return f"{mean:.1f} ± {std:.1f}" if std is not None else f"{mean:.1f}"


def combine_note(category: list[dict]) -> str | None:
    """How Table I's "All behaviors" row combined the behaviors, as its rows record it (said under
    the table: it need not be the paper's rule); None without such a row."""
    row = next((r for r in category if r["behavior"] == "all"), None)
    if row is None:
        return None
    start = "All behaviors: the interactive behaviors' class probabilities summed, each weighted by "
    if row.get("combine_power") is not None:
        return (start + "its reliability (the inner cross-validated accuracy, by object over the fold's training "
                f"objects, of a ridge classifier on its inputs, to the power {row['combine_power']:g}); the "
                "paper weighs by the probe's training accuracy (--combine train-accuracy).")
    return start + "its probe's training accuracy (the paper's rule)."


def features_note(category: list[dict]) -> str | None:
    """What the category probes read, as the rows record it (None where they do not say, or
    disagree)."""
    kinds = {r["features"] for r in category if "features" in r}
    if len(kinds) != 1:
        return None
    if kinds.pop() == "fused":
        return ("Probes read each trial's fused vector, before the model's head projects it into the text space "
                "(--probe-features unified: the unified representation, as the paper).")
    return "Probes read each trial's unified representation (the paper's)."


def category_notes(category: list[dict]) -> list[str]:
    """The notes under Table I: what the probes read and how "All behaviors" combined the
    behaviors."""
    return [n for n in (features_note(category), combine_note(category)) if n]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _index(rows: list[dict], probe: str) -> dict[tuple[str, str], dict]:
    return {(r["method"], r["behavior"]): r for r in rows if r.get("probe", probe) == probe}


def table_one(category: list[dict], catalog: Catalog, baseline: list[dict] | None = None, probe: str = "mlp",
              paper: bool = True) -> str:
    """Table I: category recognition accuracy (%) per behavior; (paper) = published, (ours) = this
    run. ``paper=False`` (data that is not the real CY101 features) leaves the published columns
    out."""
    pub = published_category()
    ours = _index(category, probe)
    base = {r["behavior"]: r for r in (baseline or []) if "modality" not in r}
    header = ["Behavior", "Sinapov 2014 (paper)", "Sinapov 2014 (ours)", "Tatiya 2019 (paper)",
              "MOSAIC-w/o-SA (paper)", "MOSAIC-w/o-SA (ours)", "MOSAIC (paper)", "MOSAIC (ours)"]
    rows = []
    for b in behavior_rows(catalog):
        row = [behavior_name(b, catalog).capitalize()]
        row.append(_cell(*(pub["sinapov2014"].get(b) or (None,))))
        row.append(_cell(base[b]["mean"], base[b]["std"]) if b in base else "-")
        row.append(_cell(*(pub["tatiya2019"].get(b) or (None,))))
        for method in ("mosaic-w/o-sa", "mosaic"):
            row.append(_cell(*(pub[method].get(b) or (None,))))
            r = ours.get((method, b))
            row.append(_cell(r["mean"], r["std"]) if r else "-")
        rows.append(row)
    # off-CY101 (or off the test folds): no published columns; no baseline run: no column of dashes
    # for it
    keep = [i for i, h in enumerate(header) if (paper or "(paper)" not in h) and (base or h != "Sinapov 2014 (ours)")]
    header, rows = [header[i] for i in keep], [[r[i] for i in keep] for r in rows]
    return markdown_table(header, rows)


def table_probes(category: list[dict], catalog: Catalog) -> str:
    """Ours with the paper's MLP probe against a true linear probe."""
    methods = sorted({r["method"] for r in category})
    probes = sorted({r["probe"] for r in category})
    idx = {(r["method"], r["behavior"], r["probe"]): r for r in category}
    header = ["Behavior"] + [f"{m} ({p})" for m in methods for p in probes]
    rows = []
    for b in behavior_rows(catalog):
        cells = [idx.get((m, b, p)) for m in methods for p in probes]
        if any(cells):
            name = behavior_name(b, catalog).capitalize()
            rows.append([name] + [_cell(c["mean"], c["std"]) if c else "-" for c in cells])
    return markdown_table(header, rows)


def fetch_cell(row: dict | None) -> str:
    """A fetch row's mean target rate with its 95% interval over folds x command seeds, when it has
    one."""
    if row is None:
        return "-"
    ci = row.get("interval95")
    return f"{row['target']:.1f}" + (f" ± {ci:.1f}" if ci is not None else "")


def _label(condition: str, method: str) -> str:
    # "ceiling": what older runs called the text reference
    names = {"mosaic-w/o-sa": "w/o-SA", "mosaic": "MOSAIC", "ceiling": "text reference",
             "text-reference": "text reference"}
    return f"{condition.capitalize()} {names.get(method, method)}"


def table_two(fetch: list[dict], catalog: Catalog, wording: str = "original", paper: bool = True) -> str:
    """Table II: fetch-object target selection (%) per level; (paper) = published, (ours) = this run
    (mean ± 95% interval over folds x command seeds); then this run's other columns (the text reference,
    the ``all`` condition). ``paper=False`` leaves the published columns out (and the paper's levels
    this run lacks); a condition ``shown_conditions`` leaves out has no column. ``chance`` is 1 / (1
    + the level's distractors)."""
    pub = published_fetch()
    rows_w = [r for r in fetch if r.get("wording", "original") == wording]
    ours = {(r["condition"], r["method"], r["level"]): r for r in rows_w}
    shown = shown_conditions(catalog)
    cols = [(c, m) for c, m in pub if c in shown]  # the paper's columns, those the catalog tells apart
    order = {c: i for i, c in enumerate(conditions_of(catalog))}
    extra = sorted({(r["condition"], r["method"]) for r in rows_w if r["condition"] in shown} - set(cols),
                   key=lambda cm: (cm[1] in ("ceiling", "text-reference"), order.get(cm[0], 3), cm))
    header = ["Level", "chance"]
    for c, m in cols:
        header += [f"{_label(c, m)} (paper)", f"{_label(c, m)} (ours)"]
    header += [f"{_label(c, m)} (ours)" for c, m in extra]
    n_distractors = {r["level"]: len(r["distractors"]) for r in rows_w}
    rows = []
    for lvl in level_order(set(n_distractors) | set(FETCH_LEVELS if paper else ()), catalog):
        row = [lvl.replace("_", " ")]
        row.append(f"{100 / (1 + n_distractors[lvl]):.0f}" if lvl in n_distractors else "-")
        for c, m in cols:
            row.append(_cell(pub.get((c, m), {}).get(lvl)))
            row.append(fetch_cell(ours.get((c, m, lvl))))
        row += [fetch_cell(ours.get((c, m, lvl))) for c, m in extra]
        rows.append(row)
    if not paper:
        keep = [i for i, h in enumerate(header) if "(paper)" not in h]
        header, rows = [header[i] for i in keep], [[r[i] for i in keep] for r in rows]
    return markdown_table(header, rows)


def scoring_note(fetch: list[dict]) -> str | None:
    """How the fetch rows were scored (``centred`` rows: the mean training target and
    generic-command embedding removed), where the rows say."""
    kinds = {r["centred"] for r in fetch if "centred" in r}
    if len(kinds) != 1:
        return None
    return ("Scored centred: the fold's mean training target removed from the representations and the mean "
            "generic-command embedding from the commands." if kinds.pop() else "Scored uncentred (plain cosine).")


def render_tables(category: list[dict], fetch: list[dict], catalog: Catalog, baseline: list[dict] | None = None,
                  paper: bool = True) -> str:
    """Both tables of the catalog's dataset; ``paper=False`` for data whose numbers are not
    comparable with the paper's (not the real CY101 features)."""
    probe = report_probe(category)
    parts = [f"## Table I: category recognition accuracy (%), mean ± std over {n_folds(catalog)} object folds "
             f"({probe_label(probe)} probe)", "", table_one(category, catalog, baseline, probe, paper), ""]
    parts += [x for n in category_notes(category) for x in (n, "")]
    if len({r["probe"] for r in category}) > 1:
        parts += ["### Probes: the paper's MLP probe and a linear probe", "", table_probes(category, catalog), ""]
    parts += ["## Table II: fetch object, target selection (%), mean ± 95% interval over folds x command seeds", "",
              table_two(fetch, catalog, paper=paper), "", *([scoring, ""] if (scoring := scoring_note(fetch)) else [])]
    if any(r.get("wording") == "paraphrase" for r in fetch):
        parts += ["### Table II with the commands paraphrased (same targets and distractors)", "",
                  table_two(fetch, catalog, "paraphrase", paper), ""]
    return "\n".join(parts)


def baseline_rows(run: RunDir) -> list[dict]:
    """The Sinapov 2014 baseline's category rows saved in the run (``RUN/baselines/sinapov2014``);
    [] without."""
    path = run.root / "baselines" / "sinapov2014" / "results" / "category.json"
    return read_json(path) if path.exists() else []


def write_tables(run_path: str | Path) -> str:
    """Both tables of a run, from the results, baseline and catalog saved in it, written to
    ``RUN/tables.md``; returns their text."""
    run = RunDir(run_path)
    paper = load_run_config(run.root).paper_comparable()
    tables = render_tables(run.read_rows("category"), run.read_rows("fetch"), run.catalog(), baseline_rows(run),
                           paper=paper)
    write_text(run.root / "tables.md", tables)
    return tables
