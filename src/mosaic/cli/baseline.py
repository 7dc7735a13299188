"""``mosaic baseline sinapov2014``: the Sinapov et al. (2014) baseline from the command line."""

from __future__ import annotations

import argparse
import sys

from mosaic.cli import emit


def _sinapov2014(args: argparse.Namespace) -> int:
    from mosaic.baselines.run import run_sinapov2014

    folds, behaviors = _names(args)
    res = run_sinapov2014(args.data, args.out, folds, behaviors, args.seed,
                          progress=lambda msg: print(msg, file=sys.stderr))
    emit({"category": res["category"], "contexts": res["contexts"]}, args.json, res["tables"].rstrip("\n"))
    return 0


def _names(args) -> tuple[str | None, str | None]:
    """``--folds`` and ``--behaviors`` as given (None: all), resolved against the dataset's catalog
    where the baseline reads it (``mosaic.catalog.resolve_folds`` / ``resolve_behaviors``)."""
    return args.folds, args.behaviors


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("baseline", help="the paper's baselines (Sinapov 2014 on the features, Tatiya 2019 on "
                       "raw recordings)")
    bs = p.add_subparsers(dest="baseline_command", required=True)
    s = bs.add_parser("sinapov2014", help="per-context RBF SVMs combined by inner-CV accuracy (Sinapov et al. 2014)")
    s.add_argument("--data", help="data directory (default: $MOSAIC_DATA or the per-user cache)")
    s.add_argument("--out", required=True, help="run directory (results are reused from a finished run)")
    s.add_argument("--folds", help="object folds, e.g. 0,1 (default: every fold)")
    s.add_argument("--behaviors", help="comma-separated behaviors, or interactive (default: all of CY101's; 'all' "
                                       "combines the interactive ones)")
    s.add_argument("--seed", type=int, default=0, help="seed of the inner cross-validation's object split")
    s.add_argument("--json", action="store_true", help='print {"category": [...], "contexts": [...]}')
    s.set_defaults(func=_sinapov2014)
    add_tatiya_parser(bs)


def _tatiya2019(args: argparse.Namespace) -> int:
    from mosaic.baselines.tatiya import run_tatiya2019

    folds, behaviors = _names(args)
    res = run_tatiya2019(args.dataset, args.data, args.out, folds, behaviors, args.seed, args.epochs,
                         progress=not args.json)
    emit({"category": res["category"]}, args.json, res["tables"].rstrip("\n"))
    return 0


def add_tatiya_parser(bs: argparse._SubParsersAction) -> None:
    t = bs.add_parser("tatiya2019", help="deep multisensory network on raw recordings, end to end per behavior "
                      "(Tatiya & Sinapov 2019)")
    t.add_argument("--dataset", required=True, help="recordings layout (binary, native, raw, hdf5, rosbag or a "
                   "plugin's)")
    t.add_argument("--data", help="data directory (default: $MOSAIC_DATA or the per-user cache)")
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument("--folds", help="object folds, e.g. 0,1 (default: every fold of the dataset)")
    t.add_argument("--behaviors", help="comma-separated behaviors of the dataset, or interactive (default: all "
                                       "the dataset has)")
    t.add_argument("--epochs", type=int, help="training epochs (default 30)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--json", action="store_true")
    t.set_defaults(func=_tatiya2019)
