"""CY101's catalog, shipped inside the package: its 100 objects, 20 categories, 10 behaviors and 5
folds."""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from importlib import resources
from pathlib import Path

from mosaic.catalog.folds import kfold_splits
from mosaic.catalog.names import (
    BEHAVIOR_DISPLAY,
    BEHAVIORS,
    CATEGORY_PHRASES,
    CATEGORY_SYNONYMS,
    INTERACTIVE_BEHAVIORS,
    L5_TYPES,
    N_FOLDS,
)
from mosaic.catalog.objects import Catalog, _parse


def load_catalog_from(properties_json: Path, synonyms_json: Path) -> Catalog:
    """A CY101-shaped catalog (its behaviors and property types) of other objects, from files of the
    format of CY101's ``properties.json`` and ``synonyms.json``; without folds (objects to embed
    need none)."""
    return _with_cy101_names(_parse(json.loads(Path(properties_json).read_text()),
                                    json.loads(Path(synonyms_json).read_text())), splits=False)


def _with_cy101_names(base: Catalog, splits: bool = True) -> Catalog:
    named = dataclasses.replace(base, behaviors={b: BEHAVIOR_DISPLAY.get(b, b) for b in BEHAVIORS},
                                interactive=INTERACTIVE_BEHAVIORS, name="cy101",
                                category_phrases=dict(CATEGORY_PHRASES), category_synonyms=dict(CATEGORY_SYNONYMS),
                                fetch_types=L5_TYPES)
    return dataclasses.replace(named, splits=kfold_splits(named, N_FOLDS)) if splits else named


@lru_cache(maxsize=1)
def load_catalog() -> Catalog:
    """The CY101 catalog shipped inside the package: 100 objects of 20 categories, its 10 behaviors,
    5 folds."""
    root = resources.files("mosaic.catalog") / "resources"
    return _with_cy101_names(_parse(
        json.loads((root / "properties.json").read_text()), json.loads((root / "synonyms.json").read_text())
    ))
