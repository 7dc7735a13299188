"""``mosaic evaluate category | fetch``: the two tasks on a trained run."""

from __future__ import annotations

import argparse
import sys

from mosaic.catalog.objects import CONDITION_NAMES
from mosaic.cli import emit
from mosaic.cli.options import add_compute_args, add_fetch_args, add_flags, add_probe_args


def parse_probes(spec: str | None) -> list[str] | None:
    """``"mlp"``, ``"linear"``, ``"mlp,linear"`` or ``"both"`` -> probe kinds; None/empty -> the
    run's own."""
    from mosaic.tasks.probe import PROBES

    if not spec:
        return None
    kinds = list(PROBES) if spec.strip() == "both" else [k.strip() for k in spec.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in PROBES]
    if unknown or not kinds:
        raise ValueError(f"unknown probe {', '.join(unknown) or spec!r}; known: {', '.join(PROBES)}, both")
    return kinds


def _category(args) -> int:
    from mosaic.report.tables import table_probes
    from mosaic.rundir import RunDir
    from mosaic.tasks.category import evaluate_category

    if args.policy == "active":
        return _active_category(args)
    rows = evaluate_category(args.run, probes=parse_probes(args.probe), probe_config=_probe(args),
                             compute=_compute(args), partial=args.partial)
    emit(rows, args.json, table_probes(rows, RunDir(args.run).catalog()))
    return 0


def _active_category(args) -> int:
    """``--policy active``: from the run's saved predictions (made first if missing)."""
    from mosaic.report.tables import markdown_table
    from mosaic.rundir import RunDir
    from mosaic.tasks.active_category import evaluate_active_category
    from mosaic.tasks.category import evaluate_category, load_predictions
    from mosaic.tasks.scoring import calibration_dir

    probe = (parse_probes(args.probe) or ["mlp"])[0]
    for root in (args.run, calibration_dir(args.run)):  # the run's predictions, and its calibration models'
        if root != args.run and not (calibration_dir(args.run) / "config.json").exists():
            continue
        try:
            [load_predictions(RunDir(root), m, probe) for m in RunDir(root).methods()]
        except FileNotFoundError:
            evaluate_category(root, probes=[probe], probe_config=_probe(args), compute=_compute(args),
                              partial=args.partial)
    rows = evaluate_active_category(args.run, probe, args.confidence)
    text = markdown_table(["method", "order", "behaviors", "accuracy %", ""],
                          [[r["method"], r["order"], str(r["behaviors"]), f"{r['mean']:.1f}" if r["mean"] is not None
                            else "-", "stopped" if r.get("stopped") else ""] for r in rows])
    emit(rows, args.json, text)
    return 0


def _probe(args):
    """The run's own probe settings with ``--combine`` and ``--probe-features`` on top (None: use
    the run's as they are)."""
    import dataclasses

    from mosaic.rundir import load_run_config

    given = {k: v for k, v in (("combine", args.combine), ("features", args.probe_features)) if v is not None}
    return dataclasses.replace(load_run_config(args.run).probe, **given) if given else None


def _compute(args):
    """The run's own compute settings with the flags given on top (None: use the run's as they
    are)."""
    import dataclasses

    from mosaic.rundir import load_run_config

    given = {k: getattr(args, k) for k in ("device", "half", "engine", "ray_address") if getattr(args, k) is not None}
    return dataclasses.replace(load_run_config(args.run).compute, **given) if given else None


def _calibration_models(run: str) -> None:
    """The run's calibration models, trained once (``mosaic.pipeline.train_calibration``)."""
    from mosaic.pipeline import train_calibration
    from mosaic.tasks.scoring import calibration_dir

    if not (calibration_dir(run) / "config.json").exists():
        print(f"training the calibration models of {run} (once, into {calibration_dir(run)})", file=sys.stderr,
              flush=True)
    train_calibration(run)


