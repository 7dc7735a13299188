"""What the dataset adapters (``hdf5``, ``rosbag``) share: a mapping file in the native v2 spec's
vocabulary that says which recording is which trial, and a :class:`MappedDataset` reading by it.

The mapping (``mosaic_<format>.yaml``, ``.yml`` or ``.json`` in the data folder)::

    format: mosaic-hdf5                       # or mosaic-rosbag
    name: my-lab
    modalities:                               # as mosaic_dataset.json v2, plus where each is stored
      cam: {kind: frames, rate: 20, key: obs/agentview_image, encoder: efficientnet-lite0}
      joints: {kind: timeseries, rate: 20, key: obs/joint_pos, channels: [j1, j2, j3]}
    behaviors: {push: {display: pushing, modalities: [cam, joints]}}
    property_types: [Mass]
    objects: {mug_a: {category: mug, properties: {Mass: [heavy]}}}
    splits: {rule: kfold, k: 3}
    episodes:                                 # one trial each: (object, behavior, trial) + its source
      - {file: push.hdf5, demo: demo_0, object: mug_a, behavior: push, trial: 1}

The v2 part is checked by :func:`mosaic.data.layouts.spec.validate_spec` (the same errors, naming
the mapping file and the field) and the catalog built by ``spec_catalog``: a behavior's objects and
trials are those its episodes name. Each adapter names its own per-modality and per-episode source
fields. """

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.catalog import Catalog
from mosaic.data.layouts.recordings import (
    LayoutIssues,
    RecordingError,
    RecordingSet,
    Source,
    SpecDescribed,
    Trial,
    duration_problem,
    inside,
)
from mosaic.data.layouts.spec import (
    SpecError,
    modality_specs,
    safe_name,
    spec_catalog,
    validate_spec,
)

#: a rate measured from a stream's timestamps may differ from the declared one by this fraction
RATE_TOLERANCE = 0.1
#: the v2 spec's fields of a modality entry (the rest are the adapter's source fields)
SPEC_MODALITY_FIELDS = frozenset({"kind", "rate", "shape", "channels", "encoder", "unit"})
EPISODE_FIELDS = frozenset({"object", "behavior", "trial"})
#: the category of a new object (``Model.embed``) that its mapping names none for
UNKNOWN_CATEGORY = "unknown"


@dataclass(frozen=True)
class Episode:
    """One trial of a mapping: ``where`` names it in messages (``episodes[3] (file a.hdf5, demo
    demo_2)``); ``source`` holds the adapter's fields (file, demo; bag, start, end)."""

    index: int
    object: str
    behavior: str
    trial: int
    source: dict
    where: str


@dataclass
class Probe:
    """What a recording's header says: its length (frames, samples), why it cannot be used (None:
    it can), the rate its timestamps give (None: none stored) and messages lost in gaps."""

    length: int = 0
    problem: str | None = None
    measured_rate: float | None = None
    dropped: int = 0


def mapping_file(root: Path, fmt: str) -> Path:
    """``root/mosaic_<fmt>.yaml`` (``.yml``, ``.json``): the one there, else FileNotFoundError
    naming what was looked for."""
    found = [p for ext in (".yaml", ".yml", ".json") if (p := root / f"mosaic_{fmt}{ext}").is_file()]
    if not found:
        raise FileNotFoundError(f"not a {fmt} dataset: {root} has no mosaic_{fmt}.yaml (or .yml, .json) mapping its "
                                "recordings to trials (docs/dataset-format.md)")
    if len(found) > 1:
        raise SpecError(f"{root}: {' and '.join(p.name for p in found)} both map the dataset; keep one")
    if not inside(found[0], root):
        raise RecordingError(f"{found[0]} links outside the dataset root {root}; refused", "refused")
    return found[0]


