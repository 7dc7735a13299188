"""Decoding at the encoder's own speed: ``python benchmarks/bench_decode.py [--trials 100]``.

Generates a realistic recording in a temporary folder -- per trial a 10 s, 640x480, 30 fps H.264
camera (moving shapes over noise), a 44.1 kHz 16-bit WAV and a 6-channel 500 Hz CSV, as file trials
of the native layout -- then, in one run:

1. end to end: the camera extracted through the real extractor (``mosaic.data.raw.extract``: probe,
   PyAV decoding streamed, resampled to 10 fps and resized to the encoder's input while decoded,
   preprocessing, the frozen encoder, the feature cache), cold cache: frames decoded and encoded per
   second;
2. bare: the frozen encoder's batched forward (``encode``) alone on the same frames, decoded and
   preprocessed beforehand and held in memory: frames per second;
3. the process's peak resident memory while it extracts (sampled every 20 ms), and how much the
   first round's extraction added to the memory before it (later rounds' peaks also hold what the
   bare forward's frames left in the heap).

The trials go in rounds of ``--per-round``: each round extracts its trials end to end, then runs the
bare forward on the same frames, so the two are paired in time (the load of a shared machine varies
within a run); the rates are over all rounds, ``ratio_per_round`` and ``median_ratio`` per round.
The target is end to end >= 0.8x bare. ``--encoder`` (default ``efficientnet-lite0``, the default
frozen vision encoder), ``--threads`` torch threads, ``--malloc`` the allocator policy both run
under (``mosaic.allocator``; default ``retain``, extraction's), ``--json FILE`` also writes the
numbers. Run it on a quiet machine: ``python benchmarks/bench_decode.py --threads 1``. """

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch

from mosaic import allocator
from mosaic.data.decode.audio import write_audio
from mosaic.data.decode.tables import write_csv
from mosaic.data.decode.video import write_video
from mosaic.data.layouts.native import METADATA, NativeDataset
from mosaic.data.raw.extract import ExtractOptions, extract
from mosaic.encoders.frozen.base import load_frozen_encoder
from mosaic.io import write_json

CHANNELS = ["fx", "fy", "fz", "tx", "ty", "tz"]


