"""``mosaic describe OBJECT``: the property descriptions an object is trained against."""

from __future__ import annotations

import argparse

from mosaic.cli import emit
from mosaic.cli.dataset_args import add_catalog_args, catalog_from_args


def _describe(args) -> int:
    from mosaic.config import TrainConfig
    from mosaic.rundir import load_run_config
    from mosaic.text.recipes import get_recipe, object_texts

    catalog = catalog_from_args(args)
    catalog.get(args.object)
    recipe = args.recipe or (load_run_config(args.run).train.descriptions_recipe if args.run
                             else TrainConfig().descriptions_recipe)
    describe = get_recipe(recipe)
    behaviors = [catalog.check_behavior(args.behavior)] if args.behavior else catalog.behavior_names
    out = {b: list(dict.fromkeys(object_texts(args.object, b, args.n, args.seed, catalog, describe)))
           for b in behaviors}
    emit(out, args.json, "\n".join(t for ts in out.values() for t in ts))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    from mosaic.registry import DESCRIPTION_RECIPES

    s = sub.add_parser("describe", help="print an object's property descriptions (its training targets)")
    s.add_argument("object")
    s.add_argument("--behavior", help="one of the dataset's behaviors (default: every one)")
    s.add_argument("--recipe", choices=DESCRIPTION_RECIPES.names(),
                   help="description recipe (default: the run's, else the training default)")
    s.add_argument("-n", type=int, default=20, help="descriptions per behavior (default 20)")
    s.add_argument("--seed", type=int, default=0)
    add_catalog_args(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_describe)
