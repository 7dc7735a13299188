"""``mosaic fetch``: rank a few objects for one command with a trained run."""

from __future__ import annotations

import argparse

from mosaic.cli import emit


def _fetch(args) -> int:
    from mosaic.tasks.ranking import rank_objects

    objects = [o.strip() for o in args.objects.split(",") if o.strip()]
    if len(objects) < 2:
        raise ValueError("--objects needs at least two objects, e.g. --objects ball_base,cup_blue")
    res = rank_objects(args.run, args.fold, objects, args.command, args.method, args.condition, args.seed)
    lines = [f"{res['command']!r} ({res['method']}, fold {res['fold']}, {res['condition']})"]
    for i, r in enumerate(res["ranking"], 1):
        seen = "  [seen in training]" if r["seen_in_training"] else ""
        per = ", ".join(f"{b} {s:+.3f}" for b, s in r["behaviors"].items())
        lines.append(f"{i}. {r['object']}: total {r['total']:+.3f}{seen}\n     {per}")
    emit(res, args.json, "\n".join(lines))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("fetch", help="rank objects for a command with a trained run")
    q.add_argument("command")
    q.add_argument("--run", required=True)
    q.add_argument("--fold", type=int, default=0)
    q.add_argument("--objects", required=True, help="comma-separated object names")
    q.add_argument("--method", help="mosaic or mosaic-w/o-sa (default: the first trained)")
    q.add_argument("--condition", choices=["look", "interactive", "all"], default="interactive")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_fetch)
