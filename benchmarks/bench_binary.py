"""Wall time of ``mosaic reproduce --dataset binary`` on the default ``mosaic data synthesize`` set
(issue: < 10 min on 2 cores), cold: a fresh synthetic set, an empty frozen-feature and text cache,
default settings (full-width haptic ResNet-18, both fusions, 5 folds, every behavior). Prints the
phases reproduce records, and how long the frozen-feature extraction took inside training (the time
to the first training unit).

    python benchmarks/bench_binary.py [--keep DIR] [--malloc system]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mosaic.rundir import cpu_model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", help="folder to keep the data, cache and run in (default: a temporary one)")
    ap.add_argument("--malloc", default="retain", help="reproduce's --malloc (mosaic.allocator)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        root.mkdir(parents=True, exist_ok=True)
        data, run, cache = root / "data", root / "run", root / "cache"
        env = {**os.environ, "MOSAIC_CACHE": str(cache)}
        t = time.time()
        subprocess.run([sys.executable, "-m", "mosaic", "data", "synthesize", "--out", str(data), "--quiet"],
                       env=env, check=True)
        synth = time.time() - t
        t = time.time()
        proc = subprocess.Popen([sys.executable, "-m", "mosaic", "reproduce", "--dataset", "binary", "--data",
                                 str(data), "--out", str(run), "--malloc", args.malloc], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # tables: the run
        first_unit = None
        err = []
        for line in proc.stderr:  # the progress output: note when training starts (extraction is done)
            err.append(line)
            if first_unit is None and re.search(r"training:\s+\d+%", line):
                first_unit = time.time() - t
        proc.wait()
        wall = time.time() - t
        if proc.returncode:
            sys.stderr.write("".join(err)[-4000:])
            raise SystemExit(f"reproduce failed with exit code {proc.returncode}")
        phases = json.loads((run / "results" / "reproduce.json").read_text())["seconds"]
        out = {"synthesize_s": round(synth, 1), "reproduce_wall_s": round(wall, 1),
               "extraction_and_loading_s": None if first_unit is None else round(first_unit, 1), **phases,
               "cpu": cpu_model(), "cpu_count": os.cpu_count()}
        print((run / "tables.md").read_text())
        print(json.dumps(out))


if __name__ == "__main__":
    main()
