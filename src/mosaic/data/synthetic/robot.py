"""A small synthetic robot that is not CY101: its own behaviors, sensors, rates, objects and
property types.

``write_robot_dataset(out)`` writes a native version-2 dataset: behaviors ``squeeze`` (camera at 30
fps and a 6-axis force/torque wrist sensor at 100 Hz) and ``slide`` (the wrist sensor only); 4
categories x 3 objects; property types ``Color``, ``Weight`` and ``Friction`` (one CY101 lacks).
Colour shows in the frames, weight in the force level, friction in the sliding force's stick-slip.
Used by the end-to-end tests and ``examples/``. """

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.data.layouts.native import METADATA, trial_file
from mosaic.data.writers import write_native_trial
from mosaic.io import write_json

#: category -> (colour, weight, friction)
ROBOT_CATEGORIES = {
    "sponge": ("yellow", "light", "grippy"),
    "brick": ("red", "heavy", "grippy"),
    "marble": ("blue", "light", "slippery"),
    "mug": ("green", "heavy", "slippery"),
}
_RGB = {"yellow": (220, 210, 40), "red": (200, 40, 30), "blue": (40, 60, 210), "green": (40, 180, 60)}
CHANNELS = ["fx", "fy", "fz", "tx", "ty", "tz"]


def robot_spec(objects: dict[str, str], trials: list[int], vision_encoder: str = "efficientnet-lite0",
               fps: float = 30.0, hz: float = 100.0) -> dict:
    """The ``mosaic_dataset.json`` of the synthetic robot."""
    names = sorted(objects)
    return {
        "format": "mosaic-native", "version": 2, "name": "synthetic-robot",
        "modalities": {
            "camera": {"kind": "frames", "rate": fps, "shape": [None, 24, 32, 3], "encoder": vision_encoder},
            "wrench": {"kind": "timeseries", "rate": hz, "channels": CHANNELS, "encoder": "resnet18"},
        },
        "behaviors": {
            "squeeze": {"display": "squeezing", "modalities": ["camera", "wrench"], "objects": names,
                        "trials": trials},
            "slide": {"display": "sliding", "modalities": ["wrench"], "objects": names, "trials": trials},
        },
        "property_types": ["Color", "Weight", "Friction"],
        "objects": {o: {"category": c, "properties": dict(zip(["Color", "Weight", "Friction"],
                                                                [[v] for v in ROBOT_CATEGORIES[c]], strict=True))}
                    for o, c in sorted(objects.items())},
        "synonyms": {"Friction": {"grippy": ["sticky"], "slippery": ["smooth"]}, "Weight": {"heavy": ["weighty"]}},
        "splits": {"rule": "kfold"},
    }


def _wrench(rng: np.random.Generator, seconds: float, hz: float, weight: str, friction: str, slide: bool) -> np.ndarray:
    t = np.arange(int(round(seconds * hz))) / hz
    load = 3.0 if weight == "heavy" else 1.0
    out = np.zeros((len(t), 6), np.float32)
    out[:, 2] = load * (1 - np.exp(-4 * t))  # fz: the weight
    if slide:
        f = 6.0 if friction == "grippy" else 1.5
        out[:, 0] = (0.8 if friction == "grippy" else 0.2) * np.sign(np.sin(2 * np.pi * f * t))  # stick-slip
    else:
        out[:, 1] = load * 0.5 * np.sin(2 * np.pi * 1.0 * t)
    out[:, 3:] = 0.1 * out[:, :3]
    return out + rng.normal(0, 0.05, out.shape).astype(np.float32)


def robot_trial(rng: np.random.Generator, category: str, tint: np.ndarray, fps: float = 30.0,
                hz: float = 100.0) -> dict[str, np.ndarray]:
    """One trial's signals of an object of ``category`` (``tint``: the object's own colour offset):
    ``camera`` ``(n, 24, 32, 3)`` uint8 frames at ``fps`` and the wrenches ``squeeze`` and ``slide``
    ``(samples, 6)`` at ``hz``, 1.6-2.4 s long."""
    colour, weight, friction = ROBOT_CATEGORIES[category]
    seconds = float(rng.uniform(1.6, 2.4))
    n = int(round(seconds * fps))
    base = np.clip(np.array(_RGB[colour]) + tint + rng.normal(0, 8, 3), 0, 255)
    frames = np.clip(base[None, None, None] + rng.normal(0, 12, (n, 24, 32, 3)), 0, 255).astype(np.uint8)
    return {"camera": frames, "squeeze": _wrench(rng, seconds, hz, weight, friction, False),
            "slide": _wrench(rng, seconds, hz, weight, friction, True)}


def write_robot_dataset(out: str | Path, objects_per_category: int = 3, trials: int = 4, seed: int = 0,
                        vision_encoder: str = "efficientnet-lite0", fps: float = 30.0, hz: float = 100.0) -> Path:
    """Write the synthetic robot's dataset to ``out``; the dataset's root."""
    out = Path(out)
    rng = np.random.default_rng(seed)
    objects = {f"{c}_{i + 1}": c for c in ROBOT_CATEGORIES for i in range(objects_per_category)}
    spec = robot_spec(objects, list(range(1, trials + 1)), vision_encoder, fps, hz)
    for o, c in sorted(objects.items()):
        tint = rng.normal(0, 10, 3)
        for k in range(1, trials + 1):
            t = robot_trial(rng, c, tint, fps, hz)
            write_native_trial(trial_file(out, "squeeze", o, k), {"camera": t["camera"], "wrench": t["squeeze"]})
            write_native_trial(trial_file(out, "slide", o, k), {"wrench": t["slide"]})
    write_json(out / METADATA, spec)
    return out
