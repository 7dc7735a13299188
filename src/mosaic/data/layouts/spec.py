"""``mosaic_dataset.json`` version 2: a dataset that describes itself (behaviors, modalities,
objects, splits).

::

    {"format": "mosaic-native", "version": 2, "name": "my-robot",
     "modalities": {"camera": {"kind": "frames", "rate": 30, "shape": [null, 24, 32, 3],
                               "encoder": "efficientnet-lite0"},
                    "wrench": {"kind": "timeseries", "rate": 100, "channels": ["fx", "fy", "fz",
                    "tx", "ty", "tz"],
                               "encoder": "resnet18"},
                    "mic": {"kind": "audio", "rate": 16000}, "feat": {"kind": "vector", "shape":
                    [12]}},
     "behaviors": {"squeeze": {"display": "squeezing", "modalities": ["camera", "wrench"],
                               "objects": ["sponge_1", ...], "trials": [1, 2, 3]}},
     "property_types": ["Color", "Friction"],
     "objects": {"sponge_1": {"category": "sponge", "properties": {"Friction": ["grippy"]}}},
     "synonyms": {"Friction": {"grippy": ["sticky"]}},                       (optional)
     "splits": {"rule": "kfold", "k": 3} | {"rule": "leave-one-object-out"} | {"file":
     "splits.yaml"}}

Every error names the file and the field; :func:`validate_spec` runs before anything is trained or
written. """

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from mosaic.catalog import Catalog, kfold_splits, leave_one_out_splits, read_splits_file
from mosaic.catalog.objects import ObjectInfo
from mosaic.names import UnsafeNameError, check_name

#: modality kinds: camera frames, an audio waveform, a multichannel time series, a feature vector
KINDS = ("frames", "audio", "timeseries", "vector")
#: the frozen encoders' modality for the kinds that go through one
FROZEN_KIND = {"frames": "vision", "audio": "audio"}
#: v1 modality names -> their kinds
V1_KINDS = {"vision": "frames", "audio": "audio", "haptic": "timeseries"}
SPLIT_RULES = ("kfold", "leave-one-object-out")
#: the fields of a v2 spec's behavior and object entries (any other is refused)
BEHAVIOR_FIELDS = frozenset({"display", "modalities", "objects", "trials", "windows"})
#: the placeholders a modality's ``file`` pattern may hold
FILE_FIELDS = ("behavior", "object", "trial", "modality")
OBJECT_FIELDS = frozenset({"category", "properties", "descriptions"})


class SpecError(ValueError):
    """The dataset spec is invalid; the message names the file and the field."""


@dataclass(frozen=True)
class ModalitySpec:
    name: str
    kind: str
    rate: float | None  # fps / Hz (None: a feature vector)
    shape: tuple[int | None, ...] | None  # per trial, None entries any length
    channels: tuple[str, ...] | None  # time series: names of the channels
    encoder: str | None  # frozen encoder (frames, audio) or trainable encoder (timeseries, vector); None: default
    file: str | None = None  # file trials: where the recording lives (a pattern, relative to the root)


def _no_duplicates(path: Path):
    def hook(pairs):
        seen = set()
        for k, _ in pairs:
            if k in seen:
                raise SpecError(f"{path}: duplicate name {k!r}")
            seen.add(k)
        return dict(pairs)
    return hook


def load_spec_json(path: Path) -> dict:
    from mosaic.io import InvalidJSONError, read_json

    try:  # bounded: too large or too deeply nested is refused
        return read_json(path, object_pairs_hook=_no_duplicates(path))
    except InvalidJSONError as e:
        raise SpecError(f"{path}: not valid JSON ({e.reason})") from e


def _err(path: Path, where: str, msg: str) -> SpecError:
    return SpecError(f"{path}: {where}: {msg}")


def safe_name(path: Path, where: str, kind: str, name) -> str:
    """``name`` when it is safe to become a file name (:func:`mosaic.names.check_name`), else a spec
    error naming the file, the field, the kind and the name."""
    try:
        return check_name(kind, name, f"{path}: {where}")
    except UnsafeNameError as e:
        raise SpecError(str(e)) from None


def _names(path: Path, where: str, v, allow_empty: bool = False) -> list[str]:
    if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v) or (not v and not allow_empty):
        raise _err(path, where, f"must be a non-empty list of names, got {v!r:.60}")
    dup = sorted({x for x in v if v.count(x) > 1})
    if dup:
        raise _err(path, where, f"duplicate names {', '.join(dup)}")
    return list(v)


