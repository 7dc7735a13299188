"""``mosaic push``: a bundle (or a run's models, exported first) uploaded to a Hugging Face Hub model
repository."""

from __future__ import annotations

import argparse
import sys


def _push(args) -> int:
    from mosaic.artifacts.publish import push

    info = push(args.source, args.repo, revision=args.revision, private=args.private,
                commit_message=args.commit_message, method=args.method, fold=args.fold)
    print(f"pushed to {getattr(info, 'commit_url', None) or args.repo} (load with "
          f"mosaic.load_model({args.repo!r}))", file=sys.stderr)
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("push", help="upload a model folder (or a run's models) to a Hugging Face Hub repository")
    p.add_argument("source", help="a model folder (mosaic export) or a run directory (exported first)")
    p.add_argument("repo", help="the Hub repository, user/repo (created if missing)")
    p.add_argument("--revision", help="the branch to commit to (created if missing; default: main)")
    p.add_argument("--private", action=argparse.BooleanOptionalAction, default=None,
                   help="create the repository private (default: the Hub's)")
    p.add_argument("--commit-message", help="default: Upload mosaic model METHOD (BEHAVIORS)")
    p.add_argument("--method", help="a run directory's method to export (default: the first trained)")
    p.add_argument("--fold", type=int, help="a run directory's fold to export (default: as mosaic export)")
    p.set_defaults(func=_push)
