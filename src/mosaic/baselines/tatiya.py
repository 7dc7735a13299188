"""The Tatiya & Sinapov (2019) baseline: a deep multisensory network on raw recordings, trained end
to end.

Followed from the paper (Tatiya & Sinapov, "Deep Multi-Sensory Object Category Recognition Using
Interactive Behavioral Exploration", ICRA 2019): one network per behavior; a convolutional branch
per modality on the raw signals (camera frames, the audio spectrogram, the joint-torque time
series); the branches' features concatenated and classified into the object categories; trained end
to end with cross-entropy on the fold's training objects only; the behaviors combined by summing
class probabilities weighted by each behavior's training accuracy (as the other methods here).

Chosen here (the paper leaves them open, or CPU cost on 2 cores decides): 8 frames per trial,
resized to 32x32 RGB, a 3-layer 2-D CNN per frame averaged over time; audio resampled to the
behavior's mean length, a log-magnitude STFT (512 points, hop 256) pooled to 32 frequency bands x 32
time steps, a 3-layer 2-D CNN; torques resampled to 64 steps, a 3-layer 1-D CNN over time with the
joints as channels; inputs standardised with training statistics; Adam (lr 1e-3), 30 epochs, batch
32, seeded per (seed, fold). """

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mosaic.data.layouts.recordings import RecordingError, RecordingSet
from mosaic.data.raw.preprocess import resample_time, resample_video, to_mono


@dataclass
class TatiyaConfig:
    frames: int = 8  # frames per trial (evenly resampled)
    image: int = 32  # frame side after resizing
    spec: int = 32  # audio spectrogram: frequency bands and time steps
    haptic_steps: int = 64  # torque samples per trial after resampling
    width: int = 16  # channels of the first conv layer (doubled twice)
    epochs: int = 30
    batch_size: int = 32
    lr: float = 1e-3
    seed: int = 0

    def to_json(self) -> dict:
        return asdict(self)


def _spectrogram(wave: np.ndarray, size: int) -> np.ndarray:
    """``(size, size)`` log-magnitude STFT of a mono waveform, pooled over frequency bands and
    time."""
    from scipy.signal import stft

    _, _, z = stft(wave, nperseg=512, noverlap=256)
    mag = np.log1p(np.abs(z))  # (257, T)
    bands = np.array_split(mag, size, axis=0)
    mag = np.stack([b.mean(0) for b in bands])  # (size, T)
    t = torch.from_numpy(mag[None, None].astype(np.float32))
    return F.interpolate(t, size=(size, size), mode="bilinear", align_corners=False)[0, 0].numpy()


def prepare_behavior(rs: RecordingSet, behavior: str, cfg: TatiyaConfig) -> dict:
    """Raw inputs of every readable trial: ``{"objects", "modalities": {m: array}, "dropped":
    [...]}``."""
    trials, timing, mods = rs.trials(behavior), rs.timing(behavior), rs.modalities(behavior)
    rows: dict[str, list[np.ndarray]] = {m: [] for m in mods}
    objects, numbers, dropped = [], [], []
    for t in trials:
        try:
            x = {}
            if "vision" in mods:
                v = resample_video(rs.read(t, "vision"), cfg.frames)
                v = torch.from_numpy(np.ascontiguousarray(v)).permute(0, 3, 1, 2).float() / 255.0
                x["vision"] = F.interpolate(v, size=(cfg.image, cfg.image), mode="bilinear", antialias=True,
                                            align_corners=False).numpy()
            if "audio" in mods:
                wave = np.nan_to_num(to_mono(rs.read(t, "audio")))
                x["audio"] = _spectrogram(resample_time(wave, timing.audio_samples), cfg.spec)[None]
            if "haptic" in mods:
                x["haptic"] = np.nan_to_num(resample_time(np.asarray(rs.read(t, "haptic"), np.float64),
                                                          cfg.haptic_steps)).T.astype(np.float32)
        except (RecordingError, ValueError) as e:
            dropped.append(f"{t.name} ({e})")
            continue
        for m, a in x.items():
            rows[m].append(a)
        objects.append(t.object)
        numbers.append(t.trial)
    return {"objects": np.array(objects, dtype=str), "trials": np.array(numbers, dtype=np.int64),
            "modalities": {m: np.stack(r).astype(np.float32) for m, r in rows.items() if r}, "dropped": dropped}


