"""``mosaic reproduce``: both fusions x folds x behaviors, both tasks, the paper's tables beside
ours."""

from __future__ import annotations

import argparse
import sys

from mosaic.cli import emit
from mosaic.cli.options import (
    add_dataset_args,
    add_train_args,
    run_config_from_args,
    with_tensorboard,
)


def _reproduce(args) -> int:
    from mosaic.config import RunConfig
    from mosaic.pipeline import reproduce

    cfg = with_tensorboard(run_config_from_args(args, RunConfig(out=args.out)), args.tensorboard)
    out = reproduce(cfg, progress=not args.json, sinapov=not args.no_baseline)
    print(f"run directory: {cfg.out} (report.html, tables.md, results/, config.json)", file=sys.stderr)
    emit({"category": out["category"], "fetch": out["fetch"], "baseline": out["baseline"]}, args.json,
         out["tables"])
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("reproduce", help="both fusions x every fold x behavior, both tasks, the paper's tables")
    add_dataset_args(r)
    r.add_argument("--out", required=True)
    add_train_args(r, fusion=False)
    r.add_argument("--no-baseline", action="store_true", help="skip the reproduced Sinapov 2014 column")
    r.add_argument("--json", action="store_true")
    r.add_argument("--tensorboard", metavar="DIR", help="the same as --log tensorboard:DIR: the training curves as "
                   "TensorBoard logs, written as the models train")
    r.set_defaults(func=_reproduce)
