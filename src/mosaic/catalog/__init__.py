"""A dataset's catalog (objects, categories, properties, synonyms, behaviors, folds); CY101's ships
here."""

from mosaic.catalog.cy101 import load_catalog, load_catalog_from
from mosaic.catalog.folds import (
    Fold,
    SplitError,
    get_fold,
    kfold_splits,
    leave_one_out_splits,
    make_folds,
    n_folds,
    read_splits_file,
    resolve_folds,
    split_holdout,
    validation_catalog,
)
from mosaic.catalog.names import (
    BEHAVIORS,
    INTERACTIVE_BEHAVIORS,
    N_FOLDS,
    N_TRIALS,
    PROPERTY_TYPES,
    behavior_display,
    check_behavior,
    resolve_behaviors,
)
from mosaic.catalog.objects import Catalog, ObjectInfo

__all__ = [
    "BEHAVIORS", "INTERACTIVE_BEHAVIORS", "N_FOLDS", "N_TRIALS", "PROPERTY_TYPES", "Catalog", "Fold", "ObjectInfo",
    "behavior_display", "check_behavior", "get_fold", "load_catalog", "load_catalog_from", "make_folds",
    "resolve_behaviors", "resolve_folds", "SplitError", "kfold_splits", "leave_one_out_splits", "n_folds",
    "read_splits_file", "split_holdout", "validation_catalog",
]
