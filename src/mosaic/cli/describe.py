"""``mosaic describe OBJECT``: the property descriptions an object is trained against."""

from __future__ import annotations

import argparse

from mosaic.cli import emit


def catalog_of(args):
    """The catalog named on the command line: a run's (``--run``, the one it was trained with), else the
    dataset's (``--data`` / ``--dataset``, the layout's default dataset when neither is given)."""
    if getattr(args, "run", None):
        if args.data or args.dataset:
            raise ValueError("give either --run or --data/--dataset, not both")
        from mosaic.rundir import RunDir

        return RunDir(args.run).catalog()
    from mosaic.config import DatasetConfig
    from mosaic.data.loading import dataset_catalog

    given = {k: v for k, v in (("layout", args.dataset), ("root", args.data)) if v is not None}
    return dataset_catalog(DatasetConfig(**given))


def add_catalog_args(p: argparse.ArgumentParser) -> None:
    """``--run`` or ``--data`` / ``--dataset``: whose objects, behaviors and property types a command uses."""
    from mosaic.registry import LAYOUTS

    p.add_argument("--run", help="a run directory: the catalog it was trained with")
    p.add_argument("--data", help="a dataset folder (e.g. a native dataset with its mosaic_dataset.json)")
    p.add_argument("--dataset", choices=LAYOUTS.names(), help="the layout of --data (e.g. native); default "
                                                                "features, the CY101 features")


def _describe(args) -> int:
    from mosaic.catalog import check_behavior
    from mosaic.text.descriptions import describe

    catalog = catalog_of(args)
    catalog.get(args.object)  # an unknown object is an error naming the catalog
    behaviors = [check_behavior(args.behavior, catalog)] if args.behavior else catalog.behavior_names
    out = {b: describe(args.object, b, args.n, args.seed, catalog=catalog) for b in behaviors}
    emit(out, args.json, "\n".join(t for ts in out.values() for t in ts))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("describe", help="print an object's property descriptions")
    s.add_argument("object")
    s.add_argument("--behavior", help="one behavior of the dataset (default: every one)")
    add_catalog_args(s)
    s.add_argument("-n", type=int, default=100)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_describe)
