"""A synthetic CY101 for machines without the data: the real catalog's objects, signals that follow
their properties.

``mosaic data synthesize --out DIR [--format binary|raw] [--objects N] [--behaviors ...] [--size
WxH] [--seed S]`` writes the MOSAIC binary layout (default) or the raw CY101 download layout.

Objects: the 5-fold by-object protocol tests, in fold k, the k-th object of every category, so it
needs five objects per category. ``--objects N`` therefore takes whole categories: ``N // 5``
categories (all five of their objects), chosen greedily so that together they cover as many property
values as possible, then (10 objects or more) with single categories swapped while that gives more
folds commands at every L5 property type (the default 25 objects support every fetch level in every
fold); the same choice for every seed. ``N < 5`` takes the first N objects of the most varied
category (no folds possible); ``--categories a,b`` names them instead. All 100 objects: ``--objects
100``.

What the signals encode, and what they do not, is in :mod:`mosaic.data.synthetic.signals`. Sizes are
small by default (64x48 frames, a quarter of CY101's durations, see ``time_scale``) so that a whole
synthetic set is written in seconds to minutes; everything is vectorised numpy.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mosaic.catalog import (
    BEHAVIORS,
    N_TRIALS,
    Catalog,
    check_behavior,
    get_fold,
    load_catalog,
    n_folds,
)
from mosaic.catalog.names import cy101_behavior_modalities
from mosaic.data.layouts.cy101_raw import VISION_PARTS
from mosaic.data.raw.preprocess import VIDEO_FPS
from mosaic.data.synthetic.signals import (
    object_latent,
    render_audio,
    render_frames,
    render_torques,
    stable_rng,
    trial_frames,
)
from mosaic.data.writers import write_binary_metadata, write_binary_trial, write_raw_trial
from mosaic.io import atomic_path, write_json

FORMATS = ("binary", "raw")


@dataclass(frozen=True)
class SynthConfig:
    """Sizes of a synthetic set. ``time_scale`` multiplies CY101's per-behavior durations."""

    width: int = 64
    height: int = 48
    time_scale: float = 0.25
    audio_rate: int = 44100
    haptic_rate: int = 500
    seed: int = 0
    texts: int = 20

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ValueError(f"frames must be at least 8x8, got {self.width}x{self.height}")
        if not 0 < self.time_scale <= 4:
            raise ValueError(f"time_scale must be in (0, 4], got {self.time_scale}")
        if self.audio_rate < 1000 or self.haptic_rate < 50:
            raise ValueError("audio_rate must be >= 1000 Hz and haptic_rate >= 50 Hz")


