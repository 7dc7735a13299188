"""Frozen-feature cache vs re-encoding: ``python benchmarks/bench_raw.py [--objects 5] [--behavior
lift_slow]``.

On one synthetic CY101 behavior (binary layout) it reports

1. extraction: frozen-encoder forward passes (frames / clips) and wall time, cold cache vs warm
   cache;
2. training throughput (samples/s) of a MOSAIC model (``MosaicModel`` + InfoNCE, Adam) on the cached
   features vs the MOSAIC reference code's way: every step reads the batch's recordings, resamples
   them and re-runs the frozen encoders before the trainable parts.

``--encoders fake`` swaps in tiny deterministic encoders (to time the plumbing alone).
``--paper-scale`` is the paper's setting: CY101-sized 320x240 frames and durations (``--time-scale
1``), CLIP ViT-B/32 (224x224 inputs) and Wav2CLIP with random weights of their true shapes, the
paper's model (D = 512, the full-width haptic ResNet-18) and batch 10, as the reference code trains.
``--json FILE`` also writes the numbers. Everything runs on the CPU with ``--threads`` torch
threads. """

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from mosaic.config import ModelConfig, TrainConfig
from mosaic.data.layouts.binary import BinaryDataset
from mosaic.data.raw.extract import ExtractOptions, extract
from mosaic.data.raw.preprocess import resample_time, resample_video, to_mono
from mosaic.data.synthetic.synthesize import SynthConfig, choose_objects, synthesize
from mosaic.encoders.frozen.base import FrozenEncoder, load_frozen_encoder
from mosaic.models.losses import info_nce
from mosaic.models.mosaic import MosaicModel


class Counting:
    """Wraps a frozen encoder and counts the rows it encodes."""

    def __init__(self, enc: FrozenEncoder) -> None:
        self.enc, self.rows = enc, 0
        self.id, self.modality, self.dim, self.weights_hash = enc.id, enc.modality, enc.dim, enc.weights_hash

    def preprocess(self, x, **params):
        return self.enc.preprocess(x, **params)

    def encode(self, batch):
        self.rows += len(batch)
        return self.enc.encode(batch)


class FakeVision:
    id, modality, dim, weights_hash = "bench-fake-vision", "vision", 6, "0"

    def preprocess(self, x):
        return np.asarray(x, np.float32) / 255

    def encode(self, b):
        return np.concatenate([b.mean((1, 2)), b.std((1, 2))], 1).astype(np.float32)


