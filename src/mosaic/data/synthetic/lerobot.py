"""The synthetic robot (:mod:`mosaic.data.synthetic.robot`) as a LeRobot dataset, v2.1 or v3.0,
with its ``mosaic_lerobot.json`` mapping.

Written with pyarrow and PyAV following LeRobot's published format (github huggingface/lerobot,
``lerobot/datasets``: the path templates of ``utils.py``, ``meta/info.json``'s features, v2.1's
``meta/episodes.jsonl`` / ``tasks.jsonl`` and one parquet + one MP4 per camera per episode, v3.0's
``meta/episodes/chunk-000/file-000.parquet`` with each camera's ``from_timestamp`` /
``to_timestamp`` in one shared MP4 and one shared data parquet): the ``lerobot`` package cannot be
installed beside mosaic's torch. Episodes: every object squeezed and slid ``trials`` times; the
wrist camera (``observation.images.wrist``, H.264), the wrist force/torque sensor
(``observation.effort``), the arm's joints (``observation.state``) and ``action``, all at ``fps``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mosaic.data.synthetic.robot import _RGB, CHANNELS, ROBOT_CATEGORIES, _wrench, robot_spec
from mosaic.io import write_json

WRIST = "observation.images.wrist"
V21_DATA = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
V21_VIDEO = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
V30_DATA = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
V30_VIDEO = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
H, W = 24, 32
TASKS = {"squeeze": "squeeze the object", "slide": "slide the object"}


def _features(fps: float) -> dict:
    vec = {"dtype": "float32", "shape": [6]}
    return {
        WRIST: {"dtype": "video", "shape": [H, W, 3], "names": ["height", "width", "channels"],
                "info": {"video.fps": fps, "video.codec": "h264", "video.pix_fmt": "yuv420p", "has_audio": False}},
        "observation.state": {**vec, "names": [f"joint_{i}" for i in range(1, 7)]},
        "observation.effort": {**vec, "names": {"axes": CHANNELS}},
        "action": {**vec, "names": [f"joint_{i}" for i in range(1, 7)]},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def _episodes(objects: dict[str, str], trials: int, fps: float, rng: np.random.Generator) -> list[dict]:
    """Per episode: its object, behavior, trial, frames and effort."""
    out = []
    for o, c in sorted(objects.items()):
        colour, weight, friction = ROBOT_CATEGORIES[c]
        tint = rng.normal(0, 10, 3)
        for b in ("squeeze", "slide"):
            for k in range(1, trials + 1):
                n = int(round(float(rng.uniform(1.6, 2.4)) * fps))
                base = np.clip(np.array(_RGB[colour]) + tint + rng.normal(0, 8, 3), 0, 255)
                frames = np.clip(base[None, None, None] + rng.normal(0, 12, (n, H, W, 3)), 0, 255).astype(np.uint8)
                effort = _wrench(rng, n / fps, fps, weight, friction, b == "slide")[:n]
                out.append({"object": o, "behavior": b, "trial": k, "frames": frames, "effort": effort})
    return out


def _rows(ep: dict, i: int, start: int, fps: float, task: int) -> dict:
    n = len(ep["frames"])
    t = np.arange(n)
    state = np.stack([np.sin(t / fps + j) for j in range(6)], 1).astype(np.float32)
    return {"observation.state": list(state), "observation.effort": list(ep["effort"].astype(np.float32)),
            "action": list(state), "timestamp": (t / fps).astype(np.float32), "frame_index": t,
            "episode_index": np.full(n, i), "index": start + t, "task_index": np.full(n, task)}


def _table(rows: list[dict]):
    import pyarrow as pa

    cols = {k: np.concatenate([np.asarray(r[k]) for r in rows]) if not isinstance(rows[0][k], list)
            else [v for r in rows for v in r[k]] for k in rows[0]}
    return pa.table({k: (pa.array([np.asarray(v, np.float32) for v in c], pa.list_(pa.float32()))
                         if isinstance(c, list) else pa.array(c)) for k, c in cols.items()})


def _info(version: str, n_eps: int, n_frames: int, fps: float) -> dict:
    common = {"robot_type": "synthetic-arm", "total_episodes": n_eps, "total_frames": n_frames,
              "total_tasks": len(TASKS), "chunks_size": 1000, "fps": fps, "splits": {"train": f"0:{n_eps}"},
              "features": _features(fps)}
    if version == "v2.1":
        return {"codebase_version": "v2.1", **common, "total_videos": n_eps, "total_chunks": 1,
                "data_path": V21_DATA, "video_path": V21_VIDEO}
    return {"codebase_version": "v3.0", **common, "data_files_size_in_mb": 100, "video_files_size_in_mb": 500,
            "data_path": V30_DATA, "video_path": V30_VIDEO}


def _mapping(spec: dict, eps: list[dict], by_columns: bool, vision_encoder: str) -> dict:
    out = {"format": "mosaic-lerobot", "version": 1, "name": "synthetic-robot-lerobot",
           "modalities": {"wrist": {"key": WRIST, "encoder": vision_encoder},
                          "wrench": {"key": "observation.effort", "encoder": "resnet18"}},
           "behaviors": {b: {"display": e["display"], "modalities": ["wrist", "wrench"] if b == "squeeze"
                             else ["wrench"]} for b, e in spec["behaviors"].items()},
           **{k: spec[k] for k in ("property_types", "objects", "synonyms", "splits")}}
    if by_columns:
        out["episode_columns"] = {"object": "object", "behavior": "behavior", "trial": "trial"}
    else:
        out["episodes"] = {str(i): {"object": e["object"], "behavior": e["behavior"], "trial": e["trial"]}
                           for i, e in enumerate(eps)}
    return out


def write_lerobot_dataset(out: str | Path, version: str = "v3.0", objects_per_category: int = 3, trials: int = 3,
                          seed: int = 0, fps: float = 30.0, vision_encoder: str = "efficientnet-lite0",
                          by_columns: bool = False) -> Path:
    """Write the synthetic robot as a LeRobot dataset with its mapping file; the dataset's root.

    Args:
        version: ``"v2.1"`` (a file per episode) or ``"v3.0"`` (episodes packed in shared files).
        by_columns: the episodes' object, behavior and trial as columns of the episode metadata
            (the mapping names the columns) instead of listed in the mapping.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from mosaic.data.decode.video import write_video

    if version not in ("v2.1", "v3.0"):
        raise ValueError(f"version must be v2.1 or v3.0, got {version!r}")
    out = Path(out)
    rng = np.random.default_rng(seed)
    objects = {f"{c}_{i + 1}": c for c in ROBOT_CATEGORIES for i in range(objects_per_category)}
    spec = robot_spec(objects, list(range(1, trials + 1)), vision_encoder, fps, fps)
    eps = _episodes(objects, trials, fps, rng)
    task_of = {b: i for i, b in enumerate(TASKS)}
    meta, rows, start, t0 = [], [], 0, 0.0
    for i, ep in enumerate(eps):
        n = len(ep["frames"])
        r = _rows(ep, i, start, fps, task_of[ep["behavior"]])
        row = {"episode_index": i, "tasks": [TASKS[ep["behavior"]]], "length": n}
        if by_columns:
            row |= {"object": ep["object"], "behavior": ep["behavior"], "trial": ep["trial"]}
        if version == "v2.1":
            fmt = {"episode_chunk": 0, "episode_index": i}
            (out / V21_DATA.format(**fmt)).parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(_table([r]), str(out / V21_DATA.format(**fmt)))
            write_video(out / V21_VIDEO.format(video_key=WRIST, **fmt), ep["frames"], fps, crf=18)
        else:
            row |= {"data/chunk_index": 0, "data/file_index": 0, "dataset_from_index": start,
                    "dataset_to_index": start + n, f"videos/{WRIST}/chunk_index": 0, f"videos/{WRIST}/file_index": 0,
                    f"videos/{WRIST}/from_timestamp": t0, f"videos/{WRIST}/to_timestamp": t0 + n / fps,
                    "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}
            rows.append(r)
        meta.append(row)
        start, t0 = start + n, t0 + n / fps
    (out / "meta").mkdir(parents=True, exist_ok=True)
    if version == "v2.1":
        (out / "meta" / "episodes.jsonl").write_text("".join(json.dumps(m) + "\n" for m in meta))
        (out / "meta" / "tasks.jsonl").write_text("".join(json.dumps({"task_index": j, "task": t}) + "\n"
                                                          for j, t in enumerate(TASKS.values())))
    else:
        data = out / V30_DATA.format(chunk_index=0, file_index=0)
        data.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(_table(rows), str(data))
        write_video(out / V30_VIDEO.format(video_key=WRIST, chunk_index=0, file_index=0),
                    (f for ep in eps for f in ep["frames"]), fps, crf=18)
        (out / "meta" / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(meta), str(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet"))
        pq.write_table(pa.table({"task_index": list(range(len(TASKS))), "task": list(TASKS.values())}),
                       str(out / "meta" / "tasks.parquet"))
    write_json(out / "meta" / "info.json", _info(version, len(eps), start, fps))
    write_json(out / "mosaic_lerobot.json", _mapping(spec, eps, by_columns, vision_encoder))
    return out
