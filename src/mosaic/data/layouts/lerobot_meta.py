"""A LeRobot dataset's own metadata (formats v2.1 and v3.0) and mosaic's mapping file beside it.

LeRobot's published layout (github huggingface/lerobot, ``lerobot/datasets``: ``utils.py``'s path
templates, ``lerobot_dataset.py``, the v2.1 -> v3.0 conversion): ``meta/info.json``
(``codebase_version``, ``fps``, ``features`` with each key's ``dtype`` -- ``video`` for cameras --,
``shape`` and ``names``, ``data_path`` / ``video_path`` templates, ``chunks_size``); v2.1 lists its
episodes in ``meta/episodes.jsonl`` (one parquet and one MP4 per camera per episode), v3.0 in
``meta/episodes/chunk-*/file-*.parquet`` (episodes packed into shared files; a camera's part of its
file is ``videos/<key>/from_timestamp`` to ``to_timestamp``, the rows are those whose
``episode_index`` is the episode's).

The mapping file ``mosaic_lerobot.json`` (dataset root) names what mosaic needs::

    {"format": "mosaic-lerobot", "version": 1, "name": "my-arm",
     "modalities": {"wrist": {"key": "observation.images.wrist", "encoder": "efficientnet-lite0"},
                    "effort": {"key": "observation.effort"}},
     "behaviors": {"squeeze": {"display": "squeezing", "modalities": ["wrist", "effort"]}},
     "episodes": {"0": {"object": "sponge_1", "behavior": "squeeze", "trial": 1}, ...},
         or "episode_columns": {"object": "object", "behavior": "behavior", "trial": "trial"},
     "skip": [17],                                                           (optional)
     "objects": {...}, "property_types": [...], "synonyms": {...}, "splits": {...}, "interactive": [...]}

Objects, property types, synonyms, splits and interactive are those of ``mosaic_dataset.json``
version 2; a modality's kind, rate and channels come from ``info.json``. Every defect of the
mapping is found before anything runs and named with the file, the episode and the key. """

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from mosaic.data.layouts.spec import SpecError, load_spec_json, validate_spec

MAPPING = "mosaic_lerobot.json"
FORMAT = "mosaic-lerobot"
INFO = Path("meta") / "info.json"
MAPPING_FIELDS = frozenset({"format", "version", "name", "modalities", "behaviors", "episodes", "episode_columns",
                            "skip", "objects", "property_types", "synonyms", "splits", "interactive"})
#: the most defects one error lists
SHOWN = 20


@dataclass
class Episode:
    """One LeRobot episode: its index, its metadata row, and where its data and videos live (a
    camera's ``(path, window)``: the window in seconds, None for the whole file)."""

    index: int
    row: dict
    data: Path
    videos: dict[str, tuple[Path, tuple[float, float] | None]] = field(default_factory=dict)


def read_info(root: Path) -> dict:
    path = root / INFO
    if not path.is_file():
        raise FileNotFoundError(f"not a LeRobot dataset: {path} is missing")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise SpecError(f"{path}: not valid JSON ({e})") from e
    for k in ("fps", "features", "data_path"):
        if k not in info:
            raise SpecError(f"{path}: no {k!r} (a LeRobot info.json has codebase_version, fps, features, data_path)")
    return info


def version_of(info: dict) -> str:
    v = str(info.get("codebase_version", "v2.1"))
    return "v3.0" if v.startswith("v3") else "v2.1"


def _v21_rows(root: Path) -> list[dict]:
    path = root / "meta" / "episodes.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing (a LeRobot v2.1 dataset lists its episodes there)")
    rows = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except ValueError as e:
                raise SpecError(f"{path}: line {n} is not JSON ({e})") from e
    return rows


def _v30_rows(root: Path) -> list[dict]:
    import pyarrow.parquet as pq

    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root / 'meta' / 'episodes'}: no chunk-*/file-*.parquet (a LeRobot v3.0 dataset "
                                "lists its episodes there)")
    rows = []
    for f in files:
        rows += pq.read_table(str(f)).to_pylist()
    return rows


