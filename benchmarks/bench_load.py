"""How long loading the CY101 features takes: ``python benchmarks/bench_load.py [DATA_DIR] [--repeat
N]``.

DATA_DIR defaults to ``$MOSAIC_DATA``, else ``$MOSAIC_TEST_DATA``, else ``../shared/data/cy101``
beside the checkout. Prints the time of each behavior and of all 10 (best of ``--repeat`` runs, each
from a cold parse). """

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from mosaic.catalog import BEHAVIORS, load_catalog
from mosaic.data.layouts.features import load_behavior, load_features

REPO = Path(__file__).resolve().parents[1]


def default_data() -> Path:
    for var in ("MOSAIC_DATA", "MOSAIC_TEST_DATA"):
        if os.environ.get(var):
            return Path(os.environ[var])
    return REPO.parent / "shared" / "data" / "cy101"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", nargs="?", type=Path, default=None)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    data = args.data or default_data()
    catalog = load_catalog()

    per_behavior = {}
    for b in BEHAVIORS:
        t0 = time.perf_counter()
        bd = load_behavior(b, data, catalog)
        per_behavior[b] = (time.perf_counter() - t0, len(bd), sum(a.nbytes for a in bd.modalities.values()))
    for b, (dt, n, nbytes) in per_behavior.items():
        print(f"{b:10s} {dt * 1000:7.1f} ms  {n} trials  {nbytes / 1e6:5.1f} MB")

    times = []
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        feats = load_features(data, catalog=catalog)
        times.append(time.perf_counter() - t0)
    total = sum(len(bd) for bd in feats.values())
    print(f"all {len(feats)} behaviors ({total} trial rows) from {data}: best {min(times):.3f} s, "
          f"mean {sum(times) / len(times):.3f} s over {len(times)} runs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
