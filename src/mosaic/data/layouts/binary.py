"""The MOSAIC binary layout (the reference code's), read without running pickled code.

::

    <root>/dataset_metadata.bin                    pickled dict: per behavior {"objects": [...],
                                                   "trials": ["trial-0", ..., "trial-4"],
                                                   "modalities": {"vision"|"audio"|"haptic":
                                                       {"avg_frames", "shape", "min", "max"}}},
                                                   plus "category_ids": {category: int}
    <root>/<behavior>/<object>/<trial>/vision.bin  (frames, H, W, 3) uint8
    <root>/<behavior>/<object>/<trial>/audio.bin   (samples,) waveform, 44.1 kHz
    <root>/<behavior>/<object>/<trial>/haptic.bin  (samples, 7) joint torques
    <root>/<behavior>/<object>/text.txt            descriptions, one per line

Every ``.bin`` is read with :mod:`mosaic.data.layouts.unpickle`; ``trial-k`` is trial ``k + 1`` in
the rows. """

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from mosaic.catalog import Catalog, load_catalog
from mosaic.catalog.names import cy101_order
from mosaic.data.layouts.recordings import (
    MODALITIES,
    LayoutIssues,
    RecordingError,
    RecordingSet,
    Source,
    Trial,
    refuse_outside,
    stat_identity,
    timing_problem,
)
from mosaic.data.layouts.unpickle import (
    CorruptPickleError,
    UnsafePickleError,
    safe_load,
    safe_load_array,
)
from mosaic.data.raw.preprocess import DEFAULT_AUDIO_RATE, BehaviorTiming

METADATA = "dataset_metadata.bin"
_TRIAL = re.compile(r"^trial-(\d+)$")


def trial_number(name: str) -> int:
    """``trial-0`` -> 1 (rows number trials 1..5)."""
    m = _TRIAL.match(name)
    if not m:
        raise ValueError(f"trial folder {name!r} is not of the form trial-<k>")
    return int(m[1]) + 1


def trial_folder(k: int) -> str:
    return f"trial-{k - 1}"


def read_metadata(root: Path) -> dict:
    """The metadata dict, validated; UnsafePickleError if it asks for code, ValueError if
    malformed."""
    path = root / METADATA
    if not path.is_file():
        raise FileNotFoundError(f"not a MOSAIC binary dataset: {path} is missing")
    refuse_outside(path, root)
    meta = safe_load(path)
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: holds a {type(meta).__name__}, expected a dict")
    for b, entry in meta.items():
        if b == "category_ids":
            continue
        if not isinstance(entry, dict) or not {"objects", "trials", "modalities"} <= set(entry):
            raise ValueError(f"{path}: behavior {b!r} needs 'objects', 'trials' and 'modalities'")
        for t in entry["trials"]:
            trial_number(str(t))
        for m, info in entry["modalities"].items():
            if not isinstance(info, dict) or "avg_frames" not in info:
                raise ValueError(f"{path}: {b}/{m} needs 'avg_frames'")
        _check_timing(path, b, entry["modalities"])
    return meta


def _timing(mods: dict) -> BehaviorTiming:
    audio = mods.get("audio")
    rate = int(audio.get("sample_rate", DEFAULT_AUDIO_RATE)) if audio else DEFAULT_AUDIO_RATE
    return BehaviorTiming(avg_frames=float(mods["vision"]["avg_frames"]),
                          avg_audio_samples=float(audio["avg_frames"]) if audio else None, audio_rate=rate)


def _check_timing(path: Path, behavior: str, mods: dict) -> None:
    """A behavior's declared lengths bounded (finite, > 0, at most MAX_TRIAL_SECONDS long) before
    they size anything."""
    if "vision" not in mods:
        return
    try:
        why = timing_problem(_timing(mods))
    except (TypeError, ValueError, OverflowError) as e:
        why = f"avg_frames and sample_rate must be numbers ({e})"
    if why:
        raise ValueError(f"{path}: {behavior}: {why}")


class BinaryDataset(RecordingSet):
    """A MOSAIC binary dataset: metadata, one pickled array per trial and modality."""

    format = "binary"

    def __init__(self, root: str | Path, catalog: Catalog | None = None) -> None:
        super().__init__(root, catalog or load_catalog())
        self.metadata = read_metadata(self.root)

    def behaviors(self) -> list[str]:
        return cy101_order(k for k in self.metadata if k != "category_ids")

    def modalities(self, behavior: str) -> list[str]:
        return [m for m in MODALITIES if m in self.metadata[behavior]["modalities"]]

    def _index(self, behavior: str, issues: LayoutIssues) -> list[Trial]:
        entry = self.metadata[behavior]
        mods = self.modalities(behavior)
        out = []
        for obj in sorted(map(str, entry["objects"])):
            if not self.keep_object(obj, issues, f"{obj}"):
                continue
            for tname in sorted(map(str, entry["trials"])):
                k = trial_number(tname)
                d = self.root / behavior / obj / tname
                sources, absent = {}, []
                for m in mods:
                    p = d / f"{m}.bin"
                    if p.is_file():
                        sources[m] = Source(p, stat_identity(p))
                    else:
                        absent.append(m)
                if absent:
                    issues.missing.append(f"{obj}_t{k} ({', '.join(absent)} missing)")
                    continue
                out.append(Trial(behavior, obj, k, sources))
        return out

    def read(self, trial: Trial, modality: str) -> np.ndarray:
        src = trial.sources[modality]
        try:
            return safe_load_array(src.path)
        except UnsafePickleError as e:
            raise RecordingError(str(e), "refused") from e
        except (CorruptPickleError, OSError) as e:
            raise RecordingError(str(e), "corrupt") from e

    def length(self, trial: Trial, modality: str) -> int:
        raise NotImplementedError("the binary layout takes lengths from its metadata")

    def timing(self, behavior: str) -> BehaviorTiming:
        return _timing(self.metadata[behavior]["modalities"])

    def audio_rate(self, trial: Trial) -> int:
        return self.timing(trial.behavior).audio_rate

    def texts(self, behavior: str, obj: str) -> list[str] | None:
        return self.read_lines(behavior, self.root / behavior / obj / "text.txt")


def binary_catalog(config) -> Catalog:
    """The catalog of the binary layout: CY101's."""
    return load_catalog()
