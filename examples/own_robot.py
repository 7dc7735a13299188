"""Bring your own robot: a small synthetic robot that is not CY101, trained, evaluated, exported,
reloaded in a new process and asked to fetch.

    python examples/own_robot.py --out /tmp/own-robot

The robot squeezes and slides objects with a 30 fps camera and a 6-axis force/torque wrist sensor at
100 Hz; 4 categories x 3 objects; property types Color, Weight and Friction. Its camera frames go
through a tiny frozen encoder registered below (mean and spread of each colour channel), so the
example needs no downloaded weights. """

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

import mosaic
from mosaic.registry import FROZEN_ENCODERS


class MeanColour:
    """A frozen image encoder without weights: per frame, the mean and std of each colour
    channel."""

    id, modality, dim, weights_hash = "example-mean-colour", "vision", 6, "none"

    def preprocess(self, frames):
        return np.asarray(frames, np.float32) / 255.0

    def encode(self, batch):
        return np.concatenate([batch.mean(axis=(1, 2)), batch.std(axis=(1, 2))], axis=1).astype(np.float32)


if "example-mean-colour" not in FROZEN_ENCODERS.names():
    FROZEN_ENCODERS.register("example-mean-colour", MeanColour)


def build_and_train(out: Path) -> Path:
    from mosaic.data.synthetic.robot import write_robot_dataset

    data = write_robot_dataset(out / "data", vision_encoder="example-mean-colour")
    cfg = mosaic.RunConfig(
        out=str(out / "run"), dataset=mosaic.DatasetConfig(layout="native", root=str(data),
                                                           cache_dir=str(out / "cache")),
        train=mosaic.TrainConfig(epochs=25, batch_size=32, n_descriptions=5,
                                 model=mosaic.ModelConfig(dim=32, hidden=64, fusion_options={"heads": 2},
                                                          encoder_options={"wrench": {"width": 8}})),
        probes=["linear"], command_seeds=1, commands_per_fold=10)
    run = mosaic.train(cfg, progress=False)
    category = {(r["method"], r["behavior"]): r["mean"] for r in mosaic.evaluate_category(run.root)}
    fetch = {(r["method"], r["condition"], r["level"]): r["target"] for r in mosaic.evaluate_fetch(run.root)
             if r["wording"] == "original"}
    for method in ("mosaic", "mosaic-w/o-sa"):
        print(f"{method}: category (all behaviors) {category[(method, 'all')]:.1f}% (chance 25%); fetch L1 "
              f"{fetch[(method, 'interactive', 'L1')]:.1f}% (chance 50%)")
        assert category[(method, "all")] > 50 and fetch[(method, "interactive", "L1")] > 60
    return mosaic.export_model(run.root, out / "model", method="mosaic", fold=0)


def reload_and_fetch(bundle: Path, trials: Path) -> None:
    """What a user does with a shared model: load it, embed recorded trials, rank them for a
    command."""
    model = mosaic.load_model(bundle)
    ranking = mosaic.fetch("bring an object that is heavy and slippery", model.embed(trials), model)
    for r in ranking[:3]:
        print(f"  {r['object']}: {r['total']:+.3f} {r['behaviors']}")
    assert model.catalog.category_of(ranking[0]["object"]) in ("mug", "brick", "marble"), ranking[0]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--reload", type=Path, help=argparse.SUPPRESS)  # the new process's part
    p.add_argument("--trials", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.reload:
        reload_and_fetch(args.reload, args.trials)
        return 0
    bundle = build_and_train(args.out)
    print(f"exported to {bundle}; reloading in a new process")
    subprocess.run([sys.executable, __file__, "--out", str(args.out), "--reload", str(bundle),
                    "--trials", str(args.out / "data")], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
