"""A second robot, written from docs/dataset-format.md alone (numpy + json, none of mosaic's
writers).

    python tests/robot/second_robot.py --out DIR        # DIR/dataset and DIR/new_objects

Nothing here is CY101's or examples/own_robot.py's: the robot *knocks* on an object (a 16 kHz
contact microphone and a 4-value contact vector), *rolls* it in front of a 10 fps 32x40 camera, and
*weighs* it with a 100 Hz 3-axis force sensor. Property types ``Hue``, ``Mass``, ``Elasticity`` and
``Roughness``; 5 categories x 3 objects (``loofah_a`` ... ``putty_c``); ``{"rule": "kfold", "k":
3}``; 3 trials per (object, behavior).

Each property shows in some behaviors only, so a behavior's category accuracy depends on what it can
sense:

* ``Hue``: the colour of the rolling object, in ``roll``'s frames only;
* ``Roughness``: the speckle on the rolling object (``roll``), a jitter in ``weigh``'s shear force,
  the scrape value of ``knock``'s contact vector;
* ``Mass``: the force level of ``weigh`` only;
* ``Elasticity``: the ring of ``knock``'s sound (pitch and decay) and its contact time / rebound.

``write_new_objects`` writes a deployment folder: two objects not in the dataset, one of a category
the dataset lacks (``anvil``), with a spec of their own and no splits. """

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

BEHAVIORS = ["knock", "roll", "weigh"]
DISPLAY = {"knock": "knocking on", "roll": "rolling", "weigh": "weighing"}
PROPERTY_TYPES = ["Hue", "Mass", "Elasticity", "Roughness"]
#: category -> (Hue, Mass, Elasticity, Roughness)
CATEGORIES = {
    "loofah": ("yellow", "light", "springy", "coarse"),
    "pebble": ("blue", "heavy", "stiff", "smooth"),
    "cork": ("red", "light", "stiff", "coarse"),
    "bell": ("green", "heavy", "springy", "smooth"),
    "putty": ("purple", "heavy", "stiff", "coarse"),
}
#: the new objects of the deployment folder: one of a known category, one of a category never
#: trained on
NEW_OBJECTS = {"loofah_d": ("loofah", CATEGORIES["loofah"]), "anvil_a": ("anvil", ("grey", "heavy", "stiff", "smooth"))}
OBJECTS_PER_CATEGORY = 3
FOLDS = 3
TRIALS = [1, 2, 3]
CAMERA_FPS, HEIGHT, WIDTH = 10, 32, 40
MIC_RATE = 16000
FORCE_RATE = 100
CONTACT_DIM = 4
SYNONYMS = {"Mass": {"heavy": ["weighty"], "light": ["lightweight"]}, "Roughness": {"coarse": ["rough"]},
            "Elasticity": {"springy": ["bouncy"]}}
_RGB = {"yellow": (225, 205, 40), "blue": (40, 70, 215), "red": (210, 40, 35), "green": (40, 175, 70),
        "purple": (140, 50, 170), "grey": (128, 128, 128)}


def object_names(objects_per_category: int = OBJECTS_PER_CATEGORY) -> dict[str, str]:
    """``{object: category}``: ``loofah_a``, ``loofah_b``, ... (letters, not numbers)."""
    return {f"{c}_{'abcdefgh'[i]}": c for c in CATEGORIES for i in range(objects_per_category)}


def _modalities(vision_encoder: str, audio_encoder: str) -> dict:
    return {
        "cam": {"kind": "frames", "rate": CAMERA_FPS, "shape": [None, HEIGHT, WIDTH, 3], "encoder": vision_encoder},
        "mic": {"kind": "audio", "rate": MIC_RATE, "encoder": audio_encoder},
        "contact": {"kind": "vector", "shape": [CONTACT_DIM], "encoder": "mlp"},
        "force": {"kind": "timeseries", "rate": FORCE_RATE, "channels": ["fx", "fy", "fz"], "encoder": "resnet18"},
    }


_BEHAVIOR_MODALITIES = {"knock": ["mic", "contact"], "roll": ["cam"], "weigh": ["force"]}


def spec_of(objects: dict[str, tuple[str, tuple[str, ...]]], vision_encoder: str, audio_encoder: str,
            name: str, splits: dict | None) -> dict:
    """A version-2 ``mosaic_dataset.json`` (docs/dataset-format.md) for ``{object: (category,
    properties)}``."""
    names = sorted(objects)
    spec = {
        "format": "mosaic-native", "version": 2, "name": name,
        "modalities": _modalities(vision_encoder, audio_encoder),
        "behaviors": {b: {"display": DISPLAY[b], "modalities": _BEHAVIOR_MODALITIES[b], "objects": names,
                          "trials": TRIALS} for b in BEHAVIORS},
        "property_types": PROPERTY_TYPES,
        "objects": {o: {"category": c, "properties": {t: [v] for t, v in zip(PROPERTY_TYPES, props, strict=True)}}
                    for o, (c, props) in sorted(objects.items())},
        "synonyms": SYNONYMS,
    }
    if splits is not None:
        spec["splits"] = splits
    return spec


# --- the signals
# ---------------------------------------------------------------------------------------------

