"""The paper's two result tables in Markdown, with the published numbers beside ours."""

from __future__ import annotations

from mosaic.baselines.published import FETCH_LEVELS, published_category, published_fetch
from mosaic.catalog import BEHAVIORS, behavior_display

#: Table I's row order (as the paper: look, then the interactive behaviors, press last).
TABLE_I_ORDER = ("look", "grasp", "hold", "lift_slow", "low_drop", "poke", "push", "shake", "tap", "crush", "all")


def _cell(mean: float | None, std: float | None = None) -> str:
    if mean is None:
        return "-"
    return f"{mean:.1f} ± {std:.1f}" if std is not None else f"{mean:.1f}"


def combine_note(category: list[dict]) -> str | None:
    """How Table I's "All behaviors" row combined the behaviors, as its rows record it (said under the table:
    it need not be the paper's rule); None without such a row."""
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
    """What the category probes read, as the rows record it (None where they do not say, or disagree)."""
    kinds = {r["features"] for r in category if "features" in r}
    if len(kinds) != 1:
        return None
    if kinds.pop() == "fused":
        return ("Probes read each trial's fused vector, before the model's head projects it into the text space "
                "(--probe-features unified: the unified representation, as the paper).")
    return "Probes read each trial's unified representation (the paper's)."


def category_notes(category: list[dict]) -> list[str]:
    """The notes under Table I: what the probes read and how "All behaviors" combined the behaviors."""
    return [n for n in (features_note(category), combine_note(category)) if n]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _index(rows: list[dict], probe: str) -> dict[tuple[str, str], dict]:
    return {(r["method"], r["behavior"]): r for r in rows if r.get("probe", probe) == probe}


def table_one(category: list[dict], baseline: list[dict] | None = None, probe: str = "mlp", paper: bool = True) -> str:
    """Table I: category recognition accuracy (%) per behavior; (paper) = published, (ours) = this run.
    ``paper=False`` (data that is not the real CY101 features) leaves the published columns out."""
    pub = published_category()
    ours = _index(category, probe)
    base = {r["behavior"]: r for r in (baseline or []) if "modality" not in r}
    header = ["Behavior", "Sinapov 2014 (paper)", "Sinapov 2014 (ours)", "Tatiya 2019 (paper)",
              "MOSAIC-w/o-SA (paper)", "MOSAIC-w/o-SA (ours)", "MOSAIC (paper)", "MOSAIC (ours)"]
    rows = []
    order = [b for b in TABLE_I_ORDER if b == "all" or b in BEHAVIORS]
    for b in order:
        name = "All behaviors" if b == "all" else behavior_display(b).capitalize()
        row = [name]
        row.append(_cell(*(pub["sinapov2014"].get(b) or (None,))))
        row.append(_cell(base[b]["mean"], base[b]["std"]) if b in base else "-")
        row.append(_cell(*(pub["tatiya2019"].get(b) or (None,))))
        for method in ("mosaic-w/o-sa", "mosaic"):
            row.append(_cell(*(pub[method].get(b) or (None,))))
            r = ours.get((method, b))
            row.append(_cell(r["mean"], r["std"]) if r else "-")
        rows.append(row)
    # off-CY101 (or off the test folds): no published columns; no baseline run: no column of dashes for it
    keep = [i for i, h in enumerate(header) if (paper or "(paper)" not in h) and (base or h != "Sinapov 2014 (ours)")]
    header, rows = [header[i] for i in keep], [[r[i] for i in keep] for r in rows]
    return markdown_table(header, rows)


def table_probes(category: list[dict]) -> str:
    """Ours with the paper's MLP probe against a true linear probe."""
    methods = sorted({r["method"] for r in category})
    probes = sorted({r["probe"] for r in category})
    idx = {(r["method"], r["behavior"], r["probe"]): r for r in category}
    header = ["Behavior"] + [f"{m} ({p})" for m in methods for p in probes]
    rows = []
    for b in TABLE_I_ORDER:
        cells = [idx.get((m, b, p)) for m in methods for p in probes]
        if any(cells):
            name = "All behaviors" if b == "all" else behavior_display(b).capitalize()
            rows.append([name] + [_cell(c["mean"], c["std"]) if c else "-" for c in cells])
    return markdown_table(header, rows)


def fetch_cell(row: dict | None) -> str:
    """A fetch row's mean target rate with its 95% interval over folds x command seeds, when it has one."""
    if row is None:
        return "-"
    ci = row.get("interval95")
    return f"{row['target']:.1f}" + (f" ± {ci:.1f}" if ci is not None else "")


def _label(condition: str, method: str) -> str:
    names = {"mosaic-w/o-sa": "w/o-SA", "mosaic": "MOSAIC", "ceiling": "ceiling"}
    return f"{condition.capitalize()} {names.get(method, method)}"


def table_two(fetch: list[dict], wording: str = "original", paper: bool = True) -> str:
    """Table II: fetch-object target selection (%) per level; (paper) = published, (ours) = this run (mean ± 95%
    interval over folds x command seeds); then this run's other columns (the ceiling, the ``all`` condition).
    ``paper=False`` leaves the published columns out. ``chance`` is 1 / (1 + the level's distractors)."""
    pub = published_fetch()
    rows_w = [r for r in fetch if r.get("wording", "original") == wording]
    ours = {(r["condition"], r["method"], r["commands"]): r for r in rows_w}
    cols = [(c, m) for c in ("look", "interactive") for m in ("mosaic-w/o-sa", "mosaic")]
    order = {"look": 0, "interactive": 1, "all": 2}
    extra = sorted({(r["condition"], r["method"]) for r in rows_w} - set(cols),
                   key=lambda cm: (cm[1] == "ceiling", order.get(cm[0], 3), cm))
    header = ["Level", "chance"]
    for c, m in cols:
        header += [f"{_label(c, m)} (paper)", f"{_label(c, m)} (ours)"]
    header += [f"{_label(c, m)} (ours)" for c, m in extra]
    n_distractors = {r["commands"]: len(r["distractors"]) for r in rows_w}
    rows = []
    for lvl in FETCH_LEVELS:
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
    """How the fetch rows were scored (``centred`` rows: the mean training target and generic-command embedding
    removed), where the rows say."""
    kinds = {r["centred"] for r in fetch if "centred" in r}
    if len(kinds) != 1:
        return None
    return ("Scored centred: the fold's mean training target removed from the representations and the mean "
            "generic-command embedding from the commands." if kinds.pop() else "Scored uncentred (plain cosine).")


def render_tables(category: list[dict], fetch: list[dict], baseline: list[dict] | None = None,
                  paper: bool = True) -> str:
    """Both tables; ``paper=False`` for data whose numbers are not comparable with the paper's (not CY101)."""
    parts = ["## Table I: category recognition accuracy (%), mean ± std over 5 object folds (MLP probe)", "",
             table_one(category, baseline, paper=paper), ""]
    parts += [x for n in category_notes(category) for x in (n, "")]
    if len({r["probe"] for r in category}) > 1:
        parts += ["### Probes: the paper's MLP probe and a linear probe", "", table_probes(category), ""]
    parts += ["## Table II: fetch object, target selection (%), mean ± 95% interval over folds x command seeds", "",
              table_two(fetch, paper=paper), "", *([scoring, ""] if (scoring := scoring_note(fetch)) else [])]
    if any(r.get("wording") == "paraphrase" for r in fetch):
        parts += ["### Table II with the commands paraphrased (same targets and distractors)", "",
                  table_two(fetch, "paraphrase", paper), ""]
    return "\n".join(parts)
