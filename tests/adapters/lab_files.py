"""Small datasets as labs keep them, written by the formats' own libraries: robomimic- and
ALOHA-style HDF5 files (h5py) and ROS 2 bags / MCAP files (rosbags' writer), with their mapping
files. The signals are the synthetic robot's (``mosaic.data.synthetic.robot``: colour in the
frames, weight and friction in the wrench), so category and fetch are learnable."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import yaml

from mosaic.data.synthetic.robot import CHANNELS, ROBOT_CATEGORIES, robot_trial

FPS, HZ = 10.0, 50.0
TRIALS = [1, 2]


def objects(per_category: int = 3) -> dict[str, str]:
    return {f"{c}_{i + 1}": c for c in ROBOT_CATEGORIES for i in range(per_category)}


def catalog_part(names: dict[str, str]) -> dict:
    """The mapping's catalog: objects with categories and properties, property types, splits."""
    types = ["Color", "Weight", "Friction"]
    return {"name": "lab-robot", "property_types": types,
            "objects": {o: {"category": c, "properties": {t: [v] for t, v in zip(types, ROBOT_CATEGORIES[c],
                                                                                 strict=True)}}
                        for o, c in sorted(names.items())},
            "splits": {"rule": "kfold", "k": 3}}


def trials_of(names: dict[str, str], seed: int = 0):
    """``(object, trial, signals)`` of every trial, the same for every format."""
    rng = np.random.default_rng(seed)
    for o, c in sorted(names.items()):
        tint = rng.normal(0, 10, 3)
        for k in TRIALS:
            yield o, k, robot_trial(rng, c, tint, FPS, HZ)


def _modalities(vision_encoder: str, cam: dict, wrench: dict) -> dict:
    return {"cam": {"kind": "frames", "rate": FPS, "encoder": vision_encoder, **cam},
            "wrench": {"kind": "timeseries", "rate": HZ, "channels": CHANNELS, **wrench}}


BEHAVIORS = {"squeeze": {"display": "squeezing", "modalities": ["cam", "wrench"]},
             "slide": {"display": "sliding", "modalities": ["wrench"]}}


def write_robomimic(out: Path, vision_encoder: str, names: dict[str, str] | None = None, catalog: bool = True,
                    seed: int = 0) -> Path:
    """One file per behavior, ``data/demo_<k>/obs/{agentview_image, ft_wrench}`` (robomimic), a
    ``num_samples`` attribute per demo; ``mosaic_hdf5.yaml`` maps the demos."""
    names = names or objects()
    out.mkdir(parents=True, exist_ok=True)
    episodes = []
    with h5py.File(out / "squeeze.hdf5", "w") as sq, h5py.File(out / "slide.hdf5", "w") as sl:
        for i, (o, k, t) in enumerate(trials_of(names, seed)):
            demo = f"demo_{i}"
            for h, behavior, keys in ((sq, "squeeze", {"agentview_image": t["camera"], "ft_wrench": t["squeeze"]}),
                                      (sl, "slide", {"ft_wrench": t["slide"]})):
                g = h.create_group(f"data/{demo}")
                g.attrs["num_samples"] = len(keys["ft_wrench"])
                for key, a in keys.items():
                    g.create_dataset(f"obs/{key}", data=a, chunks=True)
                g.create_dataset("obs/t", data=np.arange(len(keys["ft_wrench"])) / HZ)
                episodes.append({"file": f"{behavior}.hdf5", "demo": demo, "object": o, "behavior": behavior,
                                 "trial": k})
    mapping = {"format": "mosaic-hdf5",
               "modalities": _modalities(vision_encoder, {"key": "obs/agentview_image"},
                                         {"key": "obs/ft_wrench", "timestamps": "obs/t"}),
               "behaviors": BEHAVIORS, "episodes": episodes, **(catalog_part(names) if catalog else {})}
    (out / "mosaic_hdf5.yaml").write_text(yaml.safe_dump(mapping, sort_keys=False))
    return out


def write_aloha(out: Path, vision_encoder: str, names: dict[str, str] | None = None, catalog: bool = True,
                seed: int = 0) -> Path:
    """One file per episode (ALOHA): ``observations/images/top`` (T, H, W, 3) uint8,
    ``observations/qpos``, ``observations/effort`` (the wrench) and ``action``."""
    names = names or objects()
    out.mkdir(parents=True, exist_ok=True)
    episodes = []
    n = 0
    for o, k, t in trials_of(names, seed):
        for behavior in ("squeeze", "slide"):
            wrench = t[behavior]
            with h5py.File(out / f"episode_{n}.hdf5", "w") as h:
                h.attrs["sim"] = False
                if behavior == "squeeze":
                    h.create_dataset("observations/images/top", data=t["camera"], chunks=(1, 24, 32, 3))
                h.create_dataset("observations/qpos", data=np.cumsum(wrench, axis=0)[:, :6])
                h.create_dataset("observations/effort", data=wrench)
                h.create_dataset("action", data=np.zeros((len(wrench), 6), np.float32))
            episodes.append({"file": f"episode_{n}.hdf5", "object": o, "behavior": behavior, "trial": k})
            n += 1
    mapping = {"format": "mosaic-hdf5",
               "modalities": _modalities(vision_encoder, {"key": "observations/images/top"},
                                         {"key": "observations/effort"}),
               "behaviors": BEHAVIORS, "episodes": episodes, **(catalog_part(names) if catalog else {})}
    (out / "mosaic_hdf5.yaml").write_text(yaml.safe_dump(mapping, sort_keys=False))
    return out