def modality_specs(path: Path, meta: dict) -> dict[str, ModalitySpec]:
    from mosaic.data.layouts.recordings import MAX_RATE
    from mosaic.registry import FROZEN_ENCODERS, MODALITY_ENCODERS

    mods = meta.get("modalities")
    if not isinstance(mods, dict) or not mods:
        raise _err(path, "modalities", "must map modality names to {kind, rate, shape, channels, encoder}")
    out = {}
    for m, e in mods.items():
        where = f"modalities.{m}"
        if not isinstance(e, dict):
            raise _err(path, where, "must be a mapping")
        unknown = sorted(set(e) - {"kind", "rate", "shape", "channels", "encoder", "unit", "file"})
        if unknown:
            raise _err(path, where, f"unknown fields {', '.join(unknown)}")
        kind = e.get("kind")
        if kind not in KINDS:
            raise _err(path, f"{where}.kind", f"must be one of {', '.join(KINDS)}, got {kind!r:.40}")
        rate = e.get("rate")
        if kind != "vector" or rate is not None:
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) \
                    or not 0 < rate <= MAX_RATE:
                raise _err(path, f"{where}.rate", f"must be a positive number (fps / Hz) <= {MAX_RATE:g}, got "
                           f"{rate!r:.40}")
        shape = e.get("shape")
        if shape is not None:
            if not isinstance(shape, list) or not all(s is None or (isinstance(s, int) and not isinstance(s, bool)
                                                                    and s > 0) for s in shape):
                raise _err(path, f"{where}.shape", f"must be a list of positive sizes or null, got {shape!r:.60}")
            shape = tuple(shape)
        channels = e.get("channels")
        if channels is not None:
            channels = tuple(_names(path, f"{where}.channels", channels))
        if kind == "timeseries":
            n = len(channels) if channels else (shape[1] if shape and len(shape) == 2 else None)
            if not n:
                raise _err(path, where, "a time series needs its channels (names) or a shape [null, channels]")
            if shape and (len(shape) != 2 or shape[1] not in (None, n)):
                raise _err(path, f"{where}.shape", f"a time series is [samples, {n} channels], got {list(shape)}")
            shape = (None, n)
        if kind == "vector" and (not shape or len(shape) != 1 or shape[0] is None):
            raise _err(path, f"{where}.shape", "a feature vector needs its shape [dim]")
        if kind == "frames" and shape and (len(shape) != 4 or shape[3] not in (None, 3)):
            raise _err(path, f"{where}.shape", f"frames are [frames, H, W, 3], got {list(shape)}")
        enc = e.get("encoder")
        if enc is not None:
            registry = FROZEN_ENCODERS if kind in FROZEN_KIND else MODALITY_ENCODERS
            if enc not in registry:
                raise _err(path, f"{where}.encoder", f"unknown {'frozen' if kind in FROZEN_KIND else 'trainable'} "
                           f"encoder {enc!r:.40}; known: {', '.join(registry.names())}")
        out[m] = ModalitySpec(m, kind, None if rate is None else float(rate), shape, channels, enc,
                              _file_pattern(path, f"{where}.file", e.get("file")))
    return out