def read_mapping(path: Path, fmt: str) -> dict:
    """The mapping document at ``path`` (YAML or JSON; bounded, duplicate keys refused), its
    ``format`` checked."""
    from mosaic.io import DocumentError, read_yaml

    if path.suffix == ".json":
        from mosaic.data.layouts.spec import load_spec_json

        doc = load_spec_json(path)
    else:
        try:
            doc = read_yaml(path)
        except DocumentError as e:
            raise SpecError(str(e)) from e
    if not isinstance(doc, dict):
        raise SpecError(f"{path}: must be a mapping (format, modalities, behaviors, objects, episodes)")
    if doc.get("format", f"mosaic-{fmt}") != f"mosaic-{fmt}":
        raise SpecError(f"{path}: format: must be 'mosaic-{fmt}', got {doc.get('format')!r:.40}")
    return doc


#: a mapping's top-level fields (an adapter may add its own: ``top_fields``)
TOP_FIELDS = frozenset({"format", "name", "modalities", "behaviors", "property_types", "objects", "synonyms",
                        "splits", "interactive", "episodes"})


def refuse_unknown(path: Path, where: str, entry: dict, known: frozenset[str]) -> None:
    """A SpecError naming ``entry``'s fields that are not ``known`` (and the known ones), at
    ``where`` in the mapping file ``path``."""
    unknown = sorted(map(str, set(entry) - known))
    if unknown:
        raise SpecError(f"{path}: {where}: unknown fields {', '.join(unknown)} (known: "
                        f"{', '.join(sorted(known))})")


def split_modalities(path: Path, doc: dict, source_fields: frozenset[str],
                     top_fields: frozenset[str] = frozenset()) -> tuple[dict, dict]:
    """``(v2 modality entries, {modality: its source fields})``; a field neither the spec's nor the
    adapter's (top level, modality) is an error naming it."""
    refuse_unknown(path, "(top level)", doc, TOP_FIELDS | top_fields)
    mods = doc.get("modalities")
    if not isinstance(mods, dict) or not mods:
        raise SpecError(f"{path}: modalities: must map modality names to {{kind, rate, channels, "
                        f"{', '.join(sorted(source_fields))}}}")
    spec, sources = {}, {}
    for m, e in mods.items():
        if not isinstance(e, dict):
            raise SpecError(f"{path}: modalities.{m}: must be a mapping")
        refuse_unknown(path, f"modalities.{m}", e, SPEC_MODALITY_FIELDS | source_fields)
        spec[m] = {k: v for k, v in e.items() if k in SPEC_MODALITY_FIELDS}
        sources[m] = {k: v for k, v in e.items() if k in source_fields}
    return spec, sources


def episodes_of(path: Path, entries, source_fields: frozenset[str], describe) -> list[Episode]:
    """The ``episodes`` list checked: each a mapping of (object, behavior, trial) and the adapter's
    fields; an (object, behavior, trial) twice is an error naming both entries. ``describe(entry)``
    names an entry's source in messages."""
    if not isinstance(entries, list) or not entries:
        raise SpecError(f"{path}: episodes: must be a non-empty list of {{object, behavior, trial, "
                        f"{', '.join(sorted(source_fields))}}}")
    out, seen = [], {}
    for i, e in enumerate(entries):
        where = f"episodes[{i}]"
        if not isinstance(e, dict):
            raise SpecError(f"{path}: {where}: must be a mapping, got {e!r:.60}")
        refuse_unknown(path, where, e, EPISODE_FIELDS | source_fields)
        where = f"{where} ({describe(e)})"
        missing = sorted(EPISODE_FIELDS - set(e))
        if missing:
            raise SpecError(f"{path}: {where}: needs {', '.join(missing)}")
        obj = safe_name(path, f"{where}.object", "object", e["object"])
        beh = safe_name(path, f"{where}.behavior", "behavior", e["behavior"])
        k = e["trial"]
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise SpecError(f"{path}: {where}.trial: must be a trial number (an integer >= 0), got {k!r:.40}")
        if (obj, beh, k) in seen:
            raise SpecError(f"{path}: {where}: {obj} {beh} trial {k} is also {seen[(obj, beh, k)]}")
        seen[(obj, beh, k)] = where
        out.append(Episode(i, obj, beh, k, {f: v for f, v in e.items() if f in source_fields}, where))
    return out


