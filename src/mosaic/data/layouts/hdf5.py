"""The ``hdf5`` adapter: robomimic- and ALOHA-style HDF5 files read in place (h5py, lazily: one
dataset of one episode at a time, never a whole file), mapped to trials by ``mosaic_hdf5.yaml``.

::

    format: mosaic-hdf5
    modalities:
      cam: {kind: frames, rate: 50, key: observations/images/top}   # ALOHA: from the file's root
      qpos: {kind: timeseries, rate: 50, key: observations/qpos, channels: [j1, ..., j14],
             timestamps: observations/time}                         # optional: seconds, checked
    behaviors: {...}; objects: {...}; property_types: [...]; splits: {...}
    episodes:
      - {file: episode_0.hdf5, object: mug_a, behavior: pick, trial: 1}          # ALOHA: a file each
      - {file: demos.hdf5, demo: demo_3, object: mug_b, behavior: pick, trial: 1}  # robomimic:
                                                            # keys under data/demo_3 (obs/agentview_image)

Every file, demo and key the mapping names is checked when the dataset is opened; the defects are
named together (file, episode, key). A file's demos that no episode maps are reported as excluded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.data.layouts.mapping import Episode, MappedDataset, Probe, measured_rate
from mosaic.data.layouts.recordings import (
    LayoutIssues,
    RecordingError,
    Source,
    Trial,
    inside,
    stat_identity,
)
from mosaic.extras import require

FORMAT = "hdf5"


def _group(ep: Episode) -> str:
    demo = ep.source.get("demo")
    if demo is None:
        return ""
    return demo if "/" in demo else f"data/{demo}"


class Hdf5Dataset(MappedDataset):
    """HDF5 episodes (robomimic ``data/demo_<k>/...``, ALOHA one file per episode) by a mapping."""

    format = FORMAT
    source_fields = frozenset({"file", "demo"})
    modality_fields = frozenset({"key", "timestamps"})

    @staticmethod
    def _describe(entry: dict) -> str:
        demo = entry.get("demo")
        return f"file {entry.get('file')!s:.80}" + (f", demo {demo!s:.40}" if demo is not None else "")

    def _file(self, ep: Episode) -> Path:
        return self.root / ep.source["file"]

    def _key(self, ep: Episode, modality: str, field: str = "key") -> str:
        group, key = _group(ep), self.sources[modality][field]
        return f"{group}/{key}" if group else key

    def _check_sources(self) -> list[str]:
        h5py = require("h5py", "data", "the hdf5 layout")

        defects: list[str] = []
        for m, src in self.sources.items():
            for f in ("key", "timestamps"):
                if f in src and (not isinstance(src[f], str) or not src[f].strip("/")):
                    defects.append(f"modalities.{m}.{f}: must be a dataset path inside an episode, got {src[f]!r:.60}")
            if "key" not in src:
                defects.append(f"modalities.{m}: needs its key (the dataset path inside an episode)")
        if defects:
            return defects
        self._unmapped: dict[str, list[str]] = {}
        for ep in self.episodes:
            file, demo = ep.source.get("file"), ep.source.get("demo")
            if not isinstance(file, str) or not file or (demo is not None and (not isinstance(demo, str) or not demo)):
                defects.append(f"{ep.where}: file must be a path inside the dataset folder and demo a group name")
                continue
            path = self._file(ep)
            if not path.is_file():
                defects.append(f"{ep.where}: {path} does not exist")
                continue
            if not inside(path, self.root):
                defects.append(f"{ep.where}: {path} links outside the dataset root {self.root} (refused)")
                continue
            try:
                with h5py.File(path, "r") as h:
                    defects += self._check_episode(h, ep)
            except OSError as e:
                defects.append(f"{ep.where}: {path} is not a readable HDF5 file ({e})")
        if not defects:
            self._find_unmapped()
        return defects

    def _check_episode(self, h, ep: Episode) -> list[str]:
        h5py = require("h5py", "data", "the hdf5 layout")

        group = _group(ep)
        if group and group not in h:
            have = sorted(h["data"].keys()) if "data" in h and isinstance(h["data"], h5py.Group) else []
            return [f"{ep.where}: {ep.source['file']} has no {group} (demos there: {', '.join(have[:10]) or 'none'})"]
        out = []
        for m in self.modalities(ep.behavior):
            for f in ("key", "timestamps"):
                if f not in self.sources[m]:
                    continue
                key = self._key(ep, m, f)
                if key not in h:
                    out.append(f"{ep.where}: {m}: key {key} does not exist in {ep.source['file']}")
                elif not isinstance(h[key], h5py.Dataset):
                    out.append(f"{ep.where}: {m}: {key} in {ep.source['file']} is a group, not a dataset")
        return out

    def _find_unmapped(self) -> None:
        """Per behavior, the demos of its files that no episode maps (reported as excluded)."""
        h5py = require("h5py", "data", "the hdf5 layout")

        mapped = {(ep.source["file"], _group(ep)) for ep in self.episodes}
        for ep in self.episodes:
            if ep.source.get("demo") is None or ep.source["file"] in self._unmapped:
                continue
            with h5py.File(self._file(ep), "r") as h:
                demos = sorted(h["data"].keys()) if isinstance(h.get("data"), h5py.Group) else []
            self._unmapped[ep.source["file"]] = [f"{d} of {ep.source['file']} (not in the mapping)" for d in demos
                                                 if (ep.source["file"], f"data/{d}") not in mapped]

    def _index(self, behavior: str, issues: LayoutIssues) -> list[Trial]:
        files = {ep.source["file"] for ep in self.episodes if ep.behavior == behavior}
        issues.excluded += [x for f in sorted(files) for x in self._unmapped.get(f, [])]
        return super()._index(behavior, issues)

    def _probe(self, ep: Episode, modality: str) -> Probe:
        h5py = require("h5py", "data", "the hdf5 layout")

        with h5py.File(self._file(ep), "r") as h:
            ds = h[self._key(ep, modality)]
            why = self._shape_problem(modality, ds.shape, ds.dtype)
            p = Probe(int(ds.shape[0]) if ds.shape else 0, f"{self._key(ep, modality)}: {why}" if why else None)
            if p.problem is None and "timestamps" in self.sources[modality]:
                key = self._key(ep, modality, "timestamps")
                stamps = np.asarray(h[key][()], np.float64).reshape(-1)
                if stamps.size != p.length:
                    p.problem = f"{key} holds {stamps.size} timestamps for {p.length} samples"
                else:
                    p.measured_rate, p.dropped = measured_rate(stamps)
        return p

    def _shape_problem(self, modality: str, shape: tuple, dtype: np.dtype) -> str | None:
        spec = self.specs[modality]
        if dtype.kind not in "biuf":
            return f"dtype {dtype}, expected numbers"
        if spec.kind == "frames" and (len(shape) != 4 or shape[3] != 3 or dtype != np.uint8):
            return f"frames must be (T, H, W, 3) uint8, got {tuple(shape)} {dtype}"
        if spec.kind == "timeseries":
            n = spec.shape[1]
            if not (len(shape) == 2 and shape[1] == n) and not (len(shape) == 1 and n == 1):
                return f"shape {tuple(shape)}, declared (samples, {n} channels) (modalities.{modality}.channels)"
        if spec.kind == "audio" and len(shape) not in (1, 2):
            return f"audio must be (samples,) or (samples, channels), got {tuple(shape)}"
        if spec.kind == "vector" and tuple(shape) != tuple(spec.shape):
            return f"shape {tuple(shape)}, declared {list(spec.shape)} (modalities.{modality}.shape)"
        if spec.shape and spec.kind == "frames" and any(d is not None and d != s for d, s in zip(spec.shape, shape,
                                                                                                 strict=False)):
            return f"shape {tuple(shape)}, declared {list(spec.shape)} (modalities.{modality}.shape)"
        if spec.kind != "vector" and (not shape or shape[0] == 0):
            return "no samples"
        return None

    def _read(self, ep: Episode, modality: str) -> np.ndarray:
        h5py = require("h5py", "data", "the hdf5 layout")

        with h5py.File(self._file(ep), "r") as h:
            ds = h[self._key(ep, modality)]
            why = self._shape_problem(modality, ds.shape, ds.dtype)
            if why:
                raise RecordingError(f"{ep.where}: {self._key(ep, modality)}: {why}", "corrupt")
            a = ds[()]  # this episode's dataset only
        if self.specs[modality].kind == "timeseries" and a.ndim == 1:
            a = a[:, None]
        return a

    def _source(self, ep: Episode, modality: str) -> Source:
        path = self._file(ep)
        return Source(path, f"{stat_identity(path)}:{self._key(ep, modality)}", f"{ep.index}#{modality}")
