"""``mosaic export``: bundle one method's trained models of a run into a folder to load, share and
fetch with."""

from __future__ import annotations

import argparse
import sys


def _export(args) -> int:
    from mosaic.artifacts import export_model
    from mosaic.rundir import load_run_config

    fold = args.fold
    if args.all_objects and not load_run_config(args.run).all_objects:
        raise ValueError(f"{args.run} was not trained with --all-objects; pass --fold K instead")
    out = export_model(args.run, args.out, args.method, 0 if args.all_objects else fold)
    print(f"exported to {out} (load with mosaic.load_model, or mosaic fetch --model {out} --trials ...)",
          file=sys.stderr)
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    e = sub.add_parser("export", help="bundle a run's models of one method (one per behavior) into a folder")
    e.add_argument("run", help="the run directory")
    e.add_argument("--out", required=True, help="the model folder to write")
    e.add_argument("--method", help="mosaic or mosaic-w/o-sa (default: the first trained)")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--fold", type=int, help="the fold whose models to export (default: 0)")
    g.add_argument("--all-objects", action="store_true", help="the models of a run trained with --all-objects")
    e.set_defaults(func=_export)