def build_meta(path: Path, doc: dict, spec_mods: dict, episodes: list[Episode]) -> dict:
    """The native v2 spec of a mapping: its catalog part, each behavior's objects and trials those
    its episodes name; checked by ``validate_spec`` (errors name the mapping file and field)."""
    behaviors = doc.get("behaviors")
    if not isinstance(behaviors, dict) or not behaviors:
        raise SpecError(f"{path}: behaviors: must map behavior names to {{display, modalities}}")
    unknown = sorted({e.behavior for e in episodes} - set(behaviors))
    if unknown:
        bad = next(e for e in episodes if e.behavior == unknown[0])
        raise SpecError(f"{path}: {bad.where}.behavior: {unknown[0]!r} is not in 'behaviors' ({', '.join(behaviors)})")
    objects = doc.get("objects")
    if isinstance(objects, dict):
        absent = next((e for e in episodes if e.object not in objects), None)
        if absent is not None:
            raise SpecError(f"{path}: {absent.where}.object: {absent.object!r} is not in 'objects'")
    meta = {k: v for k, v in doc.items() if k in ("name", "property_types", "objects", "synonyms", "splits",
                                                  "interactive")}
    meta.update({"format": "mosaic-native", "version": 2, "modalities": spec_mods, "behaviors": {}})
    meta.setdefault("name", path.parent.name)
    for b, e in behaviors.items():
        if not isinstance(e, dict):
            raise SpecError(f"{path}: behaviors.{b}: must be a mapping")
        eps = [x for x in episodes if x.behavior == b]
        if not eps:
            raise SpecError(f"{path}: behaviors.{b}: no episode is of this behavior")
        meta["behaviors"][b] = {**{k: v for k, v in e.items() if k not in ("objects", "trials")},
                                "objects": sorted({x.object for x in eps}), "trials": sorted({x.trial for x in eps})}
    validate_spec(path, meta)
    return meta