def episodes_file(root: Path, info: dict) -> Path:
    """Where the episodes are listed (for messages)."""
    return root / "meta" / ("episodes.jsonl" if version_of(info) == "v2.1" else "episodes")


def read_episodes(root: Path, info: dict) -> dict[int, Episode]:
    """Every episode of the dataset, with its files."""
    video_keys = [k for k, f in info["features"].items() if f.get("dtype") == "video"]
    chunk = int(info.get("chunks_size", 1000))
    out = {}
    if version_of(info) == "v2.1":
        for row in _v21_rows(root):
            i = int(row["episode_index"])
            fmt = {"episode_chunk": i // chunk, "episode_index": i}
            ep = Episode(i, row, root / info["data_path"].format(**fmt))
            for k in video_keys:
                ep.videos[k] = (root / info["video_path"].format(video_key=k, **fmt), None)
            out[i] = ep
        return out
    for row in _v30_rows(root):
        i = int(row["episode_index"])
        ep = Episode(i, row, root / info["data_path"].format(chunk_index=int(row.get("data/chunk_index", 0)),
                                                             file_index=int(row.get("data/file_index", 0))))
        for k in video_keys:
            p = f"videos/{k}/"
            if p + "from_timestamp" in row:
                path = root / info["video_path"].format(video_key=k, chunk_index=int(row[p + "chunk_index"]),
                                                        file_index=int(row[p + "file_index"]))
                ep.videos[k] = (path, (float(row[p + "from_timestamp"]), float(row[p + "to_timestamp"])))
        out[i] = ep
    return out


def _channels(key: str, feature: dict) -> list[str]:
    names = feature.get("names")
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    shape = feature.get("shape") or [1]
    n = int(shape[-1]) if shape else 1
    if isinstance(names, list) and len(names) == n and all(isinstance(x, str) and x for x in names) \
            and len(set(names)) == n:
        return names
    return [f"{key}[{c}]" for c in range(n)]


def native_meta(root: Path, mapping: dict, info: dict, episodes: dict[int, Episode]) -> tuple[dict, dict]:
    """``(spec, trials)``: the mapping as a ``mosaic_dataset.json`` version 2 (validated, so its
    errors name the mapping file) and ``{(behavior, object, trial): episode index}``.

    Raises:
        SpecError: naming the file, the episode and the key of every defect found.
    """
    path = root / MAPPING
    bad: list[str] = []
    unknown = sorted(set(mapping) - MAPPING_FIELDS)
    if unknown:
        bad.append(f"{path}: (top level): unknown fields {', '.join(unknown)}")
    mods = {}
    for m, e in (mapping.get("modalities") or {}).items():
        key = e.get("key") if isinstance(e, dict) else None
        feature = info["features"].get(key) if isinstance(key, str) else None
        if feature is None:
            bad.append(f"{path}: modalities.{m}.key: {key!r:.80} is not a feature of {root / INFO} (its features: "
                       f"{', '.join(info['features'])})")
            continue
        extra = sorted(set(e) - {"key", "encoder"})
        if extra:
            bad.append(f"{path}: modalities.{m}: unknown fields {', '.join(extra)} (known: key, encoder)")
        video = feature.get("dtype") in ("video", "image")
        mods[m] = {"kind": "frames" if video else "timeseries", "rate": float(info["fps"]),
                   **({} if video else {"channels": _channels(key, feature)}),
                   **({"encoder": e["encoder"]} if e.get("encoder") else {}), "key": key}
    trials = _trials(path, mapping, episodes, episodes_file(root, info), bad)
    if bad:
        more = f"\n... and {len(bad) - SHOWN} more" if len(bad) > SHOWN else ""
        raise SpecError(f"{path}: {len(bad)} defect(s) in the mapping:\n" + "\n".join(bad[:SHOWN]) + more)
    behaviors = {}
    for b, e in (mapping.get("behaviors") or {}).items():
        entry = dict(e) if isinstance(e, dict) else e
        if isinstance(entry, dict):
            keys = [(o, k) for (bb, o, k) in trials if bb == b]
            entry["objects"] = sorted({o for o, _ in keys})
            entry["trials"] = sorted({k for _, k in keys})
        behaviors[b] = entry
    spec = {"format": "mosaic-native", "version": 2, "name": mapping.get("name", root.name),
            "modalities": {m: {k: v for k, v in e.items() if k != "key"} for m, e in mods.items()},
            "behaviors": behaviors,
            **{k: mapping[k] for k in ("objects", "property_types", "synonyms", "splits", "interactive")
               if k in mapping}}
    validate_spec(path, spec)
    spec["keys"] = {m: e["key"] for m, e in mods.items()}
    return spec, trials


def _trials(path: Path, mapping: dict, episodes: dict[int, Episode], listed: Path, bad: list[str]) -> dict:
    """``{(behavior, object, trial): episode}`` from the mapping's ``episodes`` or
    ``episode_columns`` (trials numbered 1, 2, ... in episode order where none is given); each
    defect appended to ``bad``."""
    skip = set(mapping.get("skip") or [])
    objects, behaviors = mapping.get("objects") or {}, mapping.get("behaviors") or {}
    given: dict[int, dict] = {}
    if "episodes" in mapping and "episode_columns" in mapping:
        bad.append(f"{path}: give 'episodes' or 'episode_columns', not both")
    if isinstance(mapping.get("episodes"), dict):
        for k, e in mapping["episodes"].items():
            if not str(k).isdigit() or int(k) not in episodes:
                bad.append(f"{path}: episodes.{k}: no episode {k} in {listed}")
            elif not isinstance(e, dict):
                bad.append(f"{path}: episodes.{k}: must be {{object, behavior, trial}}")
            else:
                given[int(k)] = e
    elif isinstance(mapping.get("episode_columns"), dict):
        cols = mapping["episode_columns"]
        for i, ep in episodes.items():
            missing = [c for f, c in cols.items() if f in ("object", "behavior") and c not in ep.row]
            if missing:
                bad.append(f"{path}: episode_columns: episode {i} of {listed} has no column "
                           f"{', '.join(map(repr, missing))}")
                continue
            given[i] = {f: ep.row[c] for f, c in cols.items() if c in ep.row}
    else:
        bad.append(f"{path}: episodes: map each episode to {{object, behavior, trial}} ('episodes') or name the "
                   "episode metadata columns that do ('episode_columns')")
        return {}
    for i in sorted(set(episodes) - set(given) - skip):
        bad.append(f"{path}: episode {i} of {listed} is not in the mapping (map it, or list it in 'skip')")
    out: dict[tuple, int] = {}
    counts: dict[tuple, int] = {}
    for i, e in sorted(given.items()):
        if i in skip:
            continue
        o, b = e.get("object"), e.get("behavior")
        if o not in objects:
            bad.append(f"{path}: episode {i}: object {o!r:.60} is not in 'objects'")
        if b not in behaviors:
            bad.append(f"{path}: episode {i}: behavior {b!r:.60} is not in 'behaviors'")
        counts[(b, o)] = counts.get((b, o), 0) + 1
        k = e.get("trial", counts[(b, o)])
        if isinstance(k, bool) or not isinstance(k, int):
            bad.append(f"{path}: episode {i}: trial must be an integer, got {k!r:.40}")
            continue
        if (b, o, k) in out:
            bad.append(f"{path}: episode {i}: ({b}, {o}, trial {k}) is episode {out[(b, o, k)]} already")
        out[(b, o, k)] = i
    return out


def read_mapping(root: Path) -> dict:
    path = root / MAPPING
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: a LeRobot dataset needs a mapping file naming each episode's "
                                "object, behavior and trial and its modalities (docs/dataset-format.md)")
    meta = load_spec_json(path)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("version") != 1:
        raise SpecError(f"{path}: 'format' must be {FORMAT!r} and 'version' 1")
    return meta
