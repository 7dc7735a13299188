"""``mosaic commands generate``: fetch-object commands in the original MOSAIC format."""

from __future__ import annotations

import argparse

from mosaic.cli.describe import add_catalog_args, catalog_of


def _generate(args) -> int:
    from mosaic.text.commands import generate_command_set, level_name, save_commands

    catalog = catalog_of(args)
    cmds = generate_command_set(args.level, args.seed, args.property_type, args.n, catalog=catalog)
    save_commands(args.out, cmds)
    print(f"wrote {sum(map(len, cmds.values()))} {level_name(args.level, args.property_type)} commands "
          f"({len(cmds)} folds) to {args.out}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    cm = sub.add_parser("commands", help="fetch-object commands").add_subparsers(dest="cmd", required=True)
    g = cm.add_parser("generate", help="generate L1-L5 commands in the original MOSAIC format")
    g.add_argument("--level", type=int, choices=[1, 2, 3, 4, 5], required=True)
    g.add_argument("--property-type", help="property type for level 5, one of the dataset's")
    add_catalog_args(g)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("-n", type=int, default=20, help="commands per fold")
    g.add_argument("--out", required=True)
    g.set_defaults(func=_generate)
