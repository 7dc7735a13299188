"""``mosaic fetch``: rank a few objects for one command with a trained run, or new objects from
their recorded trials with an exported model (``--model DIR --trials PATH...``)."""

from __future__ import annotations

import argparse

from mosaic.catalog.objects import CONDITION_NAMES
from mosaic.cli import emit
from mosaic.cli.options import ACTIVE_OPTIONS, add_flags


def _encoder_paths(items: list[str] | None) -> dict[str, str]:
    """``--encoder-path ID=DIR`` (repeated) -> ``{ID: DIR}``."""
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise ValueError(f"--encoder-path {item!r}: expected ID=DIR, e.g. hf:org/model=/models/model")
        out[key] = value
    return out


def _fetch_model(args) -> int:
    import mosaic

    if not args.trials:
        raise ValueError("--model needs --trials PATH... (folders of recordings in the native layout)")
    from mosaic.artifacts import candidates_of

    model = mosaic.load_model(args.model, encoder_paths=_encoder_paths(args.encoder_path),
                              hub_cache=args.hub_cache, allow_download=bool(args.allow_download))
    candidates: dict = {}
    for path in args.trials:  # the objects of every folder: a folder's object named again replaces it
        candidates.update(candidates_of(model.embed(path)))
    policy = args.policy or "all"
    active = {} if policy == "all" else {"policy": "active", "budget": args.budget or None,
                                         "confidence": args.confidence, "min_gain": args.min_gain,
                                         "budget_share": args.budget_share}
    ranking = mosaic.fetch(args.command, candidates, model, centre=args.centre, **active)
    centred = model.centring is not None if args.centre is None else args.centre
    how = f"active, {sum(len(r['behaviors']) for r in ranking)} interactions" if active else (
        "centred" if centred else "")
    lines = [f"{args.command!r} ({model.method}, {len(candidates)} candidates{', ' + how if how else ''})"]
    for i, r in enumerate(ranking, 1):
        per = ", ".join(f"{b} {s:+.3f}" for b, s in r["behaviors"].items())
        post = f", posterior {r['posterior']:.3f}" if "posterior" in r else ""
        lines.append(f"{i}. {r['object']}: total {r['total']:+.3f}{post}\n     {per}")
    emit({"command": args.command, "method": model.method, "centred": centred, "policy": policy,
          "ranking": ranking}, args.json, "\n".join(lines))
    return 0


def _command_after_trials(args) -> None:
    """``--trials A B "bring ..."``: the command given after the paths is the last value
    ``--trials`` took (a command is never an existing path)."""
    from pathlib import Path

    if args.command is None and args.trials and len(args.trials) > 1 and not Path(args.trials[-1]).exists():
        args.command = args.trials.pop()
    if args.command is None:
        raise ValueError('mosaic fetch needs a command, e.g. "bring an object that is heavy"')


def _fetch(args) -> int:
    from mosaic.tasks.ranking import rank_objects

    _command_after_trials(args)
    if args.model:
        return _fetch_model(args)
    if args.policy == "active":
        raise ValueError("--policy active ranks a bundle's candidates: use --model DIR --trials PATH...")
    if not args.run or not args.objects:
        raise ValueError("mosaic fetch needs --run RUN --objects A,B, or --model DIR --trials PATH...")
    objects = [o.strip() for o in args.objects.split(",") if o.strip()]
    if len(objects) < 2:
        raise ValueError("--objects needs at least two objects, e.g. --objects A,B (objects of the run)")
    res = rank_objects(args.run, args.fold, objects, args.command, args.method, args.condition, args.seed,
                       args.centre)
    lines = [f"{res['command']!r} ({res['method']}, fold {res['fold']}, {res['condition']}"
             f"{', centred' if res['centred'] else ''})"]
    for i, r in enumerate(res["ranking"], 1):
        seen = "  [seen in training]" if r["seen_in_training"] else ""
        per = ", ".join(f"{b} {s:+.3f}" for b, s in r["behaviors"].items())
        lines.append(f"{i}. {r['object']}: total {r['total']:+.3f}{seen}\n     {per}")
    emit(res, args.json, "\n".join(lines))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("fetch", help="rank objects for a command with a trained run")
    q.add_argument("command", nargs="?", help='what to fetch, e.g. "bring an object that is heavy"')
    q.add_argument("--run", help="a run directory (with --objects)")
    q.add_argument("--fold", type=int, default=0)
    q.add_argument("--objects", help="comma-separated object names of the run")
    q.add_argument("--model", metavar="DIR", help="a model exported by mosaic export (with --trials)")
    q.add_argument("--trials", nargs="+", metavar="PATH",
                   help="folders of new objects' recordings (with --model): a native dataset of their own, or "
                        "<behavior>/<object>/trial_<k>.npz laid out as the trained dataset's")
    q.add_argument("--encoder-path", action="append", metavar="ID=DIR",
                   help="with --model: a local copy of one of its encoders, by the id the model records (repeat "
                        "for several); its weights must hash as recorded")
    add_flags(q, lambda f: f.paths[0] in ("compute.hub_cache", "compute.allow_download"))
    q.add_argument("--method", help="a method of the run, e.g. mosaic or mosaic-w/o-sa (default: the first trained)")
    q.add_argument("--condition", choices=CONDITION_NAMES, default="interactive")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--centre", action=argparse.BooleanOptionalAction, default=None,
                   help="score as the run's fetch evaluation does, without the mean training target and "
                        "generic-command embedding (default: as the run, or the exported model, was evaluated)")
    # --policy active: with --model, a bundle exported with calibration models
    add_flags(q, lambda f: f.paths[0] in ACTIVE_OPTIONS)
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_fetch)