def parse_size(text: str) -> tuple[int, int]:
    """``"64x48"`` -> ``(64, 48)``."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"size must be WIDTHxHEIGHT (e.g. 64x48), got {text!r}") from None
    return w, h


def choose_objects(n: int, catalog: Catalog | None = None, categories: list[str] | None = None) -> list[str]:
    """The objects of a synthetic set (see the module docstring for the rule)."""
    catalog = catalog or load_catalog()
    if categories:
        unknown = [c for c in categories if c not in catalog.categories]
        if unknown:
            raise ValueError(f"unknown categories {unknown}; known: {', '.join(catalog.categories)}")
        return sorted(o for c in categories for o in catalog.objects_of(c))
    if n < 1:
        raise ValueError(f"--objects must be >= 1, got {n}")
    chosen: list[str] = []
    covered: set[str] = set()
    left = list(catalog.categories)
    values = {c: {v for o in catalog.objects_of(c) for v in catalog.get(o).values} for c in left}
    for _ in range(max(1, min(n // 5, len(left)))):
        # most new property values first; ties go to the alphabetically first category
        best = max(left, key=lambda c: (len(values[c] - covered), [-ord(ch) for ch in c]))
        left.remove(best)
        chosen.append(best)
        covered |= values[best]
    if n >= 10:
        chosen = _with_every_fetch_level(chosen, left, catalog)
    objs = sorted(o for c in chosen for o in catalog.objects_of(c))
    return objs if n >= 5 else catalog.objects_of(chosen[0])[:n]


def fetch_levels_supported(categories: list[str], catalog: Catalog) -> int:
    """How many (fold, L5 property type) pairs have a command over these categories' objects: a test
    object with a value of the type and a test object of another category with another known value
    of it."""
    sub = catalog.subset([o for c in categories for o in catalog.objects_of(c)])
    types = [t for t in sub.property_types if t != "Reflection"]  # the L5 types (commands.L5_TYPES)
    n = 0
    for k in range(n_folds(sub)):
        test = [sub.get(o) for o in get_fold(k, sub).test]
        for t in types:
            n += any(a.category != b.category and b.properties.get(t)
                     and any(not b.has(v) for v in a.properties.get(t, ())) for a in test for b in test)
    return n


def _with_every_fetch_level(chosen: list[str], left: list[str], catalog: Catalog) -> list[str]:
    """``chosen`` with single categories swapped for unused ones while that lets more (fold, L5
    type) pairs have commands (first improving swap in a fixed order, until none improves): the
    greedy cover of values alone can leave a level without commands in some fold (L5/Weight on the
    default 25 objects)."""
    chosen, left = list(chosen), sorted(left)
    score = fetch_levels_supported(chosen, catalog)
    improved = True
    while improved:
        improved = False
        for i in range(len(chosen)):
            for c in left:
                trial = chosen[:i] + [c] + chosen[i + 1:]
                s = fetch_levels_supported(trial, catalog)
                if s > score:
                    left = sorted([*(x for x in left if x != c), chosen[i]])
                    chosen, score, improved = trial, s, True
                    break
            if improved:
                break
    return chosen


def synthesize_trial(obj: str, behavior: str, trial: int, cfg: SynthConfig,
                     catalog: Catalog | None = None) -> dict[str, np.ndarray]:
    """One trial: ``vision`` (F, H, W, 3) uint8, ``audio`` (S,) float32, ``torques`` (N, 8) with
    timestamps."""
    catalog = catalog or load_catalog()
    lat = object_latent(catalog.get(obj), cfg.seed)
    rng = stable_rng("trial", cfg.seed, obj, behavior, trial)
    f = trial_frames(behavior, cfg.time_scale, rng)
    out = {"vision": render_frames(lat, behavior, f, cfg.width, cfg.height, rng)}
    if "audio" in cy101_behavior_modalities(behavior):
        dur = f / VIDEO_FPS
        out["audio"] = render_audio(lat, behavior, dur * rng.uniform(0.98, 1.02), cfg.audio_rate, rng)
        out["torques"] = render_torques(lat, behavior, dur * rng.uniform(0.98, 1.02), cfg.haptic_rate, rng)
    return out


def synthesize(out: str | Path, fmt: str = "binary", objects: list[str] | int = 25,
               behaviors: list[str] | None = None, cfg: SynthConfig | None = None,
               catalog: Catalog | None = None, progress: bool = True) -> dict:
    """Write a synthetic CY101 at ``out`` in layout ``fmt``; returns a summary (also
    ``synthetic.json``)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; choose {' or '.join(FORMATS)}")
    cfg = cfg or SynthConfig()
    catalog = catalog or load_catalog()
    objs = choose_objects(objects, catalog) if isinstance(objects, int) else sorted(objects)
    for o in objs:
        catalog.get(o)
    behaviors = [check_behavior(b, catalog) for b in (behaviors or BEHAVIORS)]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stats: dict[str, dict[str, list]] = {b: {"frames": [], "audio": [], "haptic": [], "amin": [], "amax": [],
                                             "hmin": [], "hmax": []} for b in behaviors}
    jobs = [(b, o, k) for b in behaviors for o in objs for k in range(1, N_TRIALS + 1)]
    for b, o, k in tqdm(jobs, desc="synthesize", unit="trial", file=sys.stderr, disable=not progress):
        rec = synthesize_trial(o, b, k, cfg, catalog)
        s = stats[b]
        s["frames"].append(len(rec["vision"]))
        if "audio" in rec:
            s["audio"].append(len(rec["audio"]))
            s["haptic"].append(len(rec["torques"]))
            s["amin"].append(float(rec["audio"].min()))
            s["amax"].append(float(rec["audio"].max()))
            s["hmin"].append(float(rec["torques"][:, 1:].min()))
            s["hmax"].append(float(rec["torques"][:, 1:].max()))
        if fmt == "binary":
            arrays = {"vision": rec["vision"]}
            if "audio" in rec:
                arrays["audio"] = rec["audio"]
                arrays["haptic"] = rec["torques"][:, 1:].astype(np.float32)
            write_binary_trial(out, b, o, k, arrays)
        else:
            part = VISION_PARTS[stable_rng("part", o).integers(len(VISION_PARTS))]
            write_raw_trial(out, b, o, k, rec, cfg.audio_rate, part)
    if fmt == "binary":
        _write_texts(out, behaviors, objs, cfg, catalog)
        write_binary_metadata(out, _binary_metadata(behaviors, objs, stats, cfg, catalog))
    summary = {"format": fmt, "objects": objs, "categories": sorted({catalog.category_of(o) for o in objs}),
               "behaviors": behaviors, "trials": len(jobs), "width": cfg.width, "height": cfg.height,
               "time_scale": cfg.time_scale, "audio_rate": cfg.audio_rate, "haptic_rate": cfg.haptic_rate,
               "seed": cfg.seed}
    write_json(out / "synthetic.json", summary)
    return summary


def _binary_metadata(behaviors, objs, stats, cfg: SynthConfig, catalog: Catalog) -> dict:
    meta: dict = {}
    for b in behaviors:
        s = stats[b]
        mods = {"vision": {"avg_frames": float(np.mean(s["frames"])), "shape": (cfg.height, cfg.width, 3),
                           "min": 0, "max": 255}}
        if s["audio"]:
            mods["audio"] = {"avg_frames": float(np.mean(s["audio"])), "shape": (), "min": min(s["amin"]),
                             "max": max(s["amax"]), "sample_rate": cfg.audio_rate}
            mods["haptic"] = {"avg_frames": float(np.mean(s["haptic"])), "shape": (7,), "min": min(s["hmin"]),
                              "max": max(s["hmax"])}
        meta[b] = {"objects": list(objs), "trials": [f"trial-{k}" for k in range(N_TRIALS)], "modalities": mods}
    meta["category_ids"] = {c: i for i, c in enumerate(catalog.categories)}
    return meta


def _write_texts(out: Path, behaviors, objs, cfg: SynthConfig, catalog: Catalog) -> None:
    from mosaic.text.descriptions import describe

    for b in behaviors:
        for o in objs:
            with atomic_path(out / b / o / "text.txt") as tmp:
                tmp.write_text("\n".join(describe(o, b, cfg.texts, cfg.seed, catalog=catalog)) + "\n")