def _conv2d(c_in: int, w: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, w, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
        nn.Conv2d(w, 2 * w, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
        nn.Conv2d(2 * w, 4 * w, 3, padding=1), nn.ReLU(), nn.AdaptiveAvgPool2d(1), nn.Flatten())


class TatiyaNet(nn.Module):
    """Per-modality CNN branches (frames, spectrogram, torques), concatenated, then a linear
    classifier."""

    def __init__(self, shapes: dict[str, tuple[int, ...]], n_classes: int, width: int = 16) -> None:
        super().__init__()
        branches = {}
        for m, s in shapes.items():
            if m == "vision":  # (frames, 3, H, W): one 2-D CNN per frame, averaged over time
                branches[m] = _conv2d(3, width)
            elif m == "audio":  # (1, bands, steps)
                branches[m] = _conv2d(1, width)
            else:  # (channels, steps)
                branches[m] = nn.Sequential(
                    nn.Conv1d(s[0], width, 5, padding=2), nn.ReLU(), nn.MaxPool1d(2),
                    nn.Conv1d(width, 2 * width, 5, padding=2), nn.ReLU(), nn.MaxPool1d(2),
                    nn.Conv1d(2 * width, 4 * width, 5, padding=2), nn.ReLU(), nn.AdaptiveAvgPool1d(1), nn.Flatten())
        self.modalities = list(shapes)
        self.branches = nn.ModuleDict(branches)
        self.classifier = nn.Sequential(nn.Dropout(0.2), nn.Linear(4 * width * len(shapes), n_classes))

    def forward(self, x: dict[str, torch.Tensor]) -> torch.Tensor:
        feats = []
        for m in self.modalities:
            if m == "vision":
                b, f = x[m].shape[:2]
                feats.append(self.branches[m](x[m].flatten(0, 1)).view(b, f, -1).mean(1))
            else:
                feats.append(self.branches[m](x[m]))
        return self.classifier(torch.cat(feats, 1))


def _standardise(arrays: dict[str, np.ndarray], fit: np.ndarray) -> dict[str, torch.Tensor]:
    """Per-channel standardisation (axis 1 for frames, spectrogram and torques) with the fit rows'
    statistics."""
    out = {}
    for m, a in arrays.items():
        axes = tuple(i for i in range(a.ndim) if i != (2 if m == "vision" else 1))
        mu = a[fit].mean(axis=axes, keepdims=True)
        sd = a[fit].std(axis=axes, keepdims=True) + 1e-6
        out[m] = torch.from_numpy(((a - mu) / sd).astype(np.float32))
    return out


def train_fold(data: dict, labels: np.ndarray, train: np.ndarray, test: np.ndarray, n_classes: int,
               cfg: TatiyaConfig, fold: int) -> tuple[np.ndarray, float]:
    """Train on ``train`` rows; ``(test class probabilities, training accuracy)``."""
    torch.manual_seed(cfg.seed * 1000 + fold)
    rng = np.random.default_rng([cfg.seed, fold])
    x = _standardise(data["modalities"], train)
    y = torch.from_numpy(labels.astype(np.int64))
    net = TatiyaNet({m: tuple(a.shape[1:]) for m, a in x.items()}, n_classes, cfg.width)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    for _ in range(cfg.epochs):
        net.train()
        order = rng.permutation(train)
        for i in range(0, len(order), cfg.batch_size):
            idx = torch.from_numpy(order[i:i + cfg.batch_size])
            loss = F.cross_entropy(net({m: a[idx] for m, a in x.items()}), y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    net.eval()
    with torch.no_grad():
        p_train = torch.softmax(net({m: a[torch.from_numpy(train)] for m, a in x.items()}), 1).numpy()
        p_test = torch.softmax(net({m: a[torch.from_numpy(test)] for m, a in x.items()}), 1).numpy()
    return p_test, float((p_train.argmax(1) == labels[train]).mean())


def run_tatiya2019(layout: str, data, out, folds: list[int] | None = None, behaviors: list[str] | None = None,
                   seed: int = 0, epochs: int | None = None, progress: bool = True) -> dict:
    """Train and evaluate per (behavior, fold) on a recordings layout; rows as the other methods' in
    ``out``."""
    from mosaic.catalog import get_fold, resolve_behaviors, resolve_folds
    from mosaic.data.loading import open_recordings, recording_layouts
    from mosaic.io import write_json, write_text
    from mosaic.report.tables import markdown_table
    from mosaic.rundir import RunDir, versions
    from mosaic.tasks.category import FoldPrediction, combine_behaviors, summary_row

    if layout not in recording_layouts():
        raise ValueError(f"the Tatiya 2019 baseline reads raw recordings ({', '.join(recording_layouts())}), not "
                         f"{layout!r}")
    cfg = TatiyaConfig(seed=seed, **({"epochs": epochs} if epochs else {}))
    rs = open_recordings(layout, data)
    names = rs.select(None if behaviors is None else resolve_behaviors(behaviors, rs.catalog))
    fold_ids = sorted(set(resolve_folds(folds, rs.catalog)))
    run = RunDir(out)
    write_json(run.config_path, {"config": {"method": "tatiya2019", "layout": layout, "data": str(rs.root),
                                            "folds": fold_ids, "behaviors": names, "network": cfg.to_json()},
                                 "versions": versions()})
    cats = rs.catalog.categories
    preds: dict[str, list[FoldPrediction]] = {}
    rows = []
    for b in names:
        d = prepare_behavior(rs, b, cfg)
        if d["dropped"] and progress:
            log(f"{b}: {len(d['dropped'])} trials unreadable, left out: {'; '.join(d['dropped'][:3])}")
        labels = np.array([cats.index(rs.catalog.category_of(o)) for o in d["objects"]])
        preds[b] = []
        for k in fold_ids:
            f = get_fold(k, rs.catalog)
            train = np.flatnonzero(np.isin(d["objects"], list(f.train)))
            test = np.flatnonzero(np.isin(d["objects"], list(f.test)))
            if len(train) == 0 or len(test) == 0:
                raise ValueError(f"{b} fold {k}: no {'training' if len(train) == 0 else 'test'} trials in {rs.root}")
            proba, train_acc = train_fold(d, labels, train, test, len(cats), cfg, k)
            keys = list(zip(d["objects"][test].tolist(), d["trials"][test].tolist(), strict=True))
            preds[b].append(FoldPrediction(keys, proba, labels[test], train_acc))
            if progress:
                log(f"tatiya2019 {b} fold {k}: {preds[b][-1].accuracy * 100:.1f}%")
        rows.append(summary_row("tatiya2019", b, "end-to-end", [p.accuracy for p in preds[b]]))
    inter = [b for b in names if b in rs.catalog.interactive_behaviors]
    if inter:
        combined = [combine_behaviors({b: preds[b][i] for b in inter}) for i in range(len(fold_ids))]
        rows.append(summary_row("tatiya2019", "all", "end-to-end", [c.accuracy for c in combined]))
    run.write_rows("category", rows)
    tables = ("# Tatiya et al. (2019) baseline: category recognition (%), mean ± std over folds\n\n"
              + markdown_table(["Behavior", "Tatiya 2019 (ours)"],
                               [[r["behavior"], f"{r['mean']:.1f} ± {r['std']:.1f}"] for r in rows]) + "\n")
    write_text(run.root / "tables.md", tables)
    return {"category": rows, "tables": tables}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
