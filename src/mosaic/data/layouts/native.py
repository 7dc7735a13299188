"""The native layout: mosaic's own pickle-free format for recordings of any robot.

::

    <root>/mosaic_dataset.json
        {"format": "mosaic-native", "version": 1,
         "video_fps": 10, "audio_rate": 44100, "haptic_rate": 500,
         "haptic_channels": ["joint_1", ..., "joint_7"],
         "behaviors": {"<behavior>": {"modalities": ["vision", "audio", "haptic"],
                                      "objects": ["<object>", ...], "trials": [1, 2, 3, 4, 5]}},
         "categories": {"<object>": "<category>"}}            (optional)
    <root>/<behavior>/<object>/trial_<k>.npz                  one trial, k = 1..5, members:
        vision  (frames, H, W, 3) uint8     camera frames at ``video_fps``
        audio   (samples,) or (samples, channels)   waveform at ``audio_rate`` (float in [-1, 1] or int16)
        haptic  (samples, channels) float   joint torques at ``haptic_rate`` (any rate: resampled by length)
    <root>/<behavior>/<object>/text.txt                       descriptions, one per line (optional)

A behavior lists the modalities it has (``look``: vision only). Files are read with
``np.load(allow_pickle=False)``; lengths come from the ``.npy`` headers, cache identities from each
member's CRC, so re-writing one modality of a trial invalidates only that modality's cached
features. The full description is ``docs/dataset-format.md``; converters from the binary and raw
CY101 layouts are :func:`convert_to_native`. """

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from mosaic.catalog import Catalog, load_catalog
from mosaic.catalog.names import cy101_behavior_modalities, cy101_order
from mosaic.data.decode import DecodeError
from mosaic.data.layouts.files import FileRecording, FileTrials, is_file_trial
from mosaic.data.layouts.files import read as read_file
from mosaic.data.layouts.recordings import (
    MAX_MEMBER_BYTES,
    MAX_RATE,
    MODALITIES,
    LayoutIssues,
    RecordingError,
    RecordingSet,
    Source,
    Trial,
    duration_problem,
    refuse_outside,
)
from mosaic.data.layouts.spec import (
    V1_KINDS,
    load_spec_json,
    modality_specs,
    safe_name,
    spec_catalog,
    validate_spec,
)
from mosaic.data.raw.preprocess import VIDEO_FPS

METADATA = "mosaic_dataset.json"
FORMAT = "mosaic-native"
VERSION = 2  # written by this mosaic's own-robot datasets; version 1 (CY101 behaviors and modalities) still reads
VERSIONS = (1, 2)


def trial_file(root: Path, behavior: str, obj: str, k: int) -> Path:
    return Path(root) / behavior / obj / f"trial_{k}.npz"


def read_native_metadata(root: Path) -> dict:
    path = Path(root) / METADATA
    if not path.is_file():
        raise FileNotFoundError(f"not a mosaic native dataset: {path} is missing")
    refuse_outside(path, Path(root))
    meta = load_spec_json(path)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ValueError(f"{path}: 'format' must be {FORMAT!r}")
    if meta.get("version") not in VERSIONS:
        raise ValueError(f"{path}: version {meta.get('version')!r} not supported (this mosaic reads "
                         f"{', '.join(map(str, VERSIONS))})")
    if meta["version"] == 2:
        validate_spec(path, meta)
        return meta
    for key in ("video_fps", "audio_rate", "haptic_rate"):
        r = meta.get(key, 1)
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0 < r <= MAX_RATE:  # NaN fails too
            raise ValueError(f"{path}: {key} must be a rate > 0 and <= {MAX_RATE:g}, got {r!r:.40}")
    behaviors = meta.get("behaviors")
    if not isinstance(behaviors, dict) or not behaviors:
        raise ValueError(f"{path}: 'behaviors' must map behavior names to their objects and trials")
    for b, entry in behaviors.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("objects"), list):
            raise ValueError(f"{path}: behavior {b!r} needs an 'objects' list")
        unknown = set(entry.get("modalities", cy101_behavior_modalities(b))) - set(MODALITIES)
        if unknown:
            raise ValueError(f"{path}: behavior {b!r} has unknown modalities {sorted(unknown)}")
    _v1_safe_names(path, meta)
    return meta


def _v1_safe_names(path: Path, meta: dict) -> None:
    """A v1 spec's behavior, object and category names are safe file names
    (:func:`mosaic.names.name_problem`)."""
    for b, entry in meta["behaviors"].items():
        safe_name(path, "behaviors", "behavior", b)
        for o in entry["objects"]:
            safe_name(path, f"behaviors.{b}.objects", "object", o)
    cats = meta.get("categories") or {}
    if not isinstance(cats, dict):
        raise ValueError(f"{path}: 'categories' must map objects to their categories")
    for o, c in cats.items():
        safe_name(path, "categories", "object", o)
        safe_name(path, f"categories.{o}", "category", c)


