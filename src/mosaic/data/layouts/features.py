"""Load the CY101 hand-crafted features (Sinapov et al. 2014):
``features/<behavior>_<modality>.txt``."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mosaic.catalog import BEHAVIORS, N_TRIALS, Catalog, check_behavior, load_catalog
from mosaic.data.behavior_data import BehaviorData, BehaviorReport, assemble
from mosaic.paths import require_features_dir

#: The input transforms of CY101 features (``DatasetConfig.transforms`` left at None): the colour
#: feature is a 512-bin (8 x 8 x 8) pixel-count histogram of a few thousand pixels, mostly empty
#: bins, whose total scales with the object's size in the frame; its three per-channel marginals,
#: Hellinger-mapped, keep the colour in 24 filled bins. Chosen on validation folds
#: (benchmarks/bench_look.py --transforms). The Sinapov 2014 baseline keeps its published recipe
#: (raw counts).
DEFAULT_TRANSFORMS: dict[str, str] = {"color": "colour-marginals"}

_ROW_NAME = re.compile(r"^(?P<object>.+)_t(?P<trial>\d+)$")


class FeatureFileError(ValueError):
    """A feature file that cannot be used at all."""


@dataclass
class ModalityTable:
    """One parsed feature file: rows by (object, trial), plus what was wrong with it."""

    name: str
    dim: int
    rows: dict[tuple[str, int], np.ndarray]
    nan_values: int = 0
    dropped_rows: list[str] = field(default_factory=list)
    excluded_rows: list[str] = field(default_factory=list)


def modality_files(features_dir: Path, behavior: str) -> dict[str, Path]:
    """``{modality: path}`` of a behavior's feature files."""
    behavior = check_behavior(behavior, load_catalog())
    found = {}
    for p in sorted(features_dir.glob(f"{behavior}_*.txt")):
        mod = p.stem[len(behavior) + 1:]
        # ``lift_slow_audio`` must not be taken as ``lift`` + ``slow_audio``; no behavior prefixes
        # another here
        if "_" in mod:
            continue
        if not p.resolve().is_relative_to(features_dir.resolve()):
            raise FeatureFileError(f"{p} links outside the data folder {features_dir}; refused")
        found[mod] = p
    return found


def parse_feature_file(path: Path, catalog: Catalog) -> ModalityTable:
    """Parse one file. Ragged rows (wrong field count) are dropped, ``no_object`` and unknown rows
    excluded."""
    try:
        text = path.read_text()
    except OSError as e:
        raise FeatureFileError(f"cannot read {path}: {e}") from e
    except UnicodeDecodeError as e:  # binary garbage: say which file, not where the decoder stopped
        raise FeatureFileError(f"{path} is not a text feature file (byte {e.start} is not UTF-8)") from e
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise FeatureFileError(f"{path} is empty")
    fields = [ln.split(",") for ln in lines]
    counts = np.array([len(f) for f in fields])
    values, n = np.unique(counts, return_counts=True)
    width = int(values[np.argmax(n)])
    if width < 2:
        raise FeatureFileError(f"{path}: rows have no feature values")
    mod = path.stem.split("_")[-1]
    table = ModalityTable(name=mod, dim=width - 1, rows={})
    for f in fields:
        name = f[0].strip()
        m = _ROW_NAME.match(name)
        if len(f) != width:
            table.dropped_rows.append(f"{mod}:{name}")
            continue
        if m is None:
            table.dropped_rows.append(f"{mod}:{name}")
            continue
        obj, trial = m["object"], int(m["trial"])
        if obj not in catalog.objects:
            table.excluded_rows.append(f"{mod}:{name}")
            continue
        try:
            vec = np.array(f[1:], dtype=np.float64)
        except ValueError:
            table.dropped_rows.append(f"{mod}:{name}")
            continue
        if (obj, trial) in table.rows:
            table.dropped_rows.append(f"{mod}:{name} (duplicate)")
            continue
        # to float32 first: values beyond its range (e.g. 1e39) become inf there and must be NaN too
        with np.errstate(over="ignore"):
            vec32 = vec.astype(np.float32)
        vec32[~np.isfinite(vec32)] = np.nan
        table.rows[(obj, trial)] = vec32
        table.nan_values += int(np.isnan(vec32).sum())
    return table


def load_behavior(
    behavior: str, data: str | Path | None = None, catalog: Catalog | None = None
) -> BehaviorData:
    """Aligned arrays of one behavior: only trials present in every one of its modalities."""
    catalog = catalog or load_catalog()
    behavior = check_behavior(behavior, catalog)
    features_dir = require_features_dir(data)
    files = modality_files(features_dir, behavior)
    if not files:
        raise FeatureFileError(f"no feature files for behavior {behavior} in {features_dir}")
    tables = {m: parse_feature_file(p, catalog) for m, p in files.items()}
    common = set.intersection(*(set(t.rows) for t in tables.values()))
    keys = sorted(common)
    expected = [(o, k) for o in catalog.names for k in range(1, N_TRIALS + 1)]
    report = BehaviorReport(
        nan_values=sum(t.nan_values for t in tables.values()),
        dropped_rows=[r for t in tables.values() for r in t.dropped_rows],
        missing_trials=[f"{o}_t{k}" for o, k in expected if (o, k) not in common],
        excluded_rows=[r for t in tables.values() for r in t.excluded_rows],
    )
    return assemble(behavior, keys, {m: [t.rows[k] for k in keys] for m, t in tables.items()},
                    {m: (t.dim,) for m, t in tables.items()}, report)


def load_features(
    data: str | Path | None = None, behaviors: list[str] | None = None, catalog: Catalog | None = None
) -> dict[str, BehaviorData]:
    """All (or the named) behaviors of the CY101 feature set, keyed by file name (``press`` ->
    ``crush``)."""
    catalog = catalog or load_catalog()
    names = [check_behavior(b, catalog) for b in (behaviors or list(BEHAVIORS))]
    return {b: load_behavior(b, data, catalog) for b in dict.fromkeys(names)}



def features_catalog(config) -> Catalog:
    """The catalog of the features layout: CY101's."""
    return load_catalog()