def _roll_frames(rng: np.random.Generator, hue: str, roughness: str, tint: np.ndarray) -> np.ndarray:
    """The object rolls left to right across a grey table: a disc of its hue, speckled when
    coarse."""
    n = int(rng.integers(12, 19))  # 1.2-1.8 s at 10 fps
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    colour = np.clip(np.array(_RGB[hue], float) + tint, 0, 255)
    speckle = 45.0 if roughness == "coarse" else 4.0
    light = rng.uniform(0.9, 1.1)
    frames = np.empty((n, HEIGHT, WIDTH, 3), np.uint8)
    for f in range(n):
        cx = 6 + (WIDTH - 12) * f / max(n - 1, 1) + rng.normal(0, 0.5)
        cy = HEIGHT / 2 + rng.normal(0, 0.5)
        disc = (yy - cy) ** 2 + (xx - cx) ** 2 <= 9.0 ** 2
        img = np.full((HEIGHT, WIDTH, 3), 110.0) + rng.normal(0, 3, (HEIGHT, WIDTH, 3))
        img[disc] = colour + rng.normal(0, speckle, (int(disc.sum()), 3))
        frames[f] = np.clip(img * light, 0, 255).astype(np.uint8)
    return frames


def _knock_sound(rng: np.random.Generator, elasticity: str) -> np.ndarray:
    """A knock: a damped ring, higher and longer for springy objects, a dull thud for stiff ones; in
    [-1, 1]."""
    seconds = rng.uniform(0.2, 0.3)
    t = np.arange(int(seconds * MIC_RATE)) / MIC_RATE
    pitch, decay = (2400.0, 0.08) if elasticity == "springy" else (500.0, 0.012)
    pitch *= rng.uniform(0.95, 1.05)
    wave = 0.7 * np.exp(-t / decay) * np.sin(2 * np.pi * pitch * t)
    wave += rng.normal(0, 0.01, t.shape)
    return np.clip(wave, -1, 1).astype(np.float32)


def _contact(rng: np.random.Generator, elasticity: str, roughness: str) -> np.ndarray:
    """The 4-value contact vector of a knock: peak force, contact time (ms), rebound ratio,
    scrape."""
    springy, coarse = elasticity == "springy", roughness == "coarse"
    v = np.array([4.0 if springy else 9.0, 12.0 if springy else 3.0, 0.8 if springy else 0.2, 1.0 if coarse else 0.1])
    return (v * rng.normal(1.0, 0.05, CONTACT_DIM)).astype(np.float32)


def _weigh_force(rng: np.random.Generator, mass: str, roughness: str) -> np.ndarray:
    """Lifting onto the scale: fz settles at the weight; the shear fx jitters when the surface is
    coarse."""
    seconds = rng.uniform(1.8, 2.2)
    t = np.arange(int(seconds * FORCE_RATE)) / FORCE_RATE
    load = (12.0 if mass == "heavy" else 2.5) * rng.uniform(0.95, 1.05)
    out = np.zeros((len(t), 3), np.float32)
    out[:, 2] = load * (1 - np.exp(-3 * t))
    out[:, 0] = (0.6 if roughness == "coarse" else 0.05) * np.sin(2 * np.pi * 7.0 * t + rng.uniform(0, 6.3))
    out[:, 1] = 0.1 * load * np.sin(2 * np.pi * 0.8 * t)
    return out + rng.normal(0, 0.05, out.shape).astype(np.float32)


def _write_trials(root: Path, objects: dict[str, tuple[str, tuple[str, ...]]], rng: np.random.Generator) -> None:
    for o, (_, (hue, mass, elasticity, roughness)) in sorted(objects.items()):
        tint = rng.normal(0, 8, 3)  # each object its own shade
        for k in TRIALS:
            arrays = {
                "knock": {"mic": _knock_sound(rng, elasticity), "contact": _contact(rng, elasticity, roughness)},
                "roll": {"cam": _roll_frames(rng, hue, roughness, tint)},
                "weigh": {"force": _weigh_force(rng, mass, roughness)},
            }
            for b, members in arrays.items():
                folder = root / b / o
                folder.mkdir(parents=True, exist_ok=True)
                np.savez_compressed(folder / f"trial_{k}.npz", **members)


def _write_spec(root: Path, spec: dict) -> None:
    root.mkdir(parents=True, exist_ok=True)
    (root / "mosaic_dataset.json").write_text(json.dumps(spec, indent=1) + "\n", encoding="utf-8")


def write_second_robot(out: str | Path, vision_encoder: str = "efficientnet-lite0", audio_encoder: str = "aisfx",
                       seed: int = 0) -> Path:
    """Write the dataset (15 objects, 3 behaviors, 3 trials each) to ``out``; returns ``out``."""
    root = Path(out)
    objects = {o: (c, CATEGORIES[c]) for o, c in object_names().items()}
    _write_trials(root, objects, np.random.default_rng(seed))
    _write_spec(root, spec_of(objects, vision_encoder, audio_encoder, "second-robot", {"rule": "kfold", "k": FOLDS}))
    return root


def write_new_objects(out: str | Path, vision_encoder: str = "efficientnet-lite0", audio_encoder: str = "aisfx",
                      seed: int = 1) -> Path:
    """Write the deployment folder: ``loofah_d`` (a known category) and ``anvil_a`` (a category
    never trained on), recorded like the dataset, with a spec of their own (same modalities and
    behaviors, no splits)."""
    root = Path(out)
    _write_trials(root, NEW_OBJECTS, np.random.default_rng(seed))
    _write_spec(root, spec_of(NEW_OBJECTS, vision_encoder, audio_encoder, "second-robot-new-objects", None))
    return root


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=Path, help="folder to write DATASET and NEW_OBJECTS into")
    p.add_argument("--vision-encoder", default="efficientnet-lite0")
    p.add_argument("--audio-encoder", default="aisfx")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    data = write_second_robot(a.out / "dataset", a.vision_encoder, a.audio_encoder, a.seed)
    new = write_new_objects(a.out / "new_objects", a.vision_encoder, a.audio_encoder, a.seed + 1)
    print(f"dataset: {data}\nnew objects: {new}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