def _fetch(args) -> int:
    from mosaic.report.tables import fetch_cell, markdown_table
    from mosaic.rundir import load_run_config
    from mosaic.tasks.fetch import evaluate_fetch

    scorer = args.scorer or ("calibrated" if args.policy == "active" else None)
    if scorer == "calibrated" or (scorer is None and load_run_config(args.run).fetch_scorer == "calibrated"):
        _calibration_models(args.run)
    rows = evaluate_fetch(args.run, args.commands, args.condition, ceiling=args.ceiling, centre_scores=args.centre,
                          command_seeds=args.command_seeds, partial=args.partial, scorer=scorer, policy=args.policy,
                          budget=args.budget, confidence=args.confidence, min_gain=args.min_gain,
                          budget_share=args.budget_share)
    text = markdown_table(["wording", "method", "scorer", "condition", "level", "target % (95% interval)",
                           "interactions", "distractors %"],
                          [[r["wording"], r["method"], _scoring(r), r["condition"], r["level"], fetch_cell(r),
                            f"{r['interactions']:.1f}" if r.get("interactions") is not None else "-",
                            ", ".join(f"{d:.1f}" for d in r["distractors"])] for r in rows])
    emit(rows, args.json, text)
    return 0


def _scoring(row: dict) -> str:
    """``sum``, ``calibrated`` or ``calibrated/active``."""
    scorer = row.get("scorer") or "sum"
    return scorer + ("/active" if row.get("policy") == "active" else "")


def _behaviors(args) -> int:
    from mosaic.report.tables import markdown_table
    from mosaic.tasks.behaviors import evaluate_behaviors

    rows = evaluate_behaviors(args.run, args.probe or "mlp")
    text = markdown_table(["task", "method", "level", "behaviors", "accuracy %"],
                          [[r["task"], r["method"], r.get("level", "-"), str(r["behaviors"]), f"{r['mean']:.1f}"]
                           for r in rows])
    emit(rows, args.json, text)
    return 0


def _add_partial(p: argparse.ArgumentParser) -> None:
    p.add_argument("--partial", action="store_true",
                   help="evaluate a run whose planned units are not all trained (its rows say partial); default: "
                        "refuse it")


def add_parser(sub: argparse._SubParsersAction) -> None:
    ev = sub.add_parser("evaluate", help="evaluate a run").add_subparsers(dest="task", required=True)
    c = ev.add_parser("category", help="category recognition with probes on the frozen representations")
    c.add_argument("--run", required=True)
    c.add_argument("--probe", help="mlp, linear or both (default: the run's)")
    add_probe_args(c, shown="the run's")
    add_flags(c, lambda f: f.paths[0] in ("policy", "confidence"),
              shown="all; active: 0.7, chosen on validation folds (mosaic.tasks.active_category.CONFIDENCE)")
    _add_partial(c)
    c.add_argument("--json", action="store_true")
    add_compute_args(c, shown="the run's")
    c.set_defaults(func=_category)
    f = ev.add_parser("fetch", help="zero-shot fetch object")
    f.add_argument("--run", required=True)
    f.add_argument("--commands", help="a command file (original MOSAIC format) or a folder of them; "
                                      "default: the run's generated L1-L5 commands")
    f.add_argument("--condition", choices=[*CONDITION_NAMES, "both"],
                   help="look, interactive (the behaviors that touch the object), all or both (the paper's two); "
                        "default every one")
    f.add_argument("--text-reference", "--ceiling", dest="ceiling", action="store_true",
                   help="add method 'text-reference' (every representation replaced by its object's mean training "
                        "target; a reference, not an upper bound)")
    add_fetch_args(f, shown="the run's")
    _add_partial(f)
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=_fetch)
    s = ev.add_parser("behaviors", help="accuracy vs the number of behaviors performed (behavior selection)")
    s.add_argument("--run", required=True)
    s.add_argument("--probe", help="probe of the category curve (default mlp)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_behaviors)