def validate_spec(path: Path, meta: dict) -> dict[str, ModalitySpec]:
    """Check a version-2 spec (everything but the trial files); its modalities."""
    allowed = {"format", "version", "name", "modalities", "behaviors", "property_types", "objects", "synonyms",
               "splits", "interactive"}
    unknown = sorted(set(meta) - allowed)
    if unknown:
        raise _err(path, "(top level)", f"unknown fields {', '.join(unknown)}")
    mods = modality_specs(path, meta)
    objects = meta.get("objects")
    if not isinstance(objects, dict) or not objects:
        raise _err(path, "objects", "must map object names to {category, properties}")
    types = meta.get("property_types")
    if types is not None:
        types = _names(path, "property_types", types)
    for o, e in objects.items():
        where = f"objects.{o}"
        if isinstance(e, dict):
            unknown = sorted(set(e) - OBJECT_FIELDS)
            if unknown:
                raise _err(path, where, f"unknown fields {', '.join(unknown)} "
                           f"(known: {', '.join(sorted(OBJECT_FIELDS))})")
        if not isinstance(e, dict) or not isinstance(e.get("category"), str) or not e["category"]:
            raise _err(path, f"{where}.category", "every object needs a category (a non-empty name)")
        props = e.get("properties", {})
        if not isinstance(props, dict):
            raise _err(path, f"{where}.properties", "must map property types to lists of values")
        for t, vals in props.items():
            if types is not None and t not in types:
                raise _err(path, f"{where}.properties.{t}", f"not a declared property type ({', '.join(types)})")
            _names(path, f"{where}.properties.{t}", vals, allow_empty=True)
        desc = e.get("descriptions")
        if desc is not None:
            _names(path, f"{where}.descriptions", desc)
    behaviors = meta.get("behaviors")
    if not isinstance(behaviors, dict) or not behaviors:
        raise _err(path, "behaviors", "must map behavior names to {display, modalities, objects, trials}")
    for b, e in behaviors.items():
        where = f"behaviors.{b}"
        if not isinstance(e, dict):
            raise _err(path, where, "must be a mapping")
        unknown = sorted(set(e) - BEHAVIOR_FIELDS)
        if unknown:
            raise _err(path, where, f"unknown fields {', '.join(unknown)} "
                       f"(known: {', '.join(sorted(BEHAVIOR_FIELDS))})")
        if "objects" not in e or not e["objects"]:
            raise _err(path, f"{where}.objects", "a behavior needs its objects (a non-empty list)")
        for o in _names(path, f"{where}.objects", e["objects"]):
            if o not in objects:
                raise _err(path, f"{where}.objects", f"object {o!r} is not in 'objects'")
        for m in _names(path, f"{where}.modalities", e.get("modalities")):
            if m not in mods:
                raise _err(path, f"{where}.modalities", f"modality {m!r} is not in 'modalities'")
        trials = e.get("trials", [1, 2, 3, 4, 5])
        if (not isinstance(trials, list) or not trials
                or not all(isinstance(t, int) and not isinstance(t, bool) for t in trials)
                or len(set(trials)) != len(trials)):
            raise _err(path, f"{where}.trials", f"must be a list of distinct trial numbers, got {trials!r:.60}")
        _check_windows(path, f"{where}.windows", e.get("windows"), e["objects"], trials)
        display = e.get("display", b)
        if not isinstance(display, str) or not display:
            raise _err(path, f"{where}.display", "must be a phrase (a non-empty string)")
    folded: dict[str, str] = {}
    for b in behaviors:
        if isinstance(b, str) and b.casefold() in folded:
            raise _err(path, "behaviors", f"names {folded[b.casefold()]!r} and {b!r} differ only by case (their rows "
                       "would print as one)")
        folded[str(b).casefold()] = b
    inter = meta.get("interactive")
    if inter is not None:
        if not isinstance(inter, list) or not all(isinstance(x, str) for x in inter):
            raise _err(path, "interactive", f"must be a list of behavior names, got {inter!r:.60}")
        for x in inter:
            if x not in behaviors:
                raise _err(path, "interactive", f"behavior {x!r:.40} is not in 'behaviors' "
                           f"({', '.join(behaviors)})")
    splits = meta.get("splits", {"rule": "kfold"})
    if not isinstance(splits, dict) or not (("rule" in splits) ^ ("file" in splits)):
        raise _err(path, "splits", "must be {rule: kfold, k: K}, {rule: leave-one-object-out} or {file: PATH}")
    if "rule" in splits and splits["rule"] not in SPLIT_RULES:
        raise _err(path, "splits.rule", f"must be one of {', '.join(SPLIT_RULES)}, got {splits['rule']!r:.40}")
    k = splits.get("k")
    if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 2):
        raise _err(path, "splits.k", f"must be an integer >= 2, got {k!r:.40}")
    if "file" in splits:
        _splits_path(path, splits["file"])
    _check_synonyms(path, meta.get("synonyms"))
    _safe_names(path, meta)
    return mods


def _file_pattern(path: Path, where: str, pattern) -> str | None:
    """A modality's ``file`` pattern: a relative path inside the root, with placeholders among
    :data:`FILE_FIELDS` only."""
    import string

    if pattern is None:
        return None
    if not isinstance(pattern, str) or not pattern or Path(pattern).is_absolute() or ".." in Path(pattern).parts:
        raise _err(path, where, f"must be a relative path inside the dataset root, got {pattern!r:.80}")
    try:
        fields = {f for _, f, _, _ in string.Formatter().parse(pattern) if f is not None}
    except ValueError as e:
        raise _err(path, where, f"not a pattern ({e}): {pattern!r:.80}") from None
    unknown = sorted(fields - set(FILE_FIELDS))
    if unknown:
        raise _err(path, where, f"unknown placeholders {', '.join(unknown)} (known: {', '.join(FILE_FIELDS)})")
    return pattern


def _check_windows(path: Path, where: str, windows, objects: list, trials: list) -> None:
    """A behavior's ``windows``: ``{object: [[t0, t1], ...]}``, one window (seconds, ``0 <= t0 <
    t1``) per trial of its ``trials``."""
    if windows is None:
        return
    if not isinstance(windows, dict):
        raise _err(path, where, "must map objects to one [t0, t1] window (seconds) per trial")
    for o, ws in windows.items():
        if o not in objects:
            raise _err(path, f"{where}.{o}", "not one of the behavior's objects")
        if not isinstance(ws, list) or len(ws) != len(trials):
            raise _err(path, f"{where}.{o}", f"must hold one [t0, t1] window per trial ({len(trials)}), got "
                       f"{ws!r:.60}")
        for w in ws:
            ok = isinstance(w, list) and len(w) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in w)
            if not ok or not 0 <= w[0] < w[1]:
                raise _err(path, f"{where}.{o}", f"a window is [t0, t1] seconds with 0 <= t0 < t1, got {w!r:.40}")


