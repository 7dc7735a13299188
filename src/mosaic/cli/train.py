"""``mosaic train``: one MOSAIC model per (fold, behavior) into a run directory."""

from __future__ import annotations

import argparse
import sys

from mosaic.cli.options import (
    add_dataset_args,
    add_train_args,
    run_config_from_args,
    with_tensorboard,
)

#: where ``mosaic train``'s defaults differ from the dataclasses' (by option path): one fusion
TRAIN_DEFAULTS = {"fusions": ["attention"]}


def _train(args) -> int:
    import dataclasses

    from mosaic.config import RunConfig
    from mosaic.pipeline import train_run

    cfg = run_config_from_args(args, RunConfig(out=args.out, **TRAIN_DEFAULTS))
    if args.all_objects:
        cfg = dataclasses.replace(cfg, all_objects=True)
    cfg = with_tensorboard(cfg, args.tensorboard)
    run = train_run(cfg)
    print(f"trained models and representations are in {run.root}", file=sys.stderr)
    if args.calibration:
        from mosaic.pipeline import train_calibration

        print(f"calibration models (the calibrated fetch scorer's) are in {train_calibration(run.root).root}",
              file=sys.stderr)
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser("train", help="train MOSAIC per (fold, behavior)")
    add_dataset_args(t)
    t.add_argument("--out", required=True, help="run directory")
    add_train_args(t, fusion=True, defaults=TRAIN_DEFAULTS)
    t.add_argument("--all-objects", action="store_true",
                   help="train on every object (one fold, no test objects): a model to export and deploy")
    t.add_argument("--tensorboard", metavar="DIR", help="the same as --log tensorboard:DIR: the training curves as "
                   "TensorBoard logs, written as the models train")
    t.add_argument("--calibration", action="store_true",
                   help="also train the calibration models (RUN/calibration: each fold without one training object "
                        "per category) that the calibrated fetch scorer and active fetch are fitted on")
    t.set_defaults(func=_train)
