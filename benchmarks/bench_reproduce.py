"""Wall time of the whole ``mosaic reproduce`` on the real CY101 features (2-core CPU target: < 5 min).

Runs twice in fresh run directories: once with an empty user cache (cold: every description is embedded, the
baseline's SVMs are fitted) and once with the cache filled by the first run (warm: text embeddings and the
baseline's folds are read). Prints each phase's seconds, the peak resident memory of the reproduce process,
and the tables of the last run.

    python benchmarks/bench_reproduce.py [--data ../shared/data/cy101] [--only warm|cold] [--keep DIR]

``--keep DIR`` keeps the run directories (``DIR/run-cold``, ``DIR/run-warm``), e.g. to compare two commits'
results file by file.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mosaic.rundir import cpu_model

REPO = Path(__file__).resolve().parents[1]


def run_once(data: str, out: Path, cache: Path) -> dict:
    env = {**os.environ, "MOSAIC_CACHE": str(cache)}
    t = time.time()
    proc = subprocess.run([sys.executable, "-m", "mosaic", "reproduce", "--data", data, "--out", str(out),
                           "--json"], env=env, capture_output=True, text=True)
    wall = time.time() - t
    if proc.returncode:
        sys.stderr.write(proc.stderr[-4000:])
        raise SystemExit(f"reproduce failed with exit code {proc.returncode}")
    json.loads(proc.stdout)  # exactly one JSON document
    phases = json.loads((out / "results" / "reproduce.json").read_text())["seconds"]
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20  # GiB, the largest child so far
    return {"wall": round(wall, 1), **phases, "peak_gib": round(peak, 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "cy101"))
    ap.add_argument("--only", choices=["cold", "warm"])
    ap.add_argument("--keep", help="a new folder to keep the run directories in")
    args = ap.parse_args()
    if args.keep and Path(args.keep).exists():
        raise SystemExit(f"--keep {args.keep} exists; name a new folder")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        runs = Path(args.keep) if args.keep else Path(tmp)
        results = {}
        print(f"CPU: {cpu_model()}, {os.cpu_count()} cores", flush=True)
        for label in ("cold", "warm"):
            out = runs / f"run-{label}"
            if args.only == "warm" and label == "cold":
                # fill the cache without timing it
                run_once(args.data, out, cache)
                continue
            results[label] = run_once(args.data, out, cache)
            print(f"{label}: " + ", ".join(f"{k} {v:.1f}" + ("" if k == "peak_gib" else "s")
                                           for k, v in results[label].items()), flush=True)
            if args.only == "cold":
                break
        print((out / "tables.md").read_text())
        print(json.dumps({"cpu": cpu_model(), "cpu_count": os.cpu_count(), **results}))


if __name__ == "__main__":
    main()