class MappedDataset(SpecDescribed, RecordingSet):
    """A dataset read through a mapping file; subclasses say where each modality of an episode is
    (``_probe``, ``_read``) and check the sources before anything runs (``_check_sources``)."""

    format = ""
    source_fields: frozenset[str] = frozenset()  # an episode's
    modality_fields: frozenset[str] = frozenset()  # a modality's
    top_fields: frozenset[str] = frozenset()  # the mapping's own, beside TOP_FIELDS

    def __init__(self, root: str | Path, catalog: Catalog | None = None, mapping: dict | None = None,
                 path: Path | None = None, splits: bool = True) -> None:
        """``mapping``/``path``: a mapping read elsewhere (new objects, :func:`new_objects`);
        ``splits``: whether the catalog needs its folds (new objects' does not)."""
        root = Path(root)
        if not root.is_dir():
            raise FileNotFoundError(f"{self.format} dataset not found: {root} is not a directory")
        self.path = path or mapping_file(root, self.format)
        doc = mapping if mapping is not None else read_mapping(self.path, self.format)
        spec_mods, self.sources = split_modalities(self.path, doc, self.modality_fields, self.top_fields)
        self.doc = doc
        self.episodes = episodes_of(self.path, self._episode_entries(self.path.parent, doc), self.source_fields,
                                    self._describe)
        self.meta = build_meta(self.path, doc, spec_mods, self.episodes)
        self.specs = modality_specs(self.path, self.meta)
        super().__init__(root, catalog if catalog is not None else spec_catalog(self.path, self.meta, splits=splits))
        self._lengths: dict[tuple[int, str], int] = {}
        self._measured: dict[str, list[float]] = {}
        self._dropped: dict[str, int] = {}
        defects = self._check_sources()
        if defects:
            shown = "\n  ".join(defects[:20]) + (f"\n  ... (+{len(defects) - 20})" if len(defects) > 20 else "")
            raise SpecError(f"{self.path}: {len(defects)} defect(s) in what the mapping names:\n  {shown}")

    # --- to implement
    @classmethod
    def _episode_entries(cls, root: Path, doc: dict) -> list:
        """The mapping's episode entries (an adapter may derive them, e.g. from marker messages)."""
        return doc.get("episodes")

    @staticmethod
    def _describe(entry: dict) -> str:
        """An episode entry's source as messages name it (``file a.hdf5, demo demo_2``)."""
        raise NotImplementedError

    def _check_sources(self) -> list[str]:
        """Every defect of the files the mapping names (file, episode, key of each), before any is
        read."""
        raise NotImplementedError

    def _probe(self, ep: Episode, modality: str) -> Probe:
        raise NotImplementedError

    def _read(self, ep: Episode, modality: str) -> np.ndarray:
        raise NotImplementedError

    def _source(self, ep: Episode, modality: str) -> Source:
        raise NotImplementedError

    # --- the spec
    @property
    def described(self) -> dict:
        return self.meta

    def audio_rate(self, trial: Trial) -> int:
        m = next(m for m in trial.sources if self.specs[m].kind == "audio")
        return int(self.specs[m].rate)

    def recording_spec(self) -> dict | None:
        """The modalities (with their source fields) and behaviors: what a folder of new objects'
        recordings of this format needs beside its episodes (:func:`new_objects`)."""
        return {"format": f"mosaic-{self.format}", "modalities": self.doc["modalities"],
                "behaviors": {b: {"modalities": list(e["modalities"]), "display": e.get("display", b)}
                              for b, e in self.meta["behaviors"].items()}}

    # --- trials
    def _index(self, behavior: str, issues: LayoutIssues) -> list[Trial]:
        out = []
        for ep in self.episodes:
            if ep.behavior != behavior or not self.keep_object(ep.object, issues, ep.where):
                continue
            probes = {m: self._probe(ep, m) for m in self.modalities(behavior)}
            bad = [f"{m}: {p.problem}" for m, p in probes.items() if p.problem]
            bad += [f"{m}: {why}" for m, p in probes.items() if (why := self._rate_problem(m, p))]
            durations = {m: p.length / self.rate(m) for m, p in probes.items()
                         if not p.problem and self.specs[m].kind != "vector"}
            why = None if bad else duration_problem(durations)
            if bad or why:
                issues.defective.append(f"{ep.object}_t{ep.trial} ({ep.where}: {'; '.join(bad) or why})")
                continue
            for m, p in probes.items():
                self._lengths[(ep.index, m)] = p.length
                if p.measured_rate is not None:
                    self._measured.setdefault(m, []).append(p.measured_rate)
                self._dropped[m] = self._dropped.get(m, 0) + p.dropped
            out.append(Trial(behavior, ep.object, ep.trial, {m: self._source(ep, m) for m in probes}))
        return out

    def _rate_problem(self, modality: str, p: Probe) -> str | None:
        declared = self.rate(modality)
        if p.problem or p.measured_rate is None or declared is None:
            return None
        if abs(p.measured_rate / declared - 1) > RATE_TOLERANCE:
            return (f"its timestamps give {p.measured_rate:.4g} Hz, declared {declared:g} "
                    f"(modalities.{modality}.rate)")
        return None

    def _episode(self, trial: Trial) -> Episode:
        return self.episodes[int(next(iter(trial.sources.values())).member.split("#")[0])]

    def read(self, trial: Trial, modality: str) -> np.ndarray:
        ep = self._episode(trial)
        try:
            return self._read(ep, modality)
        except RecordingError:
            raise
        except (OSError, ValueError, KeyError, TypeError) as e:  # the file changed since it was indexed
            raise RecordingError(f"{ep.where}: cannot read {modality} ({type(e).__name__}: {e})", "corrupt") from e

    def length(self, trial: Trial, modality: str) -> int:
        return self._lengths[(self._episode(trial).index, modality)]

    def streams(self, behavior: str) -> dict[str, dict]:
        """Per timed modality of the behavior's usable trials: the declared rate, the rate its
        timestamps give (median over trials; None: none stored), the messages lost in gaps and the
        mean duration (seconds at the declared rate)."""
        trials = self.trials(behavior)
        out = {}
        for m in self.modalities(behavior):
            if self.rate(m) is None or self.specs[m].kind == "vector":
                continue
            found = self._measured.get(m)
            lengths = [self.length(t, m) for t in trials]
            out[m] = {"declared_rate": self.rate(m), "found_rate": float(np.median(found)) if found else None,
                      "dropped": self._dropped.get(m, 0),
                      "mean_seconds": float(np.mean(lengths)) / self.rate(m) if lengths else None}
        return out

    def notes(self, behavior: str) -> list[str]:
        return [f"{behavior}: {m}: {s['dropped']} messages missing (gaps in its timestamps)"
                for m, s in self.streams(behavior).items() if s["dropped"]]


