"""The ``lerobot`` layout: a LeRobot dataset folder (formats v2.1 and v3.0) read as mosaic's
recordings, through the mapping file ``mosaic_lerobot.json`` (:mod:`mosaic.data.layouts.lerobot_meta`).

An episode is a trial (object, behavior, trial number from the mapping); a video key is a frames
modality, decoded frame by frame from the episode's MP4 (v3.0: its window of the shared file); a
state / effort / action column is a time series at the dataset's ``fps``. The ``lerobot`` package
is not needed (nor installed: its torch pin conflicts with mosaic's); the tests write their datasets
with pyarrow and PyAV following LeRobot's published format (``mosaic.data.synthetic.lerobot``). """

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mosaic.catalog import Catalog
from mosaic.data.decode import DecodeError
from mosaic.data.layouts.files import FileRecording, check_stats, identity, probe, stream_frames
from mosaic.data.layouts.files import read as read_file
from mosaic.data.layouts.lerobot_meta import (
    MAPPING,
    native_meta,
    read_episodes,
    read_info,
    read_mapping,
)
from mosaic.data.layouts.recordings import (
    LayoutIssues,
    RecordingError,
    RecordingSet,
    Source,
    SpecDescribed,
    Trial,
    duration_problem,
    refuse_outside,
    stat_identity,
)
from mosaic.data.layouts.spec import modality_specs, spec_catalog
from mosaic.extras import require


class LeRobotDataset(SpecDescribed, RecordingSet):
    """A LeRobot dataset with its mapping file."""

    format = "lerobot"

    def __init__(self, root: str | Path, catalog: Catalog | None = None, splits: bool = True) -> None:
        root = Path(root)
        refuse_outside(root / MAPPING, root)
        self.info = read_info(root)
        self.episodes = read_episodes(root, self.info)
        self.spec, self._episode_of = native_meta(root, read_mapping(root), self.info, self.episodes)
        self.specs = modality_specs(root / MAPPING, self.spec)
        super().__init__(root, catalog or spec_catalog(root / MAPPING, self.spec, splits=splits))
        self._videos: dict[str, FileRecording] = {}
        self._tables: dict[Path, dict] = {}
        self._rows: dict[str, np.ndarray] = {}

    @property
    def described(self) -> dict:
        return self.spec

    def _index(self, behavior: str, issues: LayoutIssues) -> list[Trial]:
        out = []
        for (b, obj, k), i in sorted(self._episode_of.items(), key=lambda x: (x[0][1], x[0][2])):
            if b != behavior or not self.keep_object(obj, issues, f"{obj}_t{k} (episode {i})"):
                continue
            srcs, bad, lengths = {}, [], {}
            for m in self.modalities(behavior):
                try:
                    srcs[m], lengths[m] = self._source(self.episodes[i], m)
                except (DecodeError, RecordingError) as e:
                    bad.append(str(e))
            why = "; ".join(bad) or duration_problem({m: n / self.rate(m) for m, n in lengths.items()})
            if why:
                issues.defective.append(f"{obj}_t{k} (episode {i}: {why})")
                continue
            out.append(Trial(behavior, obj, k, srcs))
        return out

    def _source(self, ep, modality: str) -> tuple[Source, int]:
        key = self.spec["keys"][modality]
        if self.specs[modality].kind == "frames":
            if key not in ep.videos:
                raise RecordingError(f"no video of {key} for episode {ep.index} in its metadata row")
            path, window = ep.videos[key]
            if not path.is_file():
                raise RecordingError(f"{path} (video {key}) is missing")
            rec = probe(path, self.specs[modality], window)
            src = Source(path, identity(rec), modality)
            self._videos[src.identity] = rec
            return src, rec.length
        rows = self._episode_rows(ep, key)
        src = Source(ep.data, f"{stat_identity(ep.data)}:episode={ep.index}:{key}", modality)
        self._rows[src.identity] = rows
        return src, len(rows)

    def _episode_rows(self, ep, key: str) -> np.ndarray:
        """The episode's rows of column ``key`` ``(rows, channels)`` float32 (its data file read
        once)."""
        pa = require("pyarrow", "data", "the lerobot layout")
        import pyarrow.parquet as pq

        if not ep.data.is_file():
            raise RecordingError(f"{ep.data} (the data of episode {ep.index}) is missing")
        if ep.data not in self._tables:
            try:
                table = pq.read_table(str(ep.data))
            except (pa.ArrowException, OSError) as e:
                raise RecordingError(f"{ep.data}: not a readable parquet file ({e})") from e
            self._tables = {ep.data: {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}}
        cols = self._tables[ep.data]
        if key not in cols:
            raise RecordingError(f"{ep.data}: no column {key!r} (episode {ep.index})")
        sel = cols["episode_index"] == ep.index if "episode_index" in cols else slice(None)
        try:
            values = np.asarray([np.atleast_1d(v) for v in cols[key][sel]], np.float32)
        except (ValueError, TypeError) as e:
            raise RecordingError(f"{ep.data}: column {key!r} is not numeric (episode {ep.index}: {e})") from e
        if values.ndim != 2 or len(values) < 2:
            raise RecordingError(f"{ep.data}: episode {ep.index} has {len(values)} rows of {key!r}")
        return values

    def read(self, trial: Trial, modality: str) -> np.ndarray:
        ident = trial.sources[modality].identity
        if ident in self._rows:
            return self._rows[ident]
        try:
            return read_file(self._videos[ident], self.specs[modality])
        except DecodeError as e:
            raise RecordingError(str(e), "corrupt") from e

    def length(self, trial: Trial, modality: str) -> int:
        ident = trial.sources[modality].identity
        return len(self._rows[ident]) if ident in self._rows else self._videos[ident].length

    def read_frames(self, trial: Trial, modality: str, n_frames: int, size: int | None = None,
                    antialias: bool = True) -> Iterator[np.ndarray]:
        try:
            yield from stream_frames(self._videos[trial.sources[modality].identity], self.specs[modality], n_frames,
                                     size, antialias)
        except DecodeError as e:
            raise RecordingError(str(e), "corrupt") from e

    def decode_params(self, trial: Trial, modality: str, size: int | None) -> dict:
        return {"stream": "pyav-bilinear-1", "size": size} if self.specs[modality].kind == "frames" else {}

    def recording_stats(self, trial: Trial, modality: str) -> dict | None:
        rec = self._videos.get(trial.sources[modality].identity)
        if rec is None:
            rows = self._rows[trial.sources[modality].identity]
            return {"file": str(trial.sources[modality].path), "declared_rate": self.rate(modality),
                    "found_rate": None, "seconds": len(rows) / self.rate(modality), "shape": list(rows.shape)}
        return check_stats(rec, self.specs[modality])


def lerobot_catalog(config) -> Catalog:
    """The catalog of a LeRobot dataset: from its mapping file (validated before anything runs)."""
    from mosaic.paths import resolve_data_dir

    root = resolve_data_dir(config.root)
    return LeRobotDataset(root).catalog


def is_lerobot(root: Path) -> bool:
    return (Path(root) / "meta" / "info.json").is_file()
