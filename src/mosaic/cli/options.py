"""Arguments shared by the commands that make a run, and the one path from them to a ``RunConfig``.

A run's settings come from, in order: the command's defaults (or ``--paper``), then ``--config FILE`` (YAML
or JSON; a run's own ``config.json`` works and reproduces that run), then every flag given on the command line.
Flags default to ``None`` so that only the ones given override the config.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from mosaic.config import (
    COMBINE_RULES,
    ENGINES,
    PROBE_FEATURES,
    ProbeConfig,
    RunConfig,
    TrainConfig,
    check_device,
    load_config,
    with_overrides,
)
from mosaic.registry import (
    DESCRIPTION_RECIPES,
    FROZEN_ENCODERS,
    FUSIONS,
    INPUT_TRANSFORMS,
    LAYOUTS,
    LOSSES,
    LR_SCHEDULES,
    TEXT_ENCODERS,
)

#: argparse destination -> the config fields it sets (and how its text becomes a value)
FLAGS: dict[str, tuple[list[str], Any]] = {
    "data": (["dataset.root"], str),
    "dataset": (["dataset.layout"], str),
    "vision_encoder": (["dataset.vision_encoder"], str),
    "transforms": (["dataset.transforms"], lambda v: v),  # parsed by parse_transforms already
    "audio_encoder": (["dataset.audio_encoder"], str),
    "modalities": (["dataset.modalities"], lambda v: [m.strip() for m in v.split(",") if m.strip()]),
    "fusion": (["fusions"], lambda f: [f]),
    "folds": (["folds"], lambda v: [int(x) for x in v.split(",") if x.strip()]),
    "behaviors": (["behaviors"], lambda v: [x.strip() for x in v.split(",") if x.strip()]),
    "text_encoder": (["train.text_encoder"], str),
    "text_encoder_path": (["train.text_encoder_options"], lambda p: {"path": p}),
    "epochs": (["train.epochs"], int),
    "batch_size": (["train.batch_size"], int),
    "lr": (["train.lr"], float),
    "lr_schedule": (["train.lr_schedule"], str),
    "dim": (["train.model.dim"], int),
    "loss": (["train.loss"], str),
    "descriptions": (["train.n_descriptions"], int),
    "descriptions_recipe": (["train.descriptions_recipe"], str),
    "holdout": (["train.holdout_per_category"], int),
    "validation": (["validation"], int),
    "combine": (["probe.combine"], str),
    "probe_features": (["probe.features"], str),
    "threads": (["train.threads"], int),
    "commands_per_fold": (["commands_per_fold"], int),
    "command_seeds": (["command_seeds"], int),
    "centre": (["fetch_centre"], bool),
    "seed": (["train.seed", "probe.seed", "fetch_seed"], int),
    "device": (["compute.device"], str),
    "half": (["compute.half"], bool),
    "engine": (["compute.engine"], str),
    "ray_address": (["compute.ray_address"], str),
    "workers": (["compute.workers"], int),
}


def parse_transforms(spec: str) -> dict[str, str]:
    """``"color=hellinger,surf=l1"`` -> ``{"color": "hellinger", "surf": "l1"}``; ``"none"`` -> ``{}``."""
    if spec.strip() == "none":
        return {}
    out = {}
    for item in filter(None, (x.strip() for x in spec.split(","))):
        modality, sep, name = item.partition("=")
        if not sep or not modality.strip() or name.strip() not in INPUT_TRANSFORMS:
            raise argparse.ArgumentTypeError(
                f"{item!r}: expected MODALITY=TRANSFORM with a transform in {', '.join(INPUT_TRANSFORMS.names())}")
        out[modality.strip()] = name.strip()
    return out


def add_dataset_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", help="data directory (default: $MOSAIC_DATA or the per-user cache)")
    p.add_argument("--dataset", choices=LAYOUTS.names(),
                   help="input layout: features (CY101 hand-crafted, default), binary (MOSAIC .bin), native, raw")
    p.add_argument("--vision-encoder", choices=FROZEN_ENCODERS.names(),
                   help="frozen image encoder for raw layouts (default efficientnet-lite0)")
    p.add_argument("--audio-encoder", choices=FROZEN_ENCODERS.names(),
                   help="frozen audio encoder for raw layouts (default aisfx)")
    p.add_argument("--transforms", type=parse_transforms, metavar="MOD=NAME,...|none",
                   help="per-row input transforms before standardisation, e.g. color=hellinger (default: the "
                        "layout's; features: color=colour-marginals; none: raw inputs)")
    p.add_argument("--modalities", metavar="MOD,...",
                   help="use only these modalities where a behavior has them, e.g. surf,audio (a modality "
                        "ablation; default all)")
    p.add_argument("--haptic-encoder", help="trainable encoder of raw torques (default resnet18)")
    p.add_argument("--haptic-width", type=int, help="base channels of the haptic ResNet-18 (default 64)")


def add_train_args(p: argparse.ArgumentParser, fusion: bool) -> None:
    p.add_argument("--config", help="a run config (YAML or JSON, e.g. RUN/config.json); flags override it")
    if fusion:
        p.add_argument("--fusion", choices=FUSIONS.names(), help="default attention")
    p.add_argument("--folds", help="e.g. 0,1 (default all 5)")
    p.add_argument("--behaviors", help="e.g. tap,push; 'interactive'; default all 10")
    p.add_argument("--text-encoder", choices=TEXT_ENCODERS.names(), help="default minilm (offline)")
    p.add_argument("--text-encoder-path", help="model folder of the text encoder (any local sentence-transformers "
                                               "model with --text-encoder sentence-transformers)")
    p.add_argument("--epochs", type=int)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--lr-schedule", choices=LR_SCHEDULES.names(), help="learning-rate schedule (default constant)")
    p.add_argument("--dim", type=int, help="token dimension D")
    p.add_argument("--loss", choices=LOSSES.names())
    p.add_argument("--descriptions", type=int, help="descriptions per (object, behavior)")
    p.add_argument("--descriptions-recipe", choices=DESCRIPTION_RECIPES.names(),
                   help="training texts (default factored-cat2; --paper: paper)")
    p.add_argument("--holdout", type=int, help="training objects per category held out for early stopping")
    p.add_argument("--validation", type=int, metavar="N",
                   help="validation folds: each fold trains without N of its training objects per category and is "
                        "evaluated on them, never on its test objects (to choose settings; no baseline, no paper "
                        "columns)")
    p.add_argument("--threads", type=int, help="torch threads for training (default 0: torch's default, every core)")
    add_probe_args(p)
    p.add_argument("--paper", action="store_true",
                   help="the paper's settings (Adam 1e-4, batch 10, 50 epochs, D=512, InfoNCE, paper descriptions, "
                        "fetch without centring)")
    add_fetch_args(p)
    p.add_argument("--seed", type=int, help="seed of training, probes and fetch commands (default 0)")
    add_compute_args(p)


def add_probe_args(p: argparse.ArgumentParser) -> None:
    """How category recognition probes: ``--probe-features`` and ``--combine`` (config ``probe.*``)."""
    p.add_argument("--probe-features", choices=PROBE_FEATURES,
                   help="what the category probes read: fused (default: the fused vector before the head that "
                        "projects it into the text space) or unified (--paper: the unified representation)")
    p.add_argument("--combine", choices=COMBINE_RULES,
                   help="how category recognition's 'all' weighs the behaviors: reliability (default: estimated "
                        "from each behavior's inputs on the training objects) or train-accuracy (--paper: the "
                        "probes' training accuracy)")


def add_compute_args(p: argparse.ArgumentParser) -> None:
    """Where the work runs: ``--device``, ``--half``, ``--engine``, ``--ray-address``, ``--workers`` (config
    ``compute.*``)."""
    p.add_argument("--device", type=check_device, metavar="auto|cpu|cuda|cuda:N|mps",
                   help="where training, probes and frozen encoders run (default auto: a GPU when present)")
    p.add_argument("--half", action="store_true", default=None,
                   help="frozen-encoder extraction in float16 on a CUDA GPU (training stays float32)")
    p.add_argument("--engine", choices=ENGINES, help="local (default) or ray: units as Ray tasks (pip install "
                   "'mosaic-multisensory[ray]')")
    p.add_argument("--ray-address", help="Ray cluster address for --engine ray (default $RAY_ADDRESS, else local)")
    p.add_argument("--workers", type=int, help="local engine: processes training units (and extracting behaviors) "
                   "side by side (default 0: one per core on a CPU, one on a GPU; from Python: 1)")


def add_fetch_args(p: argparse.ArgumentParser) -> None:
    """How fetch is scored: centring and the number of generated command sets."""
    p.add_argument("--centre", action=argparse.BooleanOptionalAction, default=None,
                   help="score fetch after removing the mean training target and generic-command embedding "
                        "(default on; --paper: off)")
    p.add_argument("--command-seeds", type=int, help="generated command sets, for intervals over folds x seeds "
                                                     "(default 3)")


def run_config_from_args(args: argparse.Namespace, base: RunConfig) -> RunConfig:
    """``base`` (the command's defaults), then ``--paper``, ``--config`` and the flags given, in that order."""
    cfg = load_config(args.config) if getattr(args, "config", None) else base
    overrides: dict[str, Any] = {}
    if getattr(args, "paper", False):
        overrides["train"] = dataclasses.asdict(TrainConfig.paper())
        overrides["probe"] = dataclasses.asdict(ProbeConfig.paper())
        overrides["fetch_centre"] = RunConfig.paper("").fetch_centre
        overrides["dataset.transforms"] = RunConfig.paper("").dataset.transforms
    for dest, (paths, convert) in FLAGS.items():
        value = getattr(args, dest, None)
        if value is not None:
            overrides.update({p: convert(value) for p in paths})
    model = cfg.train.model if "train" not in overrides else TrainConfig.paper().model
    if getattr(args, "haptic_encoder", None):
        overrides["train.model.encoders"] = {**model.encoders, "haptic": args.haptic_encoder}
    if getattr(args, "haptic_width", None):
        overrides["train.model.encoder_options"] = {**model.encoder_options, "haptic": {"width": args.haptic_width}}
    if getattr(args, "out", None):
        overrides["out"] = str(args.out)
    return with_overrides(cfg, overrides)