def _splits_path(path: Path, file) -> Path:
    """A ``splits.file``: a path (relative to the spec's folder) that resolves inside the dataset
    root."""
    from mosaic.data.layouts.recordings import inside

    if not isinstance(file, str) or not file:
        raise _err(path, "splits.file", f"must be a path inside the dataset root, got {file!r:.60}")
    root = Path(path).parent
    f = Path(file) if Path(file).is_absolute() else root / file
    if not inside(f, root):
        raise _err(path, "splits.file", f"{file!r:.100} is outside the dataset root {root} (refused)")
    return f


def _check_synonyms(path: Path, syns) -> None:
    """``synonyms``: ``{property type: {value: [other words]}}`` (a string where a list belongs
    would be read as its characters)."""
    if syns is None:
        return
    if not isinstance(syns, dict):
        raise _err(path, "synonyms", f"must map property types to {{value: [synonyms]}}, got {syns!r:.60}")
    for t, per_value in syns.items():
        if not isinstance(per_value, dict):
            raise _err(path, f"synonyms.{t}", f"must map property values to lists of synonyms, got "
                       f"{per_value!r:.60}")
        for v, words in per_value.items():
            _names(path, f"synonyms.{t}.{v}", words)


def _safe_names(path: Path, meta: dict) -> None:
    """Every modality, object, category and behavior name of a checked v2 spec is a safe file name
    (the objects and modalities a behavior lists are among these)."""
    for m in meta["modalities"]:
        safe_name(path, "modalities", "modality", m)
    for o, e in meta["objects"].items():
        safe_name(path, "objects", "object", o)
        safe_name(path, f"objects.{o}.category", "category", e["category"])
    for b in meta["behaviors"]:
        safe_name(path, "behaviors", "behavior", b)


def spec_catalog(path: Path, meta: dict, splits: bool = True) -> Catalog:
    """The dataset's catalog (objects, categories, property types, synonyms, descriptions, behaviors
    and, with ``splits``, its folds; new objects to embed need none)."""
    objects = meta["objects"]
    types = tuple(meta.get("property_types") or sorted({t for e in objects.values() for t in e.get("properties", {})}))
    infos = {o: ObjectInfo(o, e["category"], {t: tuple(v) for t, v in e.get("properties", {}).items() if v})
             for o, e in sorted(objects.items())}
    syns = {t: {v: tuple(s) for v, s in d.items()} for t, d in (meta.get("synonyms") or {}).items()}
    descs = {o: tuple(e["descriptions"]) for o, e in objects.items() if e.get("descriptions")}
    descs.update({o: d for o, d in _text_files(Path(path).parent, meta).items() if o not in descs})
    behaviors = {b: e.get("display", b) for b, e in meta["behaviors"].items()}
    inter = meta.get("interactive", [b for b in behaviors if b != "look"])  # the format's documented default
    cat = Catalog(objects=infos, synonyms=syns, property_types=types, behaviors=behaviors, descriptions=descs,
                  interactive=tuple(inter), name=str(meta.get("name", "dataset")))
    if not splits:
        return cat
    splits = meta.get("splits", {"rule": "kfold"})
    try:
        if "file" in splits:
            s = read_splits_file(_splits_path(path, splits["file"]), cat)
        elif splits["rule"] == "kfold":
            s = kfold_splits(cat, splits.get("k"))
        else:
            s = leave_one_out_splits(cat)
    except ValueError as e:
        raise _err(path, "splits", str(e)) from e
    import dataclasses

    return dataclasses.replace(cat, splits=s)


def _text_files(root: Path, meta: dict) -> dict[str, tuple[str, ...]]:
    """Per object, the lines of its ``<behavior>/<object>/text.txt`` files (links out of the root
    ignored)."""
    from mosaic.data.layouts.recordings import inside

    out: dict[str, list[str]] = {}
    for b, e in meta["behaviors"].items():
        for o in e["objects"]:
            f = root / b / o / "text.txt"
            if f.is_file() and inside(f, root):
                lines = [ln.strip() for ln in f.read_text(encoding="utf-8").splitlines() if ln.strip()]
                out.setdefault(o, [])
                out[o] += [ln for ln in lines if ln not in out[o]]
    return {o: tuple(v) for o, v in out.items() if v}