def measured_rate(stamps: np.ndarray) -> tuple[float | None, int]:
    """The rate of a stream's timestamps (seconds; median interval) and how many samples its gaps
    (intervals over 1.5 of the median) lost; ``(None, 0)`` for fewer than 3 stamps."""
    t = np.asarray(stamps, np.float64)
    if t.size < 3:
        return None, 0
    dt = np.diff(t)
    step = float(np.median(dt))
    if not np.isfinite(step) or step <= 0:
        return None, 0
    lost = int(np.sum(np.maximum(np.rint(dt[dt > 1.5 * step] / step) - 1, 0)))
    return 1.0 / step, lost


def new_objects(cls: type[MappedDataset], root: Path, spec: dict) -> MappedDataset:
    """A folder of new objects' recordings in ``cls``'s format: its mapping names the episodes (and,
    optionally, the objects: those it leaves out get the category :data:`UNKNOWN_CATEGORY`); the
    modalities and behaviors are the trained dataset's (``spec``, the bundle's recording spec)."""
    root = Path(root)
    path = mapping_file(root, cls.format)
    doc = read_mapping(path, cls.format)
    episodes = cls._episode_entries(root, doc)
    named = {e.get("object") for e in episodes if isinstance(e, dict)} if isinstance(episodes, list) else set()
    objects = dict(doc.get("objects") or {})
    objects.update({o: {"category": UNKNOWN_CATEGORY} for o in sorted(n for n in named if isinstance(n, str))
                    if o not in objects})
    used = {e.get("behavior") for e in episodes if isinstance(e, dict)} if isinstance(episodes, list) else set()
    mapping = {**{k: v for k, v in doc.items() if k not in ("splits",)}, "modalities": spec["modalities"],
               "behaviors": {b: e for b, e in spec["behaviors"].items() if b in used} or spec["behaviors"],
               "objects": objects}
    return cls(root, None, mapping=mapping, path=path, splits=False)


def mapped_catalog(cls: type[MappedDataset], config) -> Catalog:
    """The catalog a dataset config's mapping file gives (its v2 part checked; the recordings are
    not opened)."""
    from mosaic.paths import resolve_data_dir

    root = resolve_data_dir(config.root)
    path = mapping_file(root, cls.format)
    doc = read_mapping(path, cls.format)
    spec_mods, _ = split_modalities(path, doc, cls.modality_fields, cls.top_fields)
    episodes = episodes_of(path, cls._episode_entries(root, doc), cls.source_fields, cls._describe)
    return spec_catalog(path, build_meta(path, doc, spec_mods, episodes))
