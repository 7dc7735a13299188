"""A small synthetic robot that is not CY101: its own behaviors, sensors, rates, objects and
property types.

``write_robot_dataset(out)`` writes a native version-2 dataset: behaviors ``squeeze`` (camera at 30
fps and a 6-axis force/torque wrist sensor at 100 Hz) and ``slide`` (the wrist sensor only); 4
categories x 3 objects; property types ``Color``, ``Weight`` and ``Friction`` (one CY101 lacks).
Colour shows in the frames, weight in the force level, friction in the sliding force's stick-slip.
Used by the end-to-end tests and ``examples/``.

``files=True`` writes the same recordings as file trials (``<behavior>/<object>/trial_<k>/``: the
camera as an H.264 MP4, the wrist sensor as a CSV, the microphone as a 16-bit WAV) instead of
``.npz`` archives; ``mic=True`` adds a contact microphone to ``squeeze`` (in both forms). """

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


MIC_RATE = 8000


def robot_spec(objects: dict[str, str], trials: list[int], vision_encoder: str = "efficientnet-lite0",
               fps: float = 30.0, hz: float = 100.0, mic: bool = False, audio_encoder: str | None = None) -> dict:
    """The ``mosaic_dataset.json`` of the synthetic robot (``mic``: with a contact microphone in
    ``squeeze``)."""
    names = sorted(objects)
    spec = {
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
    if mic:
        spec["modalities"]["mic"] = {"kind": "audio", "rate": MIC_RATE, **({"encoder": audio_encoder}
                                                                         if audio_encoder else {})}
        spec["behaviors"]["squeeze"]["modalities"].append("mic")
    return spec


def _mic(rng: np.random.Generator, seconds: float, weight: str, friction: str) -> np.ndarray:
    """A squeeze's creak: a tone by friction, loud by weight, in noise."""
    t = np.arange(int(round(seconds * MIC_RATE))) / MIC_RATE
    f = 900.0 if friction == "grippy" else 2400.0
    amp = 0.5 if weight == "heavy" else 0.2
    return (amp * np.sin(2 * np.pi * f * t) * np.exp(-t) + rng.normal(0, 0.02, len(t))).astype(np.float32)


def _write_trial(out: Path, behavior: str, obj: str, k: int, arrays: dict[str, np.ndarray], files: bool, fps: float
                 ) -> None:
    if not files:
        write_native_trial(trial_file(out, behavior, obj, k), arrays)
        return
    from mosaic.data.decode.audio import write_audio
    from mosaic.data.decode.tables import write_csv
    from mosaic.data.decode.video import write_video

    folder = out / behavior / obj / f"trial_{k}"
    for m, a in arrays.items():
        if m == "camera":
            write_video(folder / "camera.mp4", a, fps, crf=18)
        elif m == "mic":
            write_audio(folder / "mic.wav", a, MIC_RATE)
        else:
            write_csv(folder / f"{m}.csv", a, CHANNELS)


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
    ``(samples, 6)`` at ``hz``, and their duration ``seconds`` (1.6-2.4 s)."""
    colour, weight, friction = ROBOT_CATEGORIES[category]
    seconds = float(rng.uniform(1.6, 2.4))
    n = int(round(seconds * fps))
    base = np.clip(np.array(_RGB[colour]) + tint + rng.normal(0, 8, 3), 0, 255)
    frames = np.clip(base[None, None, None] + rng.normal(0, 12, (n, 24, 32, 3)), 0, 255).astype(np.uint8)
    return {"camera": frames, "squeeze": _wrench(rng, seconds, hz, weight, friction, False),
            "slide": _wrench(rng, seconds, hz, weight, friction, True), "seconds": seconds}


def write_robot_dataset(out: str | Path, objects_per_category: int = 3, trials: int = 4, seed: int = 0,
                        vision_encoder: str = "efficientnet-lite0", fps: float = 30.0, hz: float = 100.0,
                        files: bool = False, mic: bool = False, audio_encoder: str | None = None) -> Path:
    """Write the synthetic robot's dataset to ``out``; the dataset's root.

    Args:
        files: file trials (MP4 camera, CSV wrench, WAV microphone) instead of ``.npz`` trials; the
            same recordings for the same seed.
        mic: a contact microphone in ``squeeze`` (``audio_encoder``: its frozen encoder; None: the
            run's ``--audio-encoder``).
    """
    out = Path(out)
    rng = np.random.default_rng(seed)
    objects = {f"{c}_{i + 1}": c for c in ROBOT_CATEGORIES for i in range(objects_per_category)}
    spec = robot_spec(objects, list(range(1, trials + 1)), vision_encoder, fps, hz, mic, audio_encoder)
    for o, c in sorted(objects.items()):
        tint = rng.normal(0, 10, 3)
        for k in range(1, trials + 1):
            t = robot_trial(rng, c, tint, fps, hz)
            squeeze = {"camera": t["camera"], "wrench": t["squeeze"]}
            if mic:
                squeeze["mic"] = _mic(np.random.default_rng([seed, len(o), k]), t["seconds"], *ROBOT_CATEGORIES[c][1:])
            _write_trial(out, "squeeze", o, k, squeeze, files, fps)
            _write_trial(out, "slide", o, k, {"wrench": t["slide"]}, files, fps)
    write_json(out / METADATA, spec)
    return out
