"""``--run RUN`` or ``--data DIR [--dataset LAYOUT]``: where a command that needs only names finds
the dataset's catalog (``describe``, ``commands generate``)."""

from __future__ import annotations

import argparse

from mosaic.registry import LAYOUTS


def add_catalog_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--run", help="a run directory: its dataset's catalog (RUN/catalog.json)")
    p.add_argument("--data", help="a data folder (default: $MOSAIC_DATA or the per-user cache)")
    p.add_argument("--dataset", choices=LAYOUTS.names(), help="the data folder's layout (default: features)")


def catalog_from_args(args: argparse.Namespace):
    """The catalog of ``--run``'s dataset, else of the dataset ``--data``/``--dataset`` name."""
    if args.run:
        from mosaic.rundir import RunDir

        return RunDir(args.run).catalog()
    from mosaic.config import DatasetConfig
    from mosaic.data.loading import dataset_catalog

    given = {"layout": args.dataset} if args.dataset else {}
    return dataset_catalog(DatasetConfig(root=args.data, **given))