def npy_member_shape(zf: zipfile.ZipFile, member: str) -> tuple[int, ...]:
    """Shape of an ``.npy`` member read from its header only, checked against the member's size: a
    header that declares more data than the member holds (a lying header) is a ValueError, before
    its lengths are used."""
    return npy_member_header(zf, member)[0]


def npy_member_header(zf: zipfile.ZipFile, member: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of an ``.npy`` member from its header only (checked as
    :func:`npy_member_shape`)."""
    with zf.open(member) as f:
        major, _ = np.lib.format.read_magic(f)
        read = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        shape, _, dtype = read(f)
        offset = f.tell()
    declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if declared > MAX_MEMBER_BYTES:  # refused before a byte of it is decompressed
        raise ValueError(f"{member} declares shape {tuple(shape)} ({declared} bytes of {dtype}), more than the "
                         f"{MAX_MEMBER_BYTES} bytes a recording may hold")
    size = zf.getinfo(member).file_size
    if offset + declared != size:
        raise ValueError(f"{member} declares shape {tuple(shape)} ({declared} bytes of {dtype}) but holds "
                         f"{size - offset} bytes")
    return tuple(shape), dtype


class NativeDataset(FileTrials, RecordingSet):
    """A dataset in the native layout."""

    format = "native"

    def __init__(self, root: str | Path, catalog: Catalog | None = None, metadata: dict | None = None) -> None:
        """``metadata``: the dataset's spec when it comes from elsewhere than
        ``root/mosaic_dataset.json`` (a folder of new objects laid out as a trained dataset,
        :func:`discover_metadata`)."""
        self.metadata = read_native_metadata(Path(root)) if metadata is None else metadata
        self.version = self.metadata["version"]
        path = Path(root) / METADATA
        self.specs = modality_specs(path, self.metadata) if self.version == 2 else {}
        if catalog is None:  # version 1 holds CY101's behaviors and modalities
            catalog = spec_catalog(path, self.metadata) if self.version == 2 else load_catalog()
        super().__init__(root, catalog)
        self._shapes: dict[Path, dict[str, tuple[int, ...]]] = {}
        self._rate_confirmed: set[str] = set()  # timed modalities a trial's other modality agreed with
        self._files: dict[str, FileRecording] = {}  # file trials' recordings, by their sources' identity

    def behaviors(self) -> list[str]:
        if self.version == 2:
            return list(self.metadata["behaviors"])
        return cy101_order(self.metadata["behaviors"])

    def modalities(self, behavior: str) -> list[str]:
        if self.version == 2:
            return list(self.metadata["behaviors"][behavior]["modalities"])
        mods = self.metadata["behaviors"][behavior].get("modalities", cy101_behavior_modalities(behavior))
        return [m for m in MODALITIES if m in mods]

    def modality_kind(self, modality: str) -> str:
        return self.specs[modality].kind if self.version == 2 else V1_KINDS[modality]

    def rate(self, modality: str) -> float | None:
        if self.version == 2:
            return self.specs[modality].rate
        if modality == "vision":
            return float(self.metadata.get("video_fps", VIDEO_FPS))
        return super().rate(modality)

    def channels(self, modality: str) -> int:
        return self.specs[modality].shape[1] if self.version == 2 else super().channels(modality)

    def recording_spec(self) -> dict | None:
        return recording_spec(self.metadata) if self.version == 2 else None

    def frozen_encoder(self, modality: str) -> str | None:
        return self.specs[modality].encoder if self.version == 2 else None

    def _array_problem(self, modality: str, shape: tuple[int, ...], dtype: np.dtype) -> str | None:
        """Why a trial's member cannot be its modality (from its header): a shape other than the
        declared one (``modalities.<m>.shape``), frames that are not uint8 (float frames in [0, 1]
        among them), no numbers; None when it can. Such a trial is defective and left out, named
        with its file (docs/dataset-format.md)."""
        if dtype.kind not in "biuf":
            return f"{modality} has dtype {dtype}, expected numbers"
        if self.modality_kind(modality) == "frames" and dtype != np.uint8:
            return (f"{modality} has dtype {dtype}; frames must be uint8 (0-255): scale float frames in [0, 1] by "
                    "255 and convert them")
        declared = self.specs[modality].shape if self.version == 2 else None
        if declared is None:
            return None
        if len(shape) != len(declared) or any(d is not None and d != s for d, s in zip(declared, shape, strict=True)):
            shown = [d for d in declared]
            return f"{modality} of shape {list(shape)}, declared {shown} (modalities.{modality}.shape)"
        return None

    def _index(self, behavior: str, issues: LayoutIssues) -> list[Trial]:
        entry = self.metadata["behaviors"][behavior]
        mods = self.modalities(behavior)
        out = []
        for obj in sorted(map(str, entry["objects"])):
            if not self.keep_object(obj, issues, obj):
                continue
            ks = self._trial_numbers(behavior, entry)
            windows = dict(zip(ks, (entry.get("windows") or {}).get(obj, []), strict=False))
            for k in sorted(ks):
                path = trial_file(self.root, behavior, obj, k)
                if not path.is_file() and self.version == 2 and (
                        k in windows or is_file_trial(self.root, self.specs, behavior, obj, k, mods)):
                    trial = self._index_files(behavior, obj, k, mods, windows.get(k), issues)
                    if trial is not None:
                        out.append(trial)
                    continue
                if not path.is_file():
                    issues.missing.append(f"{obj}_t{k} ({path.name} missing)")
                    continue
                try:
                    with zipfile.ZipFile(path) as zf:
                        infos = {i.filename[:-4]: i for i in zf.infolist() if i.filename.endswith(".npy")}
                        absent = [m for m in mods if m not in infos]
                        headers = {m: npy_member_header(zf, f"{m}.npy") for m in mods if m in infos}
                except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
                    issues.defective.append(f"{obj}_t{k} ({path.name} unreadable: {e})")
                    continue
                if absent:
                    issues.missing.append(f"{obj}_t{k} ({', '.join(absent)} missing in {path.name})")
                    continue
                shapes = {m: shp for m, (shp, _) in headers.items()}
                bad = [why for m, (shp, dt) in headers.items() if (why := self._array_problem(m, shp, dt))]
                if bad:
                    issues.defective.append(f"{obj}_t{k} ({path.name}: {'; '.join(bad)})")
                    continue
                # version 1 declares its camera and audio rates only loosely: bounded, not compared
                why = duration_problem(self._durations(shapes), compare=self.version == 2)
                if why:
                    issues.defective.append(f"{obj}_t{k} ({path.name}: {why})")
                    continue
                self._shapes[path] = shapes
                timed = self._durations(shapes)
                if self.version == 2 and len(timed) > 1:
                    self._rate_confirmed.update(timed)
                srcs = {m: Source(path, f"{path.resolve()}:{m}:{infos[m].CRC:08x}:{infos[m].file_size}", m)
                        for m in mods}
                out.append(Trial(behavior, obj, k, srcs))
        return out

    def notes(self, behavior: str) -> list[str]:
        """A behavior whose only timed modality's declared rate no trial confirms (no behavior
        records it with another timed modality whose duration agrees: a wrench declared at 25 Hz but
        recorded at 250 would give 10x longer inputs unnoticed): a warning naming the modality, its
        rate and the duration it gives."""
        if self.version != 2:
            return []
        trials = self.trials(behavior)
        timed = [m for m in self.modalities(behavior) if self._declared_rate(m) is not None]
        if len(timed) != 1 or not trials:
            return []
        m = timed[0]
        for b in self.behaviors():  # index the behaviors that could confirm it
            if b != behavior and m in self.modalities(b):
                self.trials(b)
        if m in self._rate_confirmed:
            return []
        seconds = float(np.mean([self.length(t, m) for t in trials])) / self._declared_rate(m)
        return [f"{behavior}: {m}'s declared rate ({self._declared_rate(m):g} Hz) is confirmed by no other modality "
                f"(no usable trial records {m} with another timed modality); at it, its trials last {seconds:.3g} s "
                f"on average (check modalities.{m}.rate)"]

    def _durations(self, shapes: dict[str, tuple[int, ...]]) -> dict[str, float]:
        """Seconds of each timed modality of a trial: its length over its declared rate (a version-1
        dataset's torques have none honoured: they are resampled by length)."""
        return {m: shp[0] / rate for m, shp in shapes.items() if shp and (rate := self._declared_rate(m)) is not None}

    def _declared_rate(self, modality: str) -> float | None:
        if self.version == 2:
            return self.specs[modality].rate if self.specs[modality].kind != "vector" else None
        return {"vision": float(self.metadata.get("video_fps", VIDEO_FPS)),
                "audio": float(self.metadata.get("audio_rate", 44100))}.get(modality)

    def _trial_numbers(self, behavior: str, entry: dict) -> list[int]:
        trials = entry.get("trials", list(range(1, 6)))
        bad = [t for t in trials if isinstance(t, bool) or not isinstance(t, int)] if isinstance(trials, list) else [
            trials]
        if bad:
            raise ValueError(f"{self.root / METADATA}: behaviors.{behavior}.trials must be a list of integers, got "
                             f"{bad[0]!r}")
        return trials

    def read(self, trial: Trial, modality: str) -> np.ndarray:
        src = trial.sources[modality]
        rec = self._files.get(src.identity)
        if rec is not None:
            try:
                return read_file(rec, self.specs[modality])
            except DecodeError as e:
                raise RecordingError(str(e), "corrupt") from e
        try:
            with zipfile.ZipFile(src.path) as zf:  # its header bounded again: the file may have changed since
                npy_member_shape(zf, f"{modality}.npy")
            with np.load(src.path, allow_pickle=False) as z:
                a = z[modality]
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as e:
            raise RecordingError(f"{src.path}: cannot read {modality} ({type(e).__name__}: {e})", "corrupt") from e
        why = self._array_problem(modality, a.shape, a.dtype)
        if why:  # the file changed since it was indexed
            raise RecordingError(f"{src.path}: {why}", "corrupt")
        return a

    def length(self, trial: Trial, modality: str) -> int:
        rec = self._files.get(trial.sources[modality].identity)
        if rec is not None:
            return rec.length
        shape = self._shapes[trial.sources[modality].path][modality]
        return int(shape[0]) if shape else 0

    def audio_rate(self, trial: Trial) -> int:
        if self.version == 2:
            m = next(m for m in trial.sources if self.specs[m].kind == "audio")
            return int(self.specs[m].rate)
        return int(self.metadata.get("audio_rate", 44100))

    def texts(self, behavior: str, obj: str) -> list[str] | None:
        return self.read_lines(behavior, self.root / behavior / obj / "text.txt")


def native_catalog(config) -> Catalog:
    """The catalog of a native dataset: its own (objects, categories, property types, behaviors,
    splits) for a version-2 dataset, validated before anything runs; CY101's for version 1 (CY101's
    behaviors and modalities)."""
    from mosaic.paths import resolve_data_dir

    root = resolve_data_dir(config.root)
    meta = read_native_metadata(root)
    return spec_catalog(root / METADATA, meta) if meta["version"] == 2 else load_catalog()


#: the category of a new object whose folder names none
UNKNOWN_CATEGORY = "unknown"


def recording_spec(meta: dict) -> dict:
    """What a folder of new objects' trials must share with a version-2 dataset to be read as it is:
    its modalities and each behavior's modalities and display phrase (no objects, no splits)."""
    return {"modalities": meta["modalities"],
            "behaviors": {b: {"modalities": list(e["modalities"]), "display": e.get("display", b)}
                          for b, e in meta["behaviors"].items()}}


def discover_metadata(root: Path, spec: dict) -> dict:
    """The version-2 metadata of a folder ``<behavior>/<object>/trial_<k>.npz`` of new objects (no
    ``mosaic_dataset.json``), read as the trained dataset's ``spec`` (:func:`recording_spec`)
    describes its modalities; objects of category :data:`UNKNOWN_CATEGORY`. A folder holding none of
    the spec's behaviors is an error naming them."""
    root = Path(root)
    behaviors, objects = {}, {}
    for b, e in spec["behaviors"].items():
        found = _trials_of(root, b)
        if found:
            behaviors[b] = {**e, "objects": sorted(found), "trials": sorted({k for ks in found.values() for k in ks})}
            objects.update({o: {"category": UNKNOWN_CATEGORY, "properties": {}} for o in found})
    if not behaviors:
        raise FileNotFoundError(f"{root}: no {METADATA} and no trials laid out as <behavior>/<object>/trial_<k>.npz "
                                f"(or trial_<k>/ folders of files) "
                                f"for the behaviors {', '.join(spec['behaviors'])}")
    meta = {"format": FORMAT, "version": 2, "name": root.name, "modalities": spec["modalities"],
            "behaviors": behaviors, "objects": objects}
    validate_spec(root / METADATA, meta)
    return meta


def _trials_of(root: Path, behavior: str) -> dict[str, list[int]]:
    """``{object: trial numbers}`` under ``root/behavior`` (folders that link out of ``root`` are
    not read)."""
    from mosaic.data.layouts.recordings import inside

    folder = root / behavior
    if not folder.is_dir() or not inside(folder, root):
        return {}
    out = {}
    for d in sorted(p for p in folder.iterdir() if p.is_dir() and inside(p, root)):
        ks = sorted({int(f.stem[6:]) for f in d.glob("trial_*") if f.stem[6:].isdigit()
                     and ((f.suffix == ".npz" and f.is_file()) or (f.is_dir() and not f.suffix))})
        if ks:
            out[d.name] = ks
    return out
