"""Object folds: the splits a dataset's catalog carries, made by a rule (:func:`kfold_splits`: k
folds by object within category, any count >= 2 per category; :func:`leave_one_out_splits`) or read
from a splits file (:func:`read_splits_file`, the format of CY101's ``objects_splits.yaml``).
CY101's are ``kfold`` with k = 5: in fold k the k-th object (alphabetical) of each category is the
test object. """

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mosaic.catalog.objects import Catalog


@dataclass(frozen=True)
class Fold:
    index: int
    train: tuple[str, ...]
    test: tuple[str, ...]


class SplitError(ValueError):
    """A split rule cannot be applied (a category with too few objects) or a splits file is
    malformed."""


def kfold_splits(catalog: Catalog, k: int | None = None) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
    """k folds by object within category: fold j tests objects j, j + k, ... (alphabetical) of every
    category.

    ``k`` defaults to the smallest category's object count (every object is tested once, every fold
    tests one object or more of every category); each category needs ``max(k, 2)`` objects or
    more."""
    counts = {c: len(catalog.objects_of(c)) for c in catalog.categories}
    k = min(counts.values()) if k is None and counts else k
    if k is None or k < 2:
        k = 2
    few = [f"{c} ({n})" for c, n in counts.items() if n < k]
    if few:
        raise SplitError(f"{k} folds by object within category need {k} objects per category; too few: "
                         f"{', '.join(few)}")
    out = []
    for j in range(k):
        test = sorted(o for c in catalog.categories for i, o in enumerate(catalog.objects_of(c)) if i % k == j)
        out.append((tuple(n for n in catalog.names if n not in test), tuple(test)))
    return tuple(out)


def leave_one_out_splits(catalog: Catalog) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
    """One fold per object (alphabetical): it is tested, every other object trains; its category
    needs another."""
    few = [c for c in catalog.categories if len(catalog.objects_of(c)) < 2]
    if few:
        raise SplitError(f"leave-one-object-out needs 2 objects per category; too few: {', '.join(few)}")
    return tuple((tuple(n for n in catalog.names if n != o), (o,)) for o in catalog.names)


def read_splits_file(path, catalog: Catalog) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
    """Splits from a YAML/JSON file: ``{fold_<k> | <k>: {train: [objects], test: [objects]}}``
    (CY101's ``objects_splits.yaml`` form); unknown objects, overlaps and missing keys are errors
    naming the file."""
    from pathlib import Path

    from mosaic.io import DocumentError, read_yaml

    p = Path(path)
    try:  # bounded: an alias bomb or a deeply nested file is refused, never expanded
        doc = read_yaml(p)  # a JSON splits file is YAML too
    except (OSError, DocumentError) as e:
        raise SplitError(f"{p}: cannot read the splits file ({e})") from e
    if not isinstance(doc, dict) or not doc:
        raise SplitError(f"{p}: expected a mapping fold_<k> -> {{train: [...], test: [...]}}")
    out = []
    for key in sorted(doc, key=lambda x: int(str(x).removeprefix("fold_")) if str(x).removeprefix("fold_").isdigit()
                      else -1):
        entry = doc[key]
        if not str(key).removeprefix("fold_").isdigit() or not isinstance(entry, dict):
            raise SplitError(f"{p}: {key}: expected fold_<k>: {{train: [...], test: [...]}}")
        parts = []
        for part in ("train", "test"):
            names = entry.get(part)
            if not isinstance(names, list) or not names:
                raise SplitError(f"{p}: {key}.{part} must be a non-empty list of objects")
            unknown = [str(o) for o in names if o not in catalog.objects]
            if unknown:
                raise SplitError(f"{p}: {key}.{part}: unknown objects {', '.join(unknown[:5])}")
            parts.append(tuple(sorted(map(str, names))))
        both = set(parts[0]) & set(parts[1])
        if both:
            raise SplitError(f"{p}: {key}: objects both in train and test: {', '.join(sorted(both)[:5])}")
        out.append((parts[0], parts[1]))
    return tuple(out)


def make_folds(catalog: Catalog) -> list[Fold]:
    """The catalog's folds (its splits); a catalog without splits (new objects to embed) has none to
    train."""
    if not catalog.splits:
        raise SplitError(f"the {catalog.name} catalog has no folds (its objects come without training splits)")
    return [Fold(index=i, train=tuple(tr), test=tuple(sorted(te))) for i, (tr, te) in enumerate(catalog.splits)]


def split_holdout(train: tuple[str, ...], per_category: int, seed: int, catalog: Catalog) -> tuple[list, list]:
    """Hold out ``per_category`` training objects of each category (seeded) -> (fit, holdout); a
    category with no more than ``per_category`` objects holds none out. For early stopping, and for
    validation folds."""
    if per_category <= 0:
        return list(train), []
    rng = np.random.default_rng(seed)
    held: list[str] = []
    for cat in catalog.categories:
        members = [o for o in train if catalog.category_of(o) == cat]
        if len(members) > per_category:
            held += [str(o) for o in rng.choice(members, per_category, replace=False)]
    return [o for o in train if o not in held], sorted(held)


#: added to a fold's index to seed its validation split (apart from the early-stopping split's
#: seeds)
VALIDATION_SEED = 7_000_003


def validation_catalog(catalog: Catalog, per_category: int, seed: int = 0) -> Catalog:
    """``catalog`` with validation folds: fold k trains on its training objects less
    ``per_category`` of each category, held out (seeded by ``seed`` and k) as the objects it is
    evaluated on; its test objects are in neither part, so nothing evaluated on this catalog has
    seen or scored them. For choosing settings on held-out training objects, never on test
    objects."""
    splits = []
    for f in make_folds(catalog):
        fit, held = split_holdout(f.train, per_category, seed + VALIDATION_SEED + f.index, catalog)
        if not held or not fit:
            most = max(sum(catalog.category_of(o) == c for o in f.train) for c in catalog.categories)
            raise SplitError(f"fold {f.index}: cannot hold out {per_category} training objects per category "
                             f"(its categories have at most {most}, and one must stay to train on); use a smaller "
                             "validation count")
        splits.append((tuple(fit), tuple(held)))
    return dataclasses.replace(catalog, splits=tuple(splits))


def n_folds(catalog: Catalog) -> int:
    """How many folds the catalog's data has."""
    return len(catalog.splits)


def get_fold(k: int, catalog: Catalog) -> Fold:
    folds = make_folds(catalog)
    if not 0 <= k < len(folds):
        raise ValueError(f"fold {k} out of range 0..{len(folds) - 1}")
    return folds[k]


def resolve_folds(spec: str | list[int] | None, catalog: Catalog) -> list[int]:
    """``"0,2"``, a list, or ``"all"``/None (every fold) -> fold indices of the catalog's folds."""
    count = n_folds(catalog)
    if spec is None or spec == "all":
        return list(range(count))
    items = spec.split(",") if isinstance(spec, str) else spec
    out = [int(x) for x in items]
    for k in out:
        if not 0 <= k < count:
            raise ValueError(f"fold {k} out of range 0..{count - 1} (the {catalog.name} dataset has {count} folds)")
    return out
