"""Device timings: ``python benchmarks/bench_device.py --data DIR [--device auto] [--json FILE]``.

On whatever device is present (``--device auto``: the GPU when there is one) it times

1. a small ``reproduce``-style run on the CY101 features (training both fusions for ``--behaviors``
   and ``--folds``, then category probes), on the chosen device and on the CPU;
2. raw frozen extraction (efficientnet-lite0 over synthetic frames) on the device, float32 and, on
   CUDA, float16.

Every number is printed with the device that produced it; compare timings only on the same machine.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from mosaic.config import ComputeConfig, DatasetConfig, RunConfig, TrainConfig
from mosaic.devices import resolve_device
from mosaic.encoders.frozen.base import load_frozen_encoder
from mosaic.pipeline import train_run
from mosaic.tasks.category import evaluate_category


def time_run(data: str, device: str, behaviors: list[str], folds: list[int], epochs: int) -> float:
    with tempfile.TemporaryDirectory() as out:
        cfg = RunConfig(out=out, dataset=DatasetConfig(root=data), behaviors=behaviors, folds=folds,
                        probes=["mlp"], train=TrainConfig(epochs=epochs), compute=ComputeConfig(device=device))
        t = time.perf_counter()
        train_run(cfg, progress=False)
        evaluate_category(out)
        return time.perf_counter() - t


def time_extraction(device: str, half: bool, frames: int) -> float:
    enc = load_frozen_encoder("efficientnet-lite0", "vision", device=device, half=half)
    x = enc.preprocess(np.random.default_rng(0).integers(0, 255, (frames, 240, 320, 3), dtype=np.uint8))
    enc.encode(x[:8])  # warm-up (CUDA context, kernels)
    t = time.perf_counter()
    enc.encode(x)
    if enc.device.type == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="CY101 data folder (with features/)")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--behaviors", default="tap,push,shake")
    ap.add_argument("--folds", default="0,1")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--frames", type=int, default=256)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    dev = str(resolve_device(a.device))
    behaviors, folds = a.behaviors.split(","), [int(k) for k in a.folds.split(",")]
    out = {"device": dev, "gpu": torch.cuda.get_device_name() if dev.startswith("cuda") else None}
    for d in dict.fromkeys([dev, "cpu"]):
        out[f"reproduce_s[{d}]"] = round(time_run(a.data, d, behaviors, folds, a.epochs), 2)
        out[f"extract_frames_per_s[{d}]"] = round(a.frames / time_extraction(d, False, a.frames), 1)
    if dev.startswith("cuda"):
        out[f"extract_frames_per_s[{dev},float16]"] = round(a.frames / time_extraction(dev, True, a.frames), 1)
    print(json.dumps(out, indent=1))
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
