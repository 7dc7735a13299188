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
            "wrench": {"kind": "timeseries", "rate": HZ, "channels": CHANNELS, "encoder": "mlp", **wrench}}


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
