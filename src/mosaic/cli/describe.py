"""``mosaic describe OBJECT``: the property descriptions an object is trained against."""

from __future__ import annotations

import argparse

from mosaic.cli import emit


def _describe(args) -> int:
    from mosaic.catalog import BEHAVIORS, check_behavior
    from mosaic.text.descriptions import describe

    behaviors = [check_behavior(args.behavior)] if args.behavior else list(BEHAVIORS)
    out = {b: describe(args.object, b, args.n, args.seed) for b in behaviors}
    emit(out, args.json, "\n".join(t for ts in out.values() for t in ts))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("describe", help="print an object's property descriptions")
    s.add_argument("object")
    s.add_argument("--behavior")
    s.add_argument("-n", type=int, default=100)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_describe)
