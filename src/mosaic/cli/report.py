"""``mosaic report RUN`` and ``mosaic plot latent RUN``: a run's results to look at."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _report(args) -> int:
    from mosaic.report.html import build_report
    from mosaic.report.render import find_browser, screenshot
    from mosaic.report.tables import write_tables

    out = build_report(args.run, args.out, args.latent_behavior)
    write_tables(args.run)
    print(f"wrote {out} and {Path(args.run) / 'tables.md'} (figures as PNG and SVG in {Path(args.run) / 'report'})",
          file=sys.stderr)
    if find_browser():
        shot = Path(args.run) / "report" / "screenshot.png"
        errors = screenshot(out, shot)
        print(f"screenshot: {shot}" + (f"; console: {errors}" if errors else ""), file=sys.stderr)
    return 0


def _latent(args) -> int:
    from mosaic.report.latent import latent_map, nearest_centroid_accuracy, plot_latent, save_figure
    from mosaic.rundir import RunDir, load_run_config

    load_run_config(args.run)  # a run of another format is refused before anything is read
    run = RunDir(args.run)
    method = args.method or (run.methods() or [None])[0]
    if method is None:
        raise FileNotFoundError(f"{args.run} holds no trained model")
    catalog = run.catalog()
    m = latent_map(run, method, args.behavior, args.fold, args.kind)
    out = Path(args.out or run.root / "report" / f"latent_{args.behavior}_{args.kind}_{args.color_by}.png")
    written = save_figure(plot_latent(m, args.color_by, catalog), out)
    print(f"{args.behavior} ({method}, fold {args.fold}, {args.kind}): test objects nearest their category's "
          f"training centroid in 2-D: {nearest_centroid_accuracy(m, catalog) * 100:.1f}%; wrote "
          f"{', '.join(map(str, written))}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("report", help="one self-contained HTML report of a run (figures also as PNG/SVG) and its "
                       "tables as RUN/tables.md")
    r.add_argument("run")
    r.add_argument("--out", help="default RUN/report.html")
    r.add_argument("--latent-behavior", help="behavior of the latent maps (default: the run's first interactive "
                   "behavior)")
    r.set_defaults(func=_report)


def add_plot_parser(sub: argparse._SubParsersAction) -> None:
    from mosaic.report.latent import KINDS

    p = sub.add_parser("plot", help="figures of a run").add_subparsers(dest="plot", required=True)
    lt = p.add_parser("latent", help="2-D map of a behavior's unified representations")
    lt.add_argument("run")
    lt.add_argument("--behavior", required=True)
    lt.add_argument("--color-by", default="category", help="category or one of the run's property types")
    lt.add_argument("--kind", choices=KINDS, default="pca")
    lt.add_argument("--method", help="default: the first trained")
    lt.add_argument("--fold", type=int, default=0)
    lt.add_argument("--out", help="PNG path (an SVG is written beside it)")
    lt.set_defaults(func=_latent)
