"""Objects, categories, properties, synonyms and folds of CY101."""

from mosaic.catalog.folds import (
    N_FOLDS,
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
    N_TRIALS,
    behavior_display,
    category_phrase,
    check_behavior,
    resolve_behaviors,
)
from mosaic.catalog.objects import PROPERTY_TYPES, Catalog, ObjectInfo, load_catalog, load_catalog_from

__all__ = [
    "BEHAVIORS", "INTERACTIVE_BEHAVIORS", "N_FOLDS", "N_TRIALS", "PROPERTY_TYPES", "Catalog", "Fold", "ObjectInfo",
    "behavior_display", "category_phrase", "check_behavior", "get_fold", "load_catalog", "load_catalog_from",
    "make_folds", "resolve_behaviors", "resolve_folds", "SplitError", "kfold_splits", "leave_one_out_splits", "n_folds",
    "read_splits_file", "split_holdout", "validation_catalog",
]
