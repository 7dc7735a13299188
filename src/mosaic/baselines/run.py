"""Run the Sinapov et al. (2014) baseline into a resumable run directory.

The run directory follows MOSAIC's conventions (``mosaic.rundir``): ``config.json`` (settings and
versions), ``results/{category,contexts}.{json,csv}`` and ``tables.md``, plus
``folds/fold_<k>.json`` (one per finished fold, reused when the configuration matches); every file
is written atomically.

A finished fold is also kept in the user cache (``$MOSAIC_CACHE/baselines/sinapov2014/``), keyed by
the content of the feature files, the fold's objects, the settings and this baseline's own source
and library versions: a later run on the same data (a new run directory, e.g. every ``reproduce``)
reads it instead of refitting its 1,200 SVMs, and any change to what the result depends on misses
the cache. """

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

from mosaic.paths import user_cache_dir
from mosaic.rundir import RunDir, versions

SCHEMA = 1


def _fingerprint(features_dir: Path, behaviors: list[str], config: dict) -> dict:
    """What a finished fold's result depends on; a fold file with another fingerprint is
    recomputed."""
    files = {p.name: p.stat().st_size for b in behaviors for p in sorted(features_dir.glob(f"{b}_*.txt"))
             if "_" not in p.stem[len(b) + 1:]}
    return {"schema": SCHEMA, "method": "sinapov2014", "config": config, "behaviors": behaviors,
            "data": str(features_dir.resolve()), "files": files}


def _cache_key(features_dir: Path, behaviors: list[str], config: dict) -> dict:
    """What every fold's cached result depends on, besides its objects: the feature files' content,
    the settings, this baseline's source and the libraries that fit it."""
    import numpy
    import sklearn

    from mosaic.baselines import sinapov
    from mosaic.config import DatasetConfig
    from mosaic.data.fingerprint import _sha256, fingerprint

    files = fingerprint(DatasetConfig(layout="features", root=str(features_dir.parent)), behaviors)
    return {"schema": SCHEMA, "config": config, "behaviors": behaviors,
            "files": {rel: f["sha256"] for rel, f in files.items()},
            "code": _sha256(Path(sinapov.__file__)), "versions": [numpy.__version__, sklearn.__version__]}


def _cache_path(key: dict, fold, labels: dict[str, str]) -> Path:
    """Where the user cache keeps one fold's result: named by a hash of the key and the fold's
    labelled objects."""
    doc = {**key, **{part: {o: labels[o] for o in sorted(getattr(fold, part))} for part in ("train", "test")}}
    digest = hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:32]
    return user_cache_dir() / "baselines" / "sinapov2014" / f"{digest}.json"


def _load_fold(path: Path, key: dict | None):
    """A saved fold result, or None where it is missing, unreadable or (``key``) saved for another
    key."""
    from mosaic.baselines.sinapov import FoldResult
    from mosaic.io import read_json

    try:
        doc = read_json(path)
        return FoldResult.from_json(doc["result"]) if key is None or doc.get("key") == key else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _pm(row: dict | None) -> str:
    return "–" if row is None else f"{row['mean']:.1f} ± {row['std']:.1f}"