class FakeAudio:
    id, modality, dim, weights_hash = "bench-fake-audio", "audio", 8, "0"

    def preprocess(self, x, *, sample_rate):
        return np.log1p(np.abs(np.fft.rfft(x))[: 8 * (len(x) // 16)].reshape(8, -1).sum(1))[None].astype(np.float32)

    def encode(self, b):
        return np.asarray(b, np.float32)


def _encoders(kind: str) -> tuple[Counting, Counting]:
    if kind == "fake":
        return Counting(FakeVision()), Counting(FakeAudio())
    if kind == "paper":  # the paper's encoders: no weights offline, so the true architectures, seeded at random
        return (Counting(load_frozen_encoder("clip-vit-b32", "vision", random_init=True)),
                Counting(load_frozen_encoder("wav2clip", "audio", random_init=True)))
    vision, audio = load_frozen_encoder("efficientnet-lite0", "vision"), load_frozen_encoder("aisfx", "audio")
    return Counting(vision), Counting(audio)


def _step(model: MosaicModel, opt: torch.optim.Optimizer, x: dict[str, torch.Tensor], t: torch.Tensor) -> float:
    model.train()
    loss = info_nce(model(x), t, 1 / 0.07)
    opt.zero_grad()
    loss.backward()
    opt.step()
    return loss.item()


def _batches(n: int, batch: int, steps: int, rng: np.random.Generator):
    for _ in range(steps):
        yield rng.choice(n, size=min(batch, n), replace=False)


def _trainer_throughput(data, model_cfg: ModelConfig, batch: int, epochs: int = 6) -> float:
    """Samples per second of mosaic's own trainer on the cached features: every fold's model in one
    vectorised step (``train_members``), the same model and batch size as the single-model loop."""
    from mosaic.catalog import get_fold, load_catalog, n_folds
    from mosaic.training.trainer import Member, train_members

    objects = sorted(set(data.objects.tolist()))
    catalog = load_catalog().subset(objects)
    folds = [get_fold(k, catalog) for k in range(n_folds(catalog))]
    bank = np.random.default_rng(0).normal(size=(len(objects), 4, 384)).astype(np.float32)
    cfg = dataclasses.replace(TrainConfig.paper(), model=model_cfg, epochs=epochs, batch_size=batch, threads=0)
    members = [Member(data, bank, f) for f in folds]
    train_members(members, objects, dataclasses.replace(cfg, epochs=1), catalog)  # warm-up: kernels per shape
    t0 = time.perf_counter()
    train_members(members, objects, cfg, catalog)
    seconds = time.perf_counter() - t0
    fit = [len(data.rows_of(list(f.train))) for f in folds]
    bsz = min(batch, min(fit))  # as the trainer: max(fit) // bsz steps per epoch, bsz rows per member and step
    return len(folds) * (max(fit) // bsz) * bsz * epochs / seconds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", type=int, default=5)
    p.add_argument("--behavior", default="lift_slow")
    p.add_argument("--size", default="64x48")
    p.add_argument("--time-scale", type=float, default=0.25)
    p.add_argument("--encoders", choices=["real", "fake", "paper"], default="real")
    p.add_argument("--paper-scale", action="store_true",
                   help="320x240 frames, CY101 durations, CLIP ViT-B/32 + Wav2CLIP (random weights), D = 512")
    p.add_argument("--steps", type=int, default=10, help="training steps timed when re-encoding every step")
    p.add_argument("--cached-steps", type=int, default=50, help="training steps timed on cached features")
    p.add_argument("--warmup", type=int, default=8, help="untimed steps first (oneDNN builds kernels per shape)")
    p.add_argument("--batch", type=int, default=10)
    p.add_argument("--threads", type=int, default=1, help="torch threads (1: steady timings on a shared machine)")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    if args.paper_scale:
        args.size, args.time_scale, args.encoders = "320x240", 1.0, "paper"
        args.steps, args.warmup = min(args.steps, 3), min(args.warmup, 2)  # a re-encoding step takes many seconds
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    w, h = (int(v) for v in args.size.split("x"))

    with tempfile.TemporaryDirectory(prefix="bench-raw-") as tmp:
        root, cache = Path(tmp) / "data", Path(tmp) / "cache"
        cfg = SynthConfig(width=w, height=h, time_scale=args.time_scale)
        synthesize(root, "binary", choose_objects(args.objects), [args.behavior], cfg, progress=False)
        rs = BinaryDataset(root)
        vis, aud = _encoders(args.encoders)
        opts = ExtractOptions(progress=False)
        timing = rs.timing(args.behavior)

        t0 = time.perf_counter()
        data = extract(rs, [args.behavior], vis, aud, cache, opts)[args.behavior]
        cold_s = time.perf_counter() - t0
        cold = (vis.rows, aud.rows)
        t0 = time.perf_counter()
        warm_data = extract(BinaryDataset(root), [args.behavior], vis, aud, cache, opts)[args.behavior]
        warm_s = time.perf_counter() - t0
        warm = (vis.rows - cold[0], aud.rows - cold[1])
        assert np.array_equal(warm_data.modalities["vision"], data.modalities["vision"])
        n = len(data)
        frames = n * timing.video_frames

        shapes = {m: a.shape[1:] for m, a in data.modalities.items()}
        text = torch.nn.functional.normalize(torch.randn(n, 384), dim=-1)  # fixed per-row targets
        model_cfg = TrainConfig.paper().model if args.paper_scale else ModelConfig(dim=128, hidden=256)
        model = MosaicModel(shapes, 384, model_cfg)
        opt = torch.optim.Adam(model.parameters(), lr=1e-4, fused=True)  # as the trainer: one pass per step
        arrays = {m: torch.from_numpy(np.ascontiguousarray(a)) for m, a in data.modalities.items()}
        rng = np.random.default_rng(0)
        for idx in _batches(n, args.batch, args.warmup, rng):
            _step(model, opt, {m: a[idx] for m, a in arrays.items()}, text[idx])
        t0 = time.perf_counter()
        samples = 0
        for idx in _batches(n, args.batch, args.cached_steps, rng):
            _step(model, opt, {m: a[idx] for m, a in arrays.items()}, text[idx])
            samples += len(idx)
        cached_sps = samples / (time.perf_counter() - t0)
        trainer_sps = _trainer_throughput(data, model_cfg, args.batch)

        trials = rs.trials(args.behavior)
        t0 = time.perf_counter()
        samples = 0
        for idx in _batches(n, args.batch, args.steps, rng):
            frames_b, waves, haptic = [], [], []
            for i in idx:  # what the reference DataLoader does on every batch: read and resample ...
                t = trials[i]
                frames_b.append(vis.preprocess(resample_video(rs.read(t, "vision"), timing.video_frames)))
                wave = resample_time(to_mono(rs.read(t, "audio")), timing.audio_samples)
                waves.append(aud.preprocess(wave, sample_rate=timing.audio_rate))
                haptic.append(resample_time(rs.read(t, "haptic"), timing.haptic_samples))
            # ... then its model runs the frozen encoders on the whole batch (all frames at once)
            emb = vis.encode(np.concatenate(frames_b)).reshape(len(idx), timing.video_frames, -1).mean(1)
            x = {"vision": emb, "audio": aud.encode(np.concatenate(waves)), "haptic": haptic}
            xt = {m: torch.from_numpy(np.stack(v).astype(np.float32)) for m, v in x.items()}
            _step(model, opt, xt, text[idx])
            samples += len(idx)
        reencode_sps = samples / (time.perf_counter() - t0)

    result = {
        "behavior": args.behavior, "trials": n, "frames_per_trial": timing.video_frames, "frames": frames,
        "encoders": [vis.id, aud.id], "size": args.size, "threads": args.threads, "paper_scale": args.paper_scale,
        "model": {"dim": model_cfg.dim, "hidden": model_cfg.hidden},
        "input_shapes": {m: list(v) for m, v in shapes.items()},
        "extract_cold": {"seconds": round(cold_s, 3), "vision_forward_frames": cold[0], "audio_forward_clips": cold[1],
                         "forward_passes_per_frame": round(cold[0] / frames, 3)},
        "extract_warm": {"seconds": round(warm_s, 3), "vision_forward_frames": warm[0], "audio_forward_clips": warm[1],
                         "forward_passes_per_frame": round(warm[0] / frames, 3)},
        "train_samples_per_s": {"cached": round(cached_sps, 1), "reencode_every_step": round(reencode_sps, 1),
                                "speedup": round(cached_sps / reencode_sps, 1),
                                "cached_trainer_folds_vectorised": round(trainer_sps, 1),
                                "trainer_speedup": round(trainer_sps / reencode_sps, 1)},
    }
    print(f"{args.behavior}: {n} trials x {timing.video_frames} frames ({args.size}), encoders {vis.id} + {aud.id}, "
          f"{args.threads} threads")
    print(f"  extraction, cold cache: {cold_s:7.2f} s, {cold[0]} frame + {cold[1]} clip forward passes "
          f"({cold[0] / frames:.2f} per frame)")
    print(f"  extraction, warm cache: {warm_s:7.2f} s, {warm[0]} frame + {warm[1]} clip forward passes")
    print(f"  training, cached features:        {cached_sps:9.1f} samples/s")
    print(f"  training, re-encoding every step: {reencode_sps:9.1f} samples/s "
          f"({cached_sps / reencode_sps:.1f}x slower)")
    print(f"  training, cached, mosaic's trainer (every fold's model in one step): {trainer_sps:9.1f} samples/s "
          f"({trainer_sps / reencode_sps:.1f}x the re-encoding loop)")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    json.dump(result, sys.stderr)
    sys.stderr.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
