"""Wall time of the whole ``mosaic reproduce`` on the real CY101 features (2-core CPU target: < 5
min).

Runs twice in fresh run directories: once with an empty user cache (cold: every description is
embedded, the baseline's SVMs are fitted) and once with the cache filled by the first run (warm:
text embeddings and the baseline's folds are read). Prints each phase's seconds, the peak resident
memory of the reproduce process, and the tables of the last run. Where ``/proc/stat`` exists
(Linux), it also samples the machine's CPU use while each run goes on and prints, per phase, how
busy the cores were and the core-seconds they sat idle: what running work side by side could still
gain, against what only less work can.

    python benchmarks/bench_reproduce.py [--data ../shared/data/cy101] [--only warm|cold] [--keep
    DIR]

``--keep DIR`` keeps the run directories (``DIR/run-cold``, ``DIR/run-warm``), e.g. to compare two
commits' results file by file. """

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from mosaic.rundir import cpu_model

REPO = Path(__file__).resolve().parents[1]


PHASES = ("train", "category", "fetch", "report")


def _cpu_times() -> tuple[float, float] | None:
    """(idle, total) jiffies of all cores since boot, from ``/proc/stat``; None where there is
    none."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]
    except OSError:
        return None
    values = [float(v) for v in fields]  # user nice system idle iowait irq softirq steal
    return values[3] + values[4], sum(values)


class CpuSampler:
    """Samples the machine's CPU use every ``period`` seconds in a thread: ``[(time, idle, total),
    ...]``."""

    def __init__(self, period: float = 0.25) -> None:
        self.period, self.samples, self._stop = period, [], threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            now = _cpu_times()
            if now is None:
                return
            self.samples.append((time.time(), *now))
            self._stop.wait(self.period)

    def __enter__(self) -> CpuSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def usage(self, start: float, end: float) -> tuple[float, float] | None:
        """(busy %, idle core-seconds) between two times, from the samples around them; None without
        samples."""
        inside = [s for s in self.samples if start <= s[0] <= end]
        if len(inside) < 2:
            return None
        idle, total = inside[-1][1] - inside[0][1], inside[-1][2] - inside[0][2]
        cores = os.cpu_count() or 1
        span = inside[-1][0] - inside[0][0]
        return 100.0 * (1 - idle / total) if total else 0.0, idle / total * span * cores if total else 0.0


def cpu_by_phase(sampler: CpuSampler, started: float, ended: float, phases: dict) -> dict:
    """Busy % and idle core-seconds of each phase of one run. ``reproduce`` reports its phases'
    lengths, in order, the last ending as the run writes its results: they are laid back from
    ``ended``; what is before the first is the interpreter's start and the data's load."""
    out, end = {}, ended
    bounds = []
    for name in reversed([p for p in PHASES if p in phases]):
        bounds.append((name, end - phases[name], end))
        end -= phases[name]
    for name, a, b in [("start", started, end)] + bounds[::-1] + [("whole run", started, ended)]:
        used = sampler.usage(a, b)
        if used is not None:
            out[name] = {"busy_pct": round(used[0], 1), "idle_core_s": round(used[1], 1)}
    return out


def run_once(data: str, out: Path, cache: Path) -> dict:
    env = {**os.environ, "MOSAIC_CACHE": str(cache)}
    t = time.time()
    with CpuSampler() as sampler:
        proc = subprocess.run([sys.executable, "-m", "mosaic", "reproduce", "--data", data, "--out", str(out),
                               "--json"], env=env, capture_output=True, text=True)
        ended = time.time()
    wall = ended - t
    if proc.returncode:
        sys.stderr.write(proc.stderr[-4000:])
        raise SystemExit(f"reproduce failed with exit code {proc.returncode}")
    json.loads(proc.stdout)  # exactly one JSON document
    phases = json.loads((out / "results" / "reproduce.json").read_text())["seconds"]
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20  # GiB, the largest child so far
    result = {"wall": round(wall, 1), **phases, "peak_gib": round(peak, 2)}
    cpu = cpu_by_phase(sampler, t, ended, phases)
    return {**result, "cpu": cpu} if cpu else result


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
            times = {k: v for k, v in results[label].items() if k != "cpu"}
            print(f"{label}: " + ", ".join(f"{k} {v:.1f}" + ("" if k == "peak_gib" else "s")
                                           for k, v in times.items()), flush=True)
            if "cpu" in results[label]:
                print(f"{label}, CPU busy (idle core-seconds): " + ", ".join(
                    f"{k} {c['busy_pct']:.0f}% ({c['idle_core_s']:.1f})" for k, c in results[label]["cpu"].items()),
                    flush=True)
            if args.only == "cold":
                break
        print((out / "tables.md").read_text())
        print(json.dumps({"cpu": cpu_model(), "cpu_count": os.cpu_count(), **results}))


if __name__ == "__main__":
    main()