def _frames(n: int, w: int, h: int, seed: int):
    """Moving shapes over a noisy, slowly changing background (what an H.264 camera compresses like a
    lab scene, not like a flat colour)."""
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 40, (h, w, 3), dtype=np.uint8)
    yy, xx = np.mgrid[0:h, 0:w]
    for i in range(n):
        f = (noise + np.uint8(60 + 40 * np.sin(i / 30))).astype(np.uint8)
        cx, cy = int(w / 2 + w / 3 * np.sin(i / 20)), int(h / 2 + h / 4 * np.cos(i / 25))
        f[(xx - cx) ** 2 + (yy - cy) ** 2 < (h // 6) ** 2] = (200, 60 + i % 100, 40)
        yield f


def write_recordings(root: Path, trials: int, seconds: float, fps: float, size: tuple[int, int]) -> Path:
    """``trials`` file trials of one behavior (3 distinct recordings, the others copies of them)."""
    w, h = size
    objects = [f"thing_{i + 1}" for i in range(trials)]
    for i, o in enumerate(objects):
        d = root / "squeeze" / o / "trial_1"
        if i < 3:
            write_video(d / "camera.mp4", _frames(int(seconds * fps), w, h, i), fps, crf=23, preset="veryfast")
            t = np.arange(int(seconds * 44100)) / 44100
            write_audio(d / "mic.wav", 0.3 * np.sin(2 * np.pi * 440 * t) + 0.01 * np.random.default_rng(i).normal(
                size=len(t)), 44100)
            write_csv(d / "wrench.csv", np.random.default_rng(i).normal(size=(int(seconds * 500), 6)), CHANNELS)
        else:
            shutil.copytree(root / "squeeze" / objects[i % 3] / "trial_1", d)
    write_json(root / METADATA, {
        "format": "mosaic-native", "version": 2, "name": "bench-decode",
        "modalities": {"camera": {"kind": "frames", "rate": fps}, "mic": {"kind": "audio", "rate": 44100},
                       "wrench": {"kind": "timeseries", "rate": 500, "channels": CHANNELS}},
        "behaviors": {"squeeze": {"modalities": ["camera", "mic", "wrench"], "objects": objects, "trials": [1]}},
        "objects": {o: {"category": "thing"} for o in objects}})
    return root


def subset(root: Path, objects: list[str]) -> NativeDataset:
    """The dataset at ``root`` restricted to ``objects`` (one round's trials)."""
    meta = json.loads((root / METADATA).read_text())
    meta["behaviors"]["squeeze"]["objects"] = objects
    meta["objects"] = {o: meta["objects"][o] for o in objects}
    return NativeDataset(root, metadata=meta)


def preprocessed(rs: NativeDataset, enc) -> np.ndarray:
    """The trials' frames decoded, resampled and preprocessed, in memory: one array, filled chunk by
    chunk (one mapping, handed back whole when freed, whatever the allocator's policy)."""
    timing = rs.timing("squeeze")
    size = getattr(enc, "input_size", None)
    trials = list(rs.trials("squeeze"))
    out, i = None, 0
    for t in trials:
        for c in rs.read_frames(t, "camera", timing.video_frames, size):
            x = enc.preprocess(c)
            if out is None:
                out = np.empty((len(trials) * timing.video_frames, *x.shape[1:]), x.dtype)
            out[i:i + len(x)] = x
            i += len(x)
    return out[:i]


def bare_seconds(enc, x: np.ndarray, batch: int) -> float:
    """Seconds of ``enc.encode`` alone on ``x``, in batches of ``batch`` (the extractor's)."""
    start = time.perf_counter()
    for i in range(0, len(x), batch):
        enc.encode(x[i:i + batch])
    return time.perf_counter() - start


def rss_bytes() -> int:
    """The process's resident memory now (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class PeakRSS:
    """The largest resident memory seen while the block runs (sampled every 20 ms)."""

    def __enter__(self) -> PeakRSS:
        self.peak, self._stop = rss_bytes(), threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, rss_bytes())

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, rss_bytes())


def end_to_end(rs: NativeDataset, enc, cache: Path, malloc: str = "retain") -> tuple[float, int, int]:
    """Seconds of the camera's extraction (cold cache), the frames encoded and the peak resident
    memory (bytes) meanwhile."""
    opts = ExtractOptions(progress=False, modalities=("camera",), malloc=malloc)
    with PeakRSS() as mem:
        start = time.perf_counter()
        out = extract(rs, vision_encoder=enc, cache_dir=cache, opts=opts)
        wall = time.perf_counter() - start
    return wall, int(out["squeeze"].report.trials * rs.timing("squeeze").video_frames), mem.peak


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--size", default="640x480", help="WxH of the camera")
    p.add_argument("--encoder", default="efficientnet-lite0")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.add_argument("--malloc", default="retain", choices=allocator.POLICIES, help="the allocator policy both run under")
    p.add_argument("--per-round", type=int, default=10, help="trials per round: each round extracts its trials end "
                   "to end, then runs the bare forward on the same frames (paired in time: a shared machine's load "
                   "varies)")
    p.add_argument("--json", help="also write the numbers here")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        root = write_recordings(Path(tmp) / "data", args.trials, args.seconds, args.fps, size)
        generated = time.perf_counter() - t0
        allocator.apply(args.malloc)  # the bare forward runs under extraction's policy too
        enc = load_frozen_encoder(args.encoder, "vision")
        enc.encode(enc.preprocess(np.zeros((4, size[1], size[0], 3), np.uint8)))  # warm-up
        before = rss_bytes()
        objects = sorted(json.loads((root / METADATA).read_text())["objects"])
        whole = NativeDataset(root)
        decoded = sum(whole.length(t, "camera") for t in whole.trials("squeeze"))
        rounds, peak, first = [], 0, None
        for r in range(0, len(objects), args.per_round):
            part = objects[r:r + args.per_round]
            if len(part) < 2:  # a round of one object has no folds: it joins the one before
                break
            wall, frames, top = end_to_end(subset(root, part), enc, Path(tmp) / f"cache{r}", args.malloc)
            peak, first = max(peak, top), top if first is None else first
            x = preprocessed(subset(root, part), enc)
            rounds.append((frames, wall, bare_seconds(enc, x, ExtractOptions().batch_size)))
            del x
    frames = sum(f for f, _, _ in rounds)
    e2e, bare = frames / sum(w for _, w, _ in rounds), frames / sum(b for _, _, b in rounds)
    ratios = [b / w for _, w, b in rounds]
    result = {"trials": args.trials, "camera": f"{args.size} {args.fps:g} fps {args.seconds:g} s H.264",
              "encoder": enc.id, "torch_threads": torch.get_num_threads(), "generated_s": round(generated, 1),
              "video_frames_decoded": decoded, "frames_encoded": frames, "end_to_end_fps": round(e2e, 2),
              "bare_forward_fps": round(bare, 2), "ratio": round(e2e / bare, 3),
              "ratio_per_round": [round(v, 3) for v in ratios], "median_ratio": round(float(np.median(ratios)), 3),
              "malloc": args.malloc, "peak_rss_mb_extraction": round(peak / 2**20, 1),
              "rss_growth_mb_first_round": round((first - before) / 2**20, 1)}
    print(json.dumps(result, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