def format_tables(category: list[dict], contexts: list[dict], folds: list[int], combined: list[str]) -> str:
    """Markdown: per-behavior accuracy beside the paper's Sinapov column, then behavior x
    modality."""
    from mosaic.baselines.published import published_category_mean
    from mosaic.catalog import behavior_display, load_catalog

    lines = [
        "# Sinapov et al. (2014) baseline: category recognition on CY101",
        "",
        f"Object folds {','.join(map(str, folds))} (test objects unseen in training); accuracy in % of test "
        "trials, mean ± std (population) over folds. The paper's column comes from its own protocol.",
        "",
        "| Behavior | Sinapov 2014 (paper) | Sinapov 2014 (ours) | Ours − paper |",
        "|---|---:|---:|---:|",
    ]
    for r in category:
        b = r["behavior"]
        paper = published_category_mean("sinapov2014", b)
        name = f"all ({len(combined)} behaviors)" if b == "all" else behavior_display(b, load_catalog())
        diff = "" if paper is None else f"{r['mean'] - paper:+.1f}"
        lines.append(f"| {name} | {'–' if paper is None else f'{paper:.1f}'} | {_pm(r)} | {diff} |")
    modalities = sorted({r["modality"] for r in contexts})
    cells = {(r["behavior"], r["modality"]): r for r in contexts}
    lines += ["", "## Single contexts (behavior × modality)", "",
              "| Behavior | " + " | ".join(modalities) + " |", "|---|" + "---:|" * len(modalities)]
    for b in dict.fromkeys(r["behavior"] for r in contexts):
        cells_b = " | ".join(_pm(cells.get((b, m))) for m in modalities)
        lines.append(f"| {behavior_display(b, load_catalog())} | {cells_b} |")
    return "\n".join(lines) + "\n"


def run_sinapov2014(
    data: str | Path | None,
    out: str | Path,
    folds: str | list[int] | None = None,
    behaviors: str | list[str] | None = None,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Run (or resume) the baseline into ``out``; returns the rows, the Markdown tables and what
    "all" combines."""
    from mosaic.baselines.sinapov import SinapovConfig, category_rows, context_rows, run_fold
    from mosaic.catalog import (
        BEHAVIORS,
        INTERACTIVE_BEHAVIORS,
        load_catalog,
        make_folds,
        resolve_behaviors,
        resolve_folds,
    )
    from mosaic.data.layouts.features import load_features
    from mosaic.io import write_json, write_text
    from mosaic.paths import require_features_dir

    say = progress or (lambda msg: None)
    features_dir = require_features_dir(data)
    chosen = set(resolve_behaviors(behaviors, load_catalog()))
    names = [b for b in BEHAVIORS if b in chosen]
    if not names:
        raise ValueError("no behaviors selected")
    fold_ids = sorted(set(resolve_folds(folds, load_catalog())))
    combine = [b for b in names if b in INTERACTIVE_BEHAVIORS]
    config = SinapovConfig(seed=seed)
    key = _fingerprint(features_dir, names, config.to_json())
    run = RunDir(out)
    out = run.root
    write_json(run.config_path, {
        "config": {"method": "sinapov2014", "data": str(features_dir.parent), "out": str(out), "folds": fold_ids,
                   "behaviors": names, "seed": seed, "svm": config.to_json(), "all_combines": combine},
        "versions": versions(),
        "fingerprint": key,
    })
    catalog = load_catalog()
    all_folds = make_folds(catalog)
    labels = {o: catalog.category_of(o) for o in catalog.names}
    loaded = cache_key = None
    results = []
    for k in fold_ids:
        path = out / "folds" / f"fold_{k}.json"
        fold = all_folds[k]
        result = _load_fold(path, key)
        if result is not None:
            say(f"fold {k}: reused {path}")
            results.append(result)
            continue
        if cache_key is None:
            cache_key = _cache_key(features_dir, names, config.to_json())
        cached = _cache_path(cache_key, fold, labels)
        result = _load_fold(cached, None)
        if result is not None:
            say(f"fold {k}: reused {cached}")
        else:
            if loaded is None:
                loaded = load_features(features_dir.parent, names, catalog)
            result = run_fold(loaded, fold.train, fold.test, labels, config, k, combine, say)
            write_json(cached, {"result": result.to_json()})
            say(f"fold {k}: done")
        write_json(path, {"key": key, "result": result.to_json()})
        results.append(result)
    category, contexts = category_rows(results), context_rows(results)
    run.write_rows("category", category)
    run.write_rows("contexts", contexts)
    tables = format_tables(category, contexts, fold_ids, combine)
    write_text(out / "tables.md", tables)
    return {"category": category, "contexts": contexts, "tables": tables, "all_combines": combine}