# --- ROS 2 bags
# --------------------------------------------------------------------------------------------
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _header(ts, t: float):
    T = ts.types
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(t % 1 * 1e9)),
                                    frame_id="cam")


def _image_msg(ts, t: float, frame: np.ndarray, compressed: bool):
    T = ts.types
    if compressed:
        from io import BytesIO

        from PIL import Image

        buf = BytesIO()
        Image.fromarray(frame).save(buf, format="PNG")
        return T["sensor_msgs/msg/CompressedImage"](header=_header(ts, t), format="png",
                                                    data=np.frombuffer(buf.getvalue(), np.uint8))
    bgr = np.ascontiguousarray(frame[..., ::-1])
    return T["sensor_msgs/msg/Image"](header=_header(ts, t), height=frame.shape[0], width=frame.shape[1],
                                      encoding="bgr8", is_bigendian=0, step=frame.shape[1] * 3,
                                      data=bgr.reshape(-1))


def _wrench_msg(ts, t: float, row: np.ndarray):
    T = ts.types
    v = T["geometry_msgs/msg/Vector3"]
    return T["geometry_msgs/msg/WrenchStamped"](header=_header(ts, t), wrench=T["geometry_msgs/msg/Wrench"](
        force=v(x=float(row[0]), y=float(row[1]), z=float(row[2])),
        torque=v(x=float(row[3]), y=float(row[4]), z=float(row[5]))))


def write_bag(path: Path, trials: list[tuple[str, str, int, dict]], storage: str = "sqlite3",
              compressed: bool = False, markers: bool = False, gap: float = 0.5, drop: frozenset = frozenset()
              ) -> list[dict]:
    """One ROS 2 bag (``storage`` sqlite3 or mcap) recording ``trials`` one after another
    (``(object, behavior, trial, signals)``): ``/camera`` (Image bgr8, or CompressedImage PNG) at
    FPS, ``/wrench`` (WrenchStamped) at HZ, and, with ``markers``, ``/mosaic/trial`` String
    markers; ``drop``: the wrench messages (their index in a trial) left out, as a lossy link
    would; the episode entries of its trials (windows in seconds from the bag's start)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    episodes, t = [], 1000.0
    with Writer(path, version=9, storage_plugin=plugin) as w:
        cam = w.add_connection("/camera", "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image",
                               typestore=ts)
        wr = w.add_connection("/wrench", "geometry_msgs/msg/WrenchStamped", typestore=ts)
        mk = w.add_connection("/mosaic/trial", "std_msgs/msg/String", typestore=ts) if markers else None
        first = t
        for o, b, k, sig in trials:
            start = t
            msgs = []
            if mk is not None:
                msgs.append((t, mk, ts.types["std_msgs/msg/String"](data=f"start {o} {b} {k}")))
            if b == "squeeze":
                msgs += [(t + 0.001 + i / FPS, cam, _image_msg(ts, t + 0.001 + i / FPS, f, compressed))
                         for i, f in enumerate(sig["camera"])]
            wrench = sig[b]
            msgs += [(t + 0.001 + i / HZ, wr, _wrench_msg(ts, t + 0.001 + i / HZ, row)) for i, row in enumerate(wrench)
                     if i not in drop]
            end = t + 0.002 + len(wrench) / HZ
            if mk is not None:
                msgs.append((end, mk, ts.types["std_msgs/msg/String"](data="end")))
            for at, conn, msg in sorted(msgs, key=lambda x: x[0]):
                w.write(conn, int(at * 1e9), ts.serialize_cdr(msg, conn.msgtype))
            episodes.append({"bag": path.name, "start": round(start - first, 6), "end": round(end - first, 6),
                             "object": o, "behavior": b, "trial": k})
            t = end + gap
    return episodes


def write_rosbags(out: Path, vision_encoder: str, storage: str = "sqlite3", names: dict[str, str] | None = None,
                  catalog: bool = True, markers: bool = False, compressed: bool = False, plain_mcap: bool = False,
                  seed: int = 0) -> Path:
    """Two bags per dataset (one per behavior), trials as time windows in ``mosaic_rosbag.yaml``
    (or, with ``markers``, marked in the bags); ``plain_mcap``: the bags' ``.mcap`` files alone,
    without their rosbag2 folders."""
    import shutil

    names = names or objects()
    out.mkdir(parents=True, exist_ok=True)
    rows = list(trials_of(names, seed))
    episodes = []
    for b in ("squeeze", "slide"):
        episodes += write_bag(out / f"{b}_bag", [(o, b, k, sig) for o, k, sig in rows], storage, compressed, markers)
    bags = [f"{b}_bag" for b in ("squeeze", "slide")]
    if plain_mcap:
        for bag in bags:
            (f,) = (out / bag).glob("*.mcap")
            shutil.move(f, out / f"{bag}.mcap")
            shutil.rmtree(out / bag)
        bags = [f"{bag}.mcap" for bag in bags]
        for e in episodes:
            e["bag"] += ".mcap"
    mapping = {"format": "mosaic-rosbag",
               "modalities": _modalities(vision_encoder, {"topic": "/camera"}, {"topic": "/wrench"}),
               "behaviors": BEHAVIORS, **(catalog_part(names) if catalog else {})}
    mapping.update({"markers": {"topic": "/mosaic/trial", "bags": bags}} if markers else {"episodes": episodes})
    (out / "mosaic_rosbag.yaml").write_text(yaml.safe_dump(mapping, sort_keys=False))
    return out
