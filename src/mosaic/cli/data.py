"""``mosaic data download | check | preview | synthesize | convert``: get, check, look at, make and
convert datasets."""

from __future__ import annotations

import argparse
import sys

from mosaic.cli import emit
from mosaic.registry import LAYOUTS


def _download(args) -> int:
    from mosaic.data.download import download
    from mosaic.paths import resolve_data_dir

    dest = resolve_data_dir(args.dest)
    status = download(dest, args.url_base, progress=lambda f, s: print(f"{s} {f}", file=sys.stderr))
    n_new = sum(v == "downloaded" for v in status.values())
    print(f"{len(status)} files verified in {dest} ({n_new} downloaded, {len(status) - n_new} already there)")
    return 0


def _check(args) -> int:
    from mosaic.data.loading import get_layout

    layout = get_layout(args.dataset)
    result, rc = layout.check(args.data)
    emit(result, args.json, layout.format_check(result))
    return rc


def _synthesize(args) -> int:
    from mosaic.data.synthetic.synthesize import SynthConfig, choose_objects, parse_size, synthesize

    w, h = parse_size(args.size)
    cfg = SynthConfig(width=w, height=h, time_scale=args.time_scale, audio_rate=args.audio_rate, seed=args.seed)
    cats = [c.strip() for c in args.categories.split(",") if c.strip()] if args.categories else None
    objects = choose_objects(args.objects, categories=cats)
    behaviors = None if args.behaviors == "all" else [b.strip() for b in args.behaviors.split(",") if b.strip()]
    s = synthesize(args.out, args.format, objects, behaviors, cfg, progress=not args.quiet)
    print(f"wrote a synthetic CY101 ({args.format} layout) to {args.out}: {len(s['objects'])} objects in "
          f"{len(s['categories'])} categories ({', '.join(s['categories'])}), {len(s['behaviors'])} behaviors, "
          f"{s['trials']} trials, {w}x{h} frames")
    return 0


def _convert(args) -> int:
    from mosaic.catalog import resolve_behaviors
    from mosaic.data.loading import open_recordings
    from mosaic.data.writers import convert_to_native

    if args.dataset not in ("binary", "raw"):
        raise ValueError(f"--dataset must be binary or raw (the layouts converted to native), got {args.dataset!r}")
    rs = open_recordings(args.dataset, args.data)
    behaviors = resolve_behaviors(args.behaviors, rs.catalog)
    report = convert_to_native(rs, args.out, behaviors, progress=not args.json)
    lines = [f"converted {rs.root} ({args.dataset}) to the native layout in {args.out}"]
    for b, r in report["behaviors"].items():
        lines.append(f"  {b}: {r['trials']} trials; missing {len(r['missing'])}, defective {len(r['defective'])}, "
                     f"refused {len(r['refused'])}, repaired {len(r['repaired'])}")
    emit(report, args.json, "\n".join(lines))
    refused = any(r["refused"] for r in report["behaviors"].values())
    return 3 if refused else 0


def _preview(args) -> int:
    from mosaic.data.loading import open_recordings
    from mosaic.report.preview import find_trial, write_preview

    rs = open_recordings(args.dataset, args.dir)
    trial = find_trial(rs, args.trial, args.behavior)
    out = args.out or f"preview_{trial.behavior}_{trial.name}.png"
    print(f"wrote {write_preview(rs, trial, out, args.frames)}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    data = sub.add_parser("data", help="get, check, synthesize and convert data").add_subparsers(
        dest="data_command", required=True)
    d = data.add_parser("download", help="fetch the public CY101 feature files (sha256-verified, resumable)")
    d.add_argument("--dest", help="target directory (default: $MOSAIC_DATA or the per-user cache)")
    d.add_argument("--url-base", help="mirror to fetch from instead of the public GitHub source")
    d.set_defaults(func=_download)

    c = data.add_parser("check", help="report modalities, trials and defects per behavior")
    c.add_argument("--data", help="data directory (default: $MOSAIC_DATA or the per-user cache)")
    c.add_argument("--dataset", default="features", choices=LAYOUTS.names(), help="dataset layout")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_check)

    p = data.add_parser("preview", help="a contact sheet of one trial as a PNG: frames, audio spectrogram, "
                        "time series")
    p.add_argument("dir", help="the dataset folder")
    p.add_argument("--trial", required=True, help="the trial, <object>_t<k> (as data check names them)")
    p.add_argument("--behavior", help="its behavior (default: the first that has the trial)")
    p.add_argument("--dataset", default="native", choices=[n for n in LAYOUTS.names() if n != "features"],
                   help="the folder's layout (default: native)")
    p.add_argument("--frames", type=int, default=8, help="frames shown per camera (default 8)")
    p.add_argument("--out", help="PNG to write (default: preview_<behavior>_<trial>.png here)")
    p.set_defaults(func=_preview)

    s = data.add_parser("synthesize", help="write a synthetic CY101 (binary or raw layout) whose signals follow "
                        "the objects' properties")
    s.add_argument("--out", required=True, help="folder to write")
    s.add_argument("--format", choices=["binary", "raw"], default="binary")
    s.add_argument("--objects", type=int, default=25,
                   help="objects, taken as whole categories of 5 (N // 5 categories) so the 5 folds work; "
                        "default 25; 100 = all")
    s.add_argument("--categories", help="comma-separated categories instead of --objects")
    s.add_argument("--behaviors", default="all", help="e.g. look,tap; default all of CY101's")
    s.add_argument("--size", default="64x48", help="frame size WIDTHxHEIGHT (default 64x48; CY101: 320x240)")
    s.add_argument("--time-scale", type=float, default=0.25,
                   help="durations as a fraction of CY101's (default 0.25)")
    s.add_argument("--audio-rate", type=int, default=44100, help="audio sample rate (default 44100)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_synthesize)

    v = data.add_parser("convert", help="convert a binary or raw CY101 dataset to the native layout")
    v.add_argument("--dataset", required=True, help="source layout: binary or raw")
    v.add_argument("--data", help="source folder (default: $MOSAIC_DATA or the per-user cache)")
    v.add_argument("--out", required=True, help="native dataset folder to write")
    v.add_argument("--behaviors", default="all")
    v.add_argument("--json", action="store_true")
    v.set_defaults(func=_convert)
