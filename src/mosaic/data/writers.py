"""Writers of every layout: binary (the MOSAIC reference's pickles), native (``.npz`` + JSON) and
raw CY101 (JPEG, WAV, torque text), and the converter of any recording set into the native layout.

Writing pickles is safe (reading them is what the restricted unpickler guards); every file is
written atomically, so an interrupted writer leaves no half file behind. """

from __future__ import annotations

import pickle
import sys
import wave
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mosaic.data.layouts.binary import METADATA as BINARY_METADATA
from mosaic.data.layouts.binary import trial_folder
from mosaic.data.layouts.cy101_raw import RC_DATA, TRIAL_DIR, VISION_PARTS
from mosaic.data.layouts.native import FORMAT, METADATA, trial_file
from mosaic.data.layouts.recordings import HAPTIC_CHANNELS, RecordingError, RecordingSet, Trial
from mosaic.io import atomic_path, write_json


def write_binary_trial(root: Path, behavior: str, obj: str, k: int, arrays: dict[str, np.ndarray]) -> None:
    """Write one trial's pickled arrays (used by the synthesizer and tests; writing pickles is
    safe)."""
    d = Path(root) / behavior / obj / trial_folder(k)
    for m, a in arrays.items():
        with atomic_path(d / f"{m}.bin") as tmp, open(tmp, "wb") as f:
            pickle.dump(np.ascontiguousarray(a), f, protocol=4)


def write_binary_metadata(root: Path, metadata: dict) -> None:
    with atomic_path(Path(root) / BINARY_METADATA) as tmp, open(tmp, "wb") as f:
        pickle.dump(metadata, f, protocol=4)


def write_native_trial(path: Path, arrays: dict[str, np.ndarray], compress: bool = True) -> None:
    """Write one trial's arrays as an ``.npz`` atomically."""
    save = np.savez_compressed if compress else np.savez
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        save(f, **{m: np.ascontiguousarray(a) for m, a in arrays.items()})


def native_metadata(behaviors: dict[str, dict], audio_rate: int = 44100, video_fps: float = 10.0,
                    haptic_rate: float = 500.0, categories: dict[str, str] | None = None) -> dict:
    meta = {"format": FORMAT, "version": 1, "video_fps": video_fps, "audio_rate": audio_rate,
            "haptic_rate": haptic_rate,
            "haptic_channels": [f"joint_{i + 1}" for i in range(HAPTIC_CHANNELS)],
            "behaviors": behaviors}
    if categories:
        meta["categories"] = categories
    return meta


def convert_to_native(
    source: RecordingSet, out: str | Path, behaviors: list[str] | None = None, progress: bool = True,
    on_trial: Callable[[Trial], None] | None = None,
) -> dict:
    """Copy every readable trial of ``source`` into the native layout at ``out``; returns a report.

    Missing and defective recordings are skipped and named in the report (per behavior), never
    fatal. """
    out = Path(out)
    report: dict = {"source": str(source.root), "format": source.format, "out": str(out), "behaviors": {}}
    entries: dict[str, dict] = {}
    rates = set()
    for b in source.select(behaviors):
        trials = source.trials(b)
        issues = source.issues(b)
        mods = source.modalities(b)
        kept: dict[str, list[int]] = {}
        for t in tqdm(trials, desc=f"convert {b}", file=sys.stderr, disable=not progress, leave=False):
            try:
                arrays = {m: source.read(t, m) for m in mods}
            except RecordingError as e:
                (issues.refused if e.kind == "refused" else issues.defective).append(f"{t.name} ({e})")
                continue
            if "audio" in mods:
                rates.add(source.audio_rate(t))
            write_native_trial(trial_file(out, b, t.object, t.trial), arrays)
            kept.setdefault(t.object, []).append(t.trial)
            if on_trial:
                on_trial(t)
        for obj in kept:
            texts = source.texts(b, obj)
            if texts:
                with atomic_path(out / b / obj / "text.txt") as tmp:
                    tmp.write_text("\n".join(texts) + "\n")
        trials_all = sorted({k for ks in kept.values() for k in ks}) or [1, 2, 3, 4, 5]
        entries[b] = {"modalities": mods, "objects": sorted(kept), "trials": trials_all}
        report["behaviors"][b] = {"trials": sum(map(len, kept.values())), **issues.to_json()}
    if len(rates) > 1:
        raise ValueError(f"{source.root}: audio at several sample rates {sorted(rates)}")
    cats = {o: source.catalog.category_of(o) for e in entries.values() for o in e["objects"]}
    write_json(out / METADATA, native_metadata(entries, audio_rate=rates.pop() if rates else 44100,
                                               categories=cats))
    return report


def write_wav(path: Path, audio: np.ndarray, rate: int) -> None:
    """16-bit mono PCM, atomically."""
    pcm = (np.clip(audio, -1, 1) * 32767).astype("<i2")
    with atomic_path(path) as tmp:
        with wave.open(str(tmp), "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(rate)
            w.writeframes(pcm.tobytes())


def write_raw_trial(out: Path, behavior: str, obj: str, k: int, rec: dict[str, np.ndarray], audio_rate: int,
                    part: str = VISION_PARTS[0]) -> None:
    """One trial in the raw CY101 layout: JPEG frames (in the vision folder ``part``), a WAV file
    and ``ttrq0.txt``."""
    from PIL import Image

    vdir = out / part / obj / TRIAL_DIR / f"exec_{k}" / behavior
    vdir.mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(rec["vision"]):
        with atomic_path(vdir / f"{i:05d}.jpg") as tmp:
            Image.fromarray(frame).save(tmp, format="JPEG", quality=90)
    if "audio" not in rec:
        return
    rc = out / RC_DATA / obj / TRIAL_DIR / f"exec_{k}" / behavior
    write_wav(rc / "hearing" / f"{behavior}.wav", rec["audio"], audio_rate)
    lines = "\n".join("\t".join([f"{r[0]:.6f}"] + [f"{v:.5f}" for v in r[1:]]) for r in rec["torques"])
    with atomic_path(rc / "proprioception" / "ttrq0.txt") as tmp:
        tmp.write_text(lines + "\n")
