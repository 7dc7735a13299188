"""Fetch by a property that one behavior alone perceives: with all behaviors against that behavior
alone, Algorithm 2's sum against the calibrated scorer (issue 36, done-when (a)).

Trains small robots that are not CY101 (one fusion each, a few minutes on 2 cores): the example
robot (``mosaic.data.synthetic.robot``: only ``squeeze`` has a camera, so only it sees Color), the
second robot (``tests/robot/second_robot.py``: only ``roll`` sees Hue, only ``weigh`` Mass; both
also follow from the category there) and this script's colour robot (colours vary within a
category, so only ``squeeze``'s camera can tell them); then their calibration models, and scores
every L5 level with all behaviors and with each behavior alone; writes ``OUT.json`` and ``OUT.csv``.

    python benchmarks/bench_perceive.py --out /tmp/bench_perceive [--work DIR] [--robots A,B]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import mosaic
from mosaic.pipeline import train_calibration
from mosaic.registry import FROZEN_ENCODERS
from mosaic.tasks.fetch import evaluate_fetch

ROOT = Path(__file__).resolve().parents[1]


class MeanColour:
    """Frames -> per channel mean and std (no weights), as examples/own_robot.py's."""

    id, modality, dim, weights_hash = "bench-mean-colour", "vision", 6, "none"

    def preprocess(self, frames, scale: float = 1.0):
        a = np.asarray(frames, np.float32)
        return (a[None] if a.ndim == 3 else a) * scale / 255.0

    def encode(self, batch):
        return np.concatenate([batch.mean(axis=(1, 2)), batch.std(axis=(1, 2))], axis=1).astype(np.float32)


class Bands:
    """Audio -> log energies of 8 frequency bands of the whole clip (no weights)."""

    id, modality, dim, weights_hash = "bench-bands", "audio", 8, "none"

    def preprocess(self, x, *, sample_rate: int, bands: int = 8):
        spec = np.abs(np.fft.rfft(np.asarray(x, dtype=np.float64))) ** 2
        edges = np.linspace(0, len(spec), bands + 1).astype(int)
        e = np.array([spec[a:b].sum() for a, b in zip(edges[:-1], edges[1:], strict=True)])
        return np.log1p(e)[None].astype(np.float32)

    def encode(self, batch):
        return np.asarray(batch, dtype=np.float32)


def _register() -> None:
    for cls in (MeanColour, Bands):
        if cls.id not in FROZEN_ENCODERS.names():
            FROZEN_ENCODERS.register(cls.id, cls)


#: the colour of object i of category k in the colour robot: every category holds every colour, so
#: nothing but the camera tells colours apart
PALETTE = ("yellow", "red", "blue", "green")


def write_colour_robot(out: Path, trials: int = 4, seed: int = 0) -> Path:
    """The example robot's sensors and categories with 4 objects per category whose colours vary
    *within* a category: Color is seen by ``squeeze``'s camera alone (weight and friction stay a
    category's, seen by the wrist sensor of both behaviors)."""
    from mosaic.data.layouts.native import METADATA, trial_file
    from mosaic.data.synthetic.robot import _RGB, ROBOT_CATEGORIES, _wrench, robot_spec
    from mosaic.data.writers import write_native_trial
    from mosaic.io import write_json

    rng = np.random.default_rng(seed)
    objects = {f"{c}_{i + 1}": c for c in ROBOT_CATEGORIES for i in range(4)}
    colour = {f"{c}_{i + 1}": PALETTE[(k + i) % 4] for k, c in enumerate(ROBOT_CATEGORIES) for i in range(4)}
    spec = robot_spec(objects, list(range(1, trials + 1)), MeanColour.id)
    spec["name"] = "colour-robot"
    for o, c in objects.items():
        _, weight, friction = ROBOT_CATEGORIES[c]
        spec["objects"][o]["properties"]["Color"] = [colour[o]]
        for k in range(1, trials + 1):
            seconds = float(rng.uniform(1.6, 2.4))
            base = np.clip(np.array(_RGB[colour[o]]) + rng.normal(0, 8, 3), 0, 255)
            frames = np.clip(base[None, None, None] + rng.normal(0, 12, (int(seconds * 30), 24, 32, 3)), 0, 255)
            write_native_trial(trial_file(out, "squeeze", o, k), {
                "camera": frames.astype(np.uint8), "wrench": _wrench(rng, seconds, 100.0, weight, friction, False)})
            write_native_trial(trial_file(out, "slide", o, k),
                               {"wrench": _wrench(rng, seconds, 100.0, weight, friction, True)})
    write_json(out / METADATA, spec)
    return out


def datasets(work: Path, names: list[str]) -> dict[str, Path]:
    from mosaic.data.synthetic.robot import write_robot_dataset

    sys.path.insert(0, str(ROOT / "tests" / "robot"))
    import second_robot

    makers = {"example-robot": lambda d: write_robot_dataset(d, vision_encoder=MeanColour.id),
              "second-robot": lambda d: second_robot.write_second_robot(d, MeanColour.id, Bands.id),
              "colour-robot": write_colour_robot}
    return {n: makers[n](work / n / "data") for n in names}


def train(name: str, data: Path, work: Path) -> str:
    cfg = mosaic.RunConfig(
        out=str(work / name / "run"), fusions=["attention"],
        dataset=mosaic.DatasetConfig(layout="native", root=str(data), cache_dir=str(work / name / "cache")),
        train=mosaic.TrainConfig(epochs=25, batch_size=32, n_descriptions=5,
                                 model=mosaic.ModelConfig(dim=32, hidden=64, fusion_options={"heads": 2},
                                                          encoder_options={"wrench": {"width": 8}})),
        probes=["linear"], command_seeds=3, commands_per_fold=10)
    run = mosaic.train(cfg, progress=False)
    train_calibration(run.root, progress=False)
    return str(run.root)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--work", help="where the robots are written and trained (default: a temporary folder)")
    ap.add_argument("--robots", default="example-robot,second-robot,colour-robot")
    args = ap.parse_args()
    _register()
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_perceive_"))
    rows = []
    for name, data in datasets(work, args.robots.split(",")).items():
        run = train(name, data, work)
        from mosaic.rundir import RunDir

        behaviors = RunDir(run).catalog().behavior_names
        for scorer in ("sum", "calibrated"):
            for cond in ["all", *behaviors]:
                for r in evaluate_fetch(run, condition=cond, scorer=scorer):
                    if r["level"].startswith("L5/") and r["method"] != "text-reference":
                        rows.append({"robot": name, "scorer": scorer, "behaviors": cond, "wording": r["wording"],
                                     "level": r["level"], "target": r["target"], "interval95": r["interval95"]})
    Path(args.out + ".json").write_text(json.dumps(rows, indent=1))
    with open(args.out + ".csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(f"{r['robot']:14s} {r['scorer']:10s} {r['behaviors']:8s} {r['wording']:10s} {r['level']:16s} "
              f"{r['target']:6.1f}")


if __name__ == "__main__":
    main()
