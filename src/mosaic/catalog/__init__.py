"""Objects, categories, properties, synonyms and folds of CY101."""

from mosaic.catalog.folds import N_FOLDS, Fold, get_fold, make_folds, parse_folds
from mosaic.catalog.names import (
    BEHAVIORS,
    INTERACTIVE_BEHAVIORS,
    N_TRIALS,
    behavior_display,
    category_phrase,
    check_behavior,
    parse_behaviors,
)
from mosaic.catalog.objects import PROPERTY_TYPES, Catalog, ObjectInfo, load_catalog, load_catalog_from

__all__ = [
    "BEHAVIORS", "INTERACTIVE_BEHAVIORS", "N_FOLDS", "N_TRIALS", "PROPERTY_TYPES", "Catalog", "Fold", "ObjectInfo",
    "behavior_display", "category_phrase", "check_behavior", "get_fold", "load_catalog", "load_catalog_from",
    "make_folds", "parse_behaviors", "parse_folds",
]
