"""Benchmark: the full Sinapov 2014 baseline (5 folds x 10 behaviors + all) on the real CY101
features.

    .venv/bin/python benchmarks/bench_sinapov.py [--data DIR] [--out RUN] [--seed S]

Prints the wall time (target: under 2 minutes on 2 cores) and the per-behavior table beside the
paper's Sinapov 2014 column. Without ``--out`` it runs into a fresh temporary directory, so nothing
is reused. """

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from mosaic.baselines.published import published_category_mean
from mosaic.baselines.run import run_sinapov2014
from mosaic.catalog import Catalog, behavior_display
from mosaic.config import DatasetConfig
from mosaic.data.loading import dataset_catalog

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 120.0


def default_data() -> str | None:
    """``$MOSAIC_DATA``, else the shared copy beside the checkout, else the per-user cache
    (None)."""
    if os.environ.get("MOSAIC_DATA"):
        return os.environ["MOSAIC_DATA"]
    shared = REPO.parent / "shared" / "data" / "cy101"
    return str(shared) if (shared / "features").is_dir() else None


def comparison(category: list[dict], n_combined: int, catalog: Catalog) -> str:
    """Plain-text table: behavior, paper's Sinapov 2014, ours (mean ± std), difference; ``*`` marks
    > 5 points."""
    lines = [f"{'behavior':<14}{'paper':>8}{'ours':>16}{'diff':>8}"]
    for r in category:
        b = r["behavior"]
        paper = published_category_mean("sinapov2014", b)
        name = f"all ({n_combined})" if b == "all" else behavior_display(b, catalog)
        ours = f"{r['mean']:.1f} ± {r['std']:.1f}"
        if paper is None:
            lines.append(f"{name:<14}{'-':>8}{ours:>16}{'':>8}")
        else:
            d = r["mean"] - paper
            lines.append(f"{name:<14}{paper:>8.1f}{ours:>16}{d:>+8.1f}{' *' if abs(d) > 5 else ''}")
    return "\n".join(lines)


def _fold_progress(msg: str) -> None:
    if msg.endswith(("done", ".json")):
        print(msg, file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=default_data())
    p.add_argument("--out", help="run directory (default: a fresh temporary one)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-sinapov-") as tmp:
        out = args.out or str(Path(tmp) / "run")
        start = time.perf_counter()
        res = run_sinapov2014(args.data, out, seed=args.seed, progress=_fold_progress)
        wall = time.perf_counter() - start
    print(comparison(res["category"], len(res["all_combines"]), dataset_catalog(DatasetConfig(root=args.data))))
    print(f"\nwall time: {wall:.1f} s (target < {TARGET_S:.0f} s: {'met' if wall < TARGET_S else 'MISSED'}); "
          f"* = more than 5 points from the paper")
    return 0


if __name__ == "__main__":
    sys.exit(main())
