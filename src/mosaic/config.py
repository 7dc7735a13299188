"""Every configuration of a run, typed and in one place; saved as ``RUN/config.json`` and loaded
back.

``RunConfig`` holds a ``DatasetConfig`` (what to read and how to turn it into model inputs), a
``TrainConfig`` (with its ``ModelConfig``), a ``ProbeConfig`` and a ``ComputeConfig`` (where it
runs: device, engine; never what it computes, so a run trained on one machine resumes on another).

Each option is defined once, by its field: :func:`opt` puts its default, help text, range or choices
and command line flag in the field's metadata. :meth:`RunConfig.validate` checks every option from
that metadata, and ``mosaic.cli.options`` generates the flags and their help from it. Unknown keys
are refused wherever a config is read, so a typo or a file from another version is an error, not a
silently ignored setting.

A run's settings are applied in this order, each over the one before: the dataclasses' defaults (and
the command's own, e.g. ``mosaic train`` trains one fusion), then a preset (``--paper``:
``mosaic/presets/paper.yaml``, :func:`with_preset`), then a config file (``--config FILE``, YAML or
JSON, a bare config or a run's ``config.json``: :func:`with_file`), then the command line's flags,
``--set PATH=VALUE`` last (:func:`with_overrides`, dotted paths such as ``{"train.epochs": 5}``).
"""

from __future__ import annotations

import copy
import dataclasses
import re
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# re-exported: callers find every config name here
from mosaic.fields import (  # noqa: F401
    ConfigError,
    Options,
    field_default,
    from_dict,
    opt,
    option_fields,
    option_type,
)


@dataclass
class ModelConfig(Options):
    """Architecture of one MOSAIC model: per-modality encoders -> fusion -> MLP head."""

    # upper bounds here and below: a typo of a few digits is an error naming the option, not a
    # MemoryError
    dim: int = opt(128, help="token dimension D of every modality encoder (at most 4096: the paper's is 512)", low=1,
                   high=4096, flag="--dim")
    fusion: str = opt("attention", help="the fusion (each of RunConfig.fusions trains its own)", registry="FUSIONS")
    fusion_options: dict[str, Any] = opt({}, help="passed to the fusion, e.g. {heads: 8}")
    hidden: int = opt(256, help="width of the MLP head after the fusion (at most 16384)", low=1, high=16384)
    dropout: float = opt(0.1, help="dropout of the head (and of the mlp modality encoders)", low=0.0, high=0.99)
    encoders: dict[str, str] = opt({}, help="modality -> encoder name ({}: chosen by input shape)", keys={
        "--haptic-encoder": ("haptic", str, "trainable encoder of the raw haptic signal, e.g. resnet18")})
    encoder_options: dict[str, dict] = opt({}, help="per modality, e.g. {haptic: {width: 16}}", keys={
        "--haptic-width": ("haptic.width", int, "base channels of the haptic ResNet-18")})
    modality_dropout: float = opt(0.0, help="chance a sample's modality token is zeroed in training (one is "
                                  "always kept)", low=0.0, high=0.99)
    input_noise: float = opt(0.0, help="std of Gaussian noise added to the standardised inputs in training",
                             low=0.0)


@dataclass
class TrainConfig(Options):
    """How one MOSAIC model per (fold, behavior) is trained."""

    model: ModelConfig = opt(ModelConfig, help="the architecture")
    epochs: int = opt(22, help="passes over the training rows (fewer with early stopping)", low=1, flag="--epochs")
    batch_size: int = opt(128, help="samples per contrastive batch (the negatives of each other)", low=1,
                          flag="--batch-size")
    lr: float = opt(3e-3, help="AdamW learning rate", low=1e-12, high=10.0, flag="--lr")
    weight_decay: float = opt(1e-2, help="AdamW weight decay (not on the temperature)", low=0.0)
    lr_schedule: str = opt("constant", help="learning-rate schedule", registry="LR_SCHEDULES", flag="--lr-schedule")
    loss: str = opt("multi-positive", help="contrastive loss (the paper's: infonce)", registry="LOSSES",
                    flag="--loss")
    init_temperature: float = opt(0.07, help="initial temperature of the learnable logit scale", low=1e-4,
                                  high=100.0)
    descriptions_recipe: str = opt("factored-cat2", help="training texts (the paper's: paper)",
                                   registry="DESCRIPTION_RECIPES", flag="--descriptions-recipe")
    n_descriptions: int = opt(20, help="descriptions per (object, behavior) sampled from in training (at most "
                              "1000: the paper's is 100)", low=1, high=1000, flag="--descriptions")
    # 4 training objects per category in a CY101 fold: at most 3 held out, so one or more is fitted
    holdout_per_category: int = opt(0, help="training objects per category held out for early stopping (0: none)",
                                    low=0, high=3, flag="--holdout")
    patience: int = opt(10, help="epochs without a better holdout loss before stopping", low=1)
    seed: int = opt(0, help="seed of training, probes and fetch commands", low=0, high=2**32 - 1, flag="--seed")
    text_encoder: str = opt("minilm", help="text encoder of the descriptions and commands",
                            registry="TEXT_ENCODERS", flag="--text-encoder")
    text_encoder_options: dict[str, Any] = opt({}, help="passed to the text encoder", keys={
        "--text-encoder-path": ("path", str, "model folder of the text encoder (any local sentence-transformers "
                                "model with --text-encoder sentence-transformers)")})
    stack_behaviors: bool = opt(True, help="train behaviors of equal input shapes in one vectorised unit (on a CPU "
                                "in units of at most mosaic.training.units.CPU_UNIT_MEMBERS members)")
    threads: int = opt(0, help="torch threads for training (0: one on a CPU, torch's default on a GPU)", low=0,
                       high=1024, flag="--threads")

    @classmethod
    def paper(cls) -> TrainConfig:
        """The paper's training settings (the ``paper`` preset's)."""
        return RunConfig.paper("").train

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        return from_dict(cls, d, "train")


#: the probes ``ProbeConfig.kind`` and ``RunConfig.probes`` take
PROBE_KINDS = ("mlp", "linear")
#: how category recognition's "all" weighs the behaviors it combines (``ProbeConfig.combine``)
COMBINE_RULES = ("reliability", "train-accuracy")
#: what a category probe reads of each trial (``ProbeConfig.features``): the fused vector before the
#: model's head projects it into the text space, or the unified representation itself (the paper's)
PROBE_FEATURES = ("fused", "unified")


@dataclass
class ProbeConfig(Options):
    """Category-recognition probe. ``mlp`` is the paper's (Linear(d, 256), ReLU, Linear(256,
    classes); Adam), ``linear`` a true linear probe."""

    kind: str = opt("mlp", help="the probe", choices=PROBE_KINDS)
    hidden: int = opt(256, help="hidden width of the mlp probe", low=1)
    epochs: int = opt(15, help="passes over the training rows", low=1)
    lr: float = opt(1e-3, help="Adam learning rate", low=1e-12, high=10.0)
    batch_size: int = opt(32, help="rows per step", low=1)
    weight_decay: float = opt(0.0, help="Adam weight decay", low=0.0)
    seed: int = opt(0, help="initialisation and batch order", low=0, high=2**32 - 1, flag="--seed")
    combine: str = opt("reliability", choices=COMBINE_RULES, flag="--combine", help=(
        "how category recognition's 'all' weighs the behaviors (mosaic.tasks.reliability): reliability (estimated "
        "from each behavior's inputs on the training objects) or train-accuracy (the paper's: the probes' training "
        "accuracy)"))
    reliability_power: float = opt(4.0, help="power of the reliabilities 'all' weighs by", low=0.0, high=64.0)
    features: str = opt("fused", choices=PROBE_FEATURES, flag="--probe-features", help=(
        "what the category probes read: fused (the fused vector before the head that projects it into the text "
        "space) or unified (the paper's: the unified representation)"))

    @classmethod
    def paper(cls) -> ProbeConfig:
        """The paper's probe settings (the ``paper`` preset's)."""
        return RunConfig.paper("").probe


@dataclass
class DatasetConfig(Options):
    """What to read and how raw recordings become model inputs (the extraction options enter cache
    keys)."""

    layout: str = opt("features", help="input layout: features (CY101 hand-crafted), binary (MOSAIC .bin), native, "
                      "raw, hdf5, rosbag, or a plugin's", registry="LAYOUTS", flag="--dataset")
    root: str | None = opt(None, help="data directory", path=True, flag="--data",
                           shown="$MOSAIC_DATA, else the per-user data folder")
    vision_encoder: str = opt("efficientnet-lite0", help="frozen image encoder of raw layouts",
                              registry="FROZEN_ENCODERS", flag="--vision-encoder")
    audio_encoder: str = opt("aisfx", help="frozen audio encoder of raw layouts", registry="FROZEN_ENCODERS",
                             flag="--audio-encoder")
    vision_options: dict[str, Any] = opt({}, help="passed to the image encoder, e.g. {path: DIR}")
    audio_options: dict[str, Any] = opt({}, help="passed to the audio encoder")
    vision_params: dict[str, Any] = opt({}, help="passed to the image encoder's preprocess")
    audio_params: dict[str, Any] = opt({}, help="passed to the audio encoder's preprocess")
    antialias: bool = opt(True, help="low-pass before resampling recordings in time")
    batch_size: int = opt(64, help="frames per frozen-encoder batch (clips: a quarter of it)", low=1)
    cache_dir: str | None = opt(None, help="frozen-feature cache", path=True, shown="$MOSAIC_CACHE/features")
    transforms: dict[str, str] | None = opt(
        None, help="per-row input transforms before standardisation (mosaic.registry.INPUT_TRANSFORMS), e.g. "
        "color=hellinger; none: raw inputs", flag="--transforms", parse="transforms", metavar="MOD=NAME,...|none",
        shown="the layout's; features: color=colour-marginals", must="map modality names to transform names")
    modalities: list[str] | None = opt(None, help="use only these modalities where a behavior has them, e.g. "
                                       "surf,audio (a modality ablation)", flag="--modalities", metavar="MOD,...",
                                       shown="all")


#: the engines ``ComputeConfig.engine`` takes
ENGINES = ("local", "ray")
#: what ``ComputeConfig.device`` takes (``meta``, shapes without values, is for tests)
DEVICE_PATTERN = re.compile(r"^(auto|cpu|mps|meta|cuda(:\d+)?)$")


def check_device(name: str) -> str:
    """``name`` if it is a device mosaic accepts, else a ``ValueError`` listing the accepted
    forms."""
    if not isinstance(name, str) or not DEVICE_PATTERN.match(name):
        raise ValueError(f"unknown device {name!r}; use auto, cpu, cuda, cuda:N or mps")
    return name


@dataclass
class ComputeConfig(Options):
    """Where a run's work executes; results on CPU are the same whatever is chosen here."""

    device: str = opt("auto", help="where training, probes and frozen encoders run (auto: a GPU when present)",
                      flag="--device", parse="device", metavar="auto|cpu|cuda|cuda:N|mps")
    half: bool = opt(False, help="frozen-encoder extraction in float16 on a CUDA GPU (training stays float32)",
                     flag="--half")
    engine: str = opt("local", help="local (this machine) or ray: units as Ray tasks (pip install "
                      "'mosaic-multisensory[ray]')", choices=ENGINES, flag="--engine")
    workers: int = opt(0, help="local engine: processes training units (and extracting behaviors) side by side (0: "
                       "one per core on a CPU, one on a GPU from the CLI; from Python: 1); at most one per usable "
                       "core and per GiB of available memory (mosaic.engines.worker_cap), a capped number said on "
                       "stderr", low=0, high=1024, flag="--workers")
    ray_address: str | None = opt(None, help="Ray cluster for --engine ray", flag="--ray-address",
                                  shown="$RAY_ADDRESS, else a local Ray started here")
    allow_download: bool = opt(False, help="let encoders named by Hub id (hf:org/name) download weights the "
                               "Hugging Face cache lacks (weights are identified by their hash either way)",
                               flag="--allow-download")
    hub_cache: str | None = opt(None, help="the Hugging Face cache the hf: encoders read (and download into)",
                                path=True, flag="--hub-cache", shown="huggingface_hub's default")
    malloc: str = opt("retain", help="while frozen encoders run: retain (keep freed blocks up to 32 MiB, and up to 1 "
                      "GiB of free heap, in the process: a CPU forward stops page-faulting its activations in "
                      "again; glibc only) or system (the C library's default)", choices=("retain", "system"),
                      flag="--malloc")

    def __post_init__(self) -> None:  # checked when built: a ComputeConfig travels to workers on its own
        check_device(self.device)
        if self.engine not in ENGINES:
            raise ValueError(f"unknown engine {self.engine!r}; use {' or '.join(ENGINES)}")


_ALL = "all of the dataset's"


@dataclass
class RunConfig(Options):
    """Everything a run depends on; saved as ``config.json`` in the run directory."""

    out: str = opt(help="the run directory", path=True)
    dataset: DatasetConfig = opt(DatasetConfig, help="the input data")
    fusions: list[str] = opt(["attention", "concat"], help="the fusions, one method each", registry="FUSIONS",
                             flag="--fusion", metavar="FUSION,...")
    # None, "all", "0,2" or [0, 2]; resolved against the dataset's folds (catalog.resolve_folds)
    # when training
    folds: list[int] | str | None = opt(None, help="object folds to train, e.g. 0,1", flag="--folds", shown=_ALL)
    # None, "all", "interactive", "b1,b2" or a list (catalog.resolve_behaviors)
    behaviors: list[str] | str | None = opt(None, help="one model per (fold, behavior): behaviors of the dataset, "
                                            "comma-separated, or interactive", flag="--behaviors", shown=_ALL)
    train: TrainConfig = opt(TrainConfig, help="training of every model")
    probe: ProbeConfig = opt(ProbeConfig, help="category-recognition probe settings")
    probes: list[str] = opt(["mlp", "linear"], help="probe kinds evaluated", choices=PROBE_KINDS)
    fetch_seed: int = opt(0, help="seeds the generated fetch commands and the trial drawn per candidate", low=0,
                          high=2**32 - 1, flag="--seed")
    commands_per_fold: int = opt(20, help="generated fetch commands per fold and level (at most 10000)", low=1,
                                 high=10000, flag="--commands-per-fold")
    command_seeds: int = opt(3, help="generated command sets (seeds fetch_seed, fetch_seed + 1, ...), for "
                             "intervals over folds x seeds (1..100)", low=1, high=100, flag="--command-seeds")
    fetch_centre: bool = opt(True, help="score fetch after removing the mean training target and generic-command "
                             "embedding", flag="--centre")
    fetch_scorer: str = opt("sum", help="how fetch scores a candidate: sum (Algorithm 2: the sum of every behavior's "
                            "cosine) or calibrated (a posterior from per-behavior likelihoods fitted on cross-fitted "
                            "training objects, RUN/calibration)", choices=("sum", "calibrated"), flag="--scorer")
    calibration_repeats: int = opt(1, help="calibration models per fold for the calibrated scorer, each holding out "
                                   "another training object per category (more calibration objects for a small "
                                   "dataset)", low=1, high=10, flag="--calibration-repeats")
    policy: str = opt("all", help="which interactions fetch and category recognition perform: all (every behavior "
                      "on every candidate / object) or active (the largest expected information gain next, until "
                      "--confidence, --budget or --budget-share; fetch: the calibrated scorer)",
                      choices=("all", "active"), flag="--policy")
    budget: int = opt(0, help="active fetch: most interactions per command (0: no count)", low=0,
                      high=100000, flag="--budget")
    # the cost asked of active fetch: a third of Algorithm 2's interactions
    budget_share: float = opt(1 / 3, help="active fetch: most interactions per command, as a share of "
                              "every interaction there is (Algorithm 2's count; 1: no cap)", low=0.001, high=1.0,
                              flag="--budget-share")
    confidence: float = opt(0.9, help="active policy: stop once the top posterior reaches it", low=0.0,
                            high=1.0, flag="--confidence")
    # chosen on CY101's validation folds (--validation 1) among confidence 0.85-0.95 x min_gain 0.0025-0.04
    min_gain: float = opt(0.01, help="active fetch: also stop once no interaction is expected to raise the "
                          "top posterior by more than this", low=0.0, high=1.0, flag="--min-gain")
    text_cache: str | None = opt(None, help="text-embedding cache folder", path=True, shown="$MOSAIC_CACHE/text")
    compute: ComputeConfig = opt(ComputeConfig, help="device and engine (not part of the results)")
    all_objects: bool = opt(False, help="train on every object (one fold, no test objects): a model to deploy")
    # how many a category can hold out depends on the dataset's folds (checked when training)
    validation: int = opt(0, help="validation folds: each fold trains without N of its training objects per "
                          "category and is evaluated on them, never on its test objects (to choose settings; no "
                          "baseline, no paper columns)", low=0, flag="--validation", metavar="N")
    log: list[str] = opt([], help="live trackers of the training and results, each KIND[:WHERE]: tensorboard[:DIR], "
                         "wandb[:DIR] (offline), mlflow[:URI] (default under RUN/logs; pip install "
                         "'mosaic-multisensory[tracking]'); repeatable", flag="--log", metavar="KIND[:WHERE]",
                         repeat=True, shown="none")

    @classmethod
    def paper(cls, out: str) -> RunConfig:
        """The paper's training and probe settings, fetch scored without centring (the ``paper``
        preset)."""
        return with_preset(cls(out=out), "paper")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RunConfig:
        return from_dict(cls, d, "").validate()

    def paper_comparable(self) -> bool:
        """Whether the paper's CY101 numbers compare with this run's: the real features, on the test
        folds."""
        return self.not_paper_comparable_because() is None

    def not_paper_comparable_because(self) -> str | None:
        """Why the paper's numbers do not compare with this run's, as "This run ..." ends (None:
        they do)."""
        if self.validation:
            return (f"is evaluated on validation folds ({self.validation} held-out training object(s) per category "
                    "in each fold), never on the test objects")
        if self.dataset.modalities is not None:
            return f"uses only the modalities {', '.join(self.dataset.modalities)}"
        if self.dataset.layout != "features" or self.all_objects:
            return "is not on the real CY101 features"
        return None

    def validate(self, where: str = "") -> RunConfig:
        """``self`` if every option is of its type and in its range, else ConfigError naming the
        option.

        The one place options are checked: every config built from flags or read from a file passes
        here, and ``train_run`` checks a config built in code. Names from a registry are checked
        where they are used; behaviors and folds against the dataset's, when training."""
        super().validate(where)
        _check_run(self)
        return self


def _check_names(name: str, value: list) -> None:
    if not value or any(isinstance(v, str) and not v for v in value):
        raise ConfigError(f"{name} must be a non-empty list of names, got {value!r:.60}")
    if len(set(value)) != len(value):
        raise ConfigError(f"{name} lists an entry twice: {value}")


def _spec_items(spec: str | list) -> list:
    """The entries of a behaviors or folds option: ``"tap, push"`` -> ``["tap", "push"]``; a list as
    it is."""
    return [s.strip() for s in spec.split(",") if s.strip()] if isinstance(spec, str) else spec


def _check_run(cfg: RunConfig) -> None:
    if isinstance(cfg.behaviors, list) or cfg.behaviors not in (None, "all", "interactive"):
        _check_names("behaviors", _spec_items(cfg.behaviors))
    if cfg.folds is not None and cfg.folds != "all":
        folds = _spec_items(cfg.folds)
        bad = [k for k in folds if not (isinstance(k, int) or str(k).isdigit()) or int(k) < 0]
        if bad:
            raise ConfigError(f"folds: {bad[0]!r:.40} is not a fold index (0, 1, 2, ...)")
        _check_names("folds", [int(k) for k in folds])
    _check_names("fusions", cfg.fusions)
    _check_names("probes", cfg.probes)
    if cfg.dataset.modalities is not None:
        _check_names("dataset.modalities", cfg.dataset.modalities)
    if cfg.validation and cfg.all_objects:
        raise ConfigError("validation and all_objects exclude each other: validation folds hold out training "
                          "objects of the dataset's folds, all_objects trains on every object")


def with_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """A copy of ``cfg`` with dotted-path settings applied: ``{"train.model.dim": 64, "out":
    "RUN"}``; a path may go on into a mapping option (``train.model.encoders.haptic``), whose other
    keys stay."""
    d = cfg.to_dict()
    for path, value in overrides.items():
        option_type(RunConfig, path)  # an unknown option is an error naming it
        *parents, leaf = path.split(".")
        node = d
        for p in parents:
            if node.get(p) is None:
                node[p] = {}
            if not isinstance(node[p], dict):
                raise ValueError(f"unknown option {path} ({p} is not a mapping)")
            node = node[p]
        node[leaf] = copy.deepcopy(value)
    return RunConfig.from_dict(d)


def _merged(cls: type, base: dict, doc: dict) -> dict:
    """``base`` (a config as a dict) with the options ``doc`` names replaced, nested configs merged
    key by key."""
    hints = typing.get_type_hints(cls)
    out = dict(base)
    for k, v in doc.items():
        nested = dataclasses.is_dataclass(hints.get(k)) and isinstance(v, dict) and isinstance(base.get(k), dict)
        out[k] = _merged(hints[k], base[k], v) if nested else v
    return out


def with_doc(cfg: RunConfig, doc: Any, where: str = "config") -> RunConfig:
    """``cfg`` with the options a (partial) config document names replaced; the others stay."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(doc).__name__}")
    return RunConfig.from_dict(_merged(RunConfig, cfg.to_dict(), doc))


def read_config_file(path: str | Path) -> dict:
    """The config document in a YAML or JSON file: a bare config, or a run's ``config.json``'s
    ``config``."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"config file {p} does not exist")
    from mosaic.io import DocumentError, read_document

    try:  # bounded: an alias bomb or a deeply nested file is refused, never expanded
        doc = read_document(p)
    except (DocumentError, OSError) as e:  # any parse error means the same to the user: the file is not a config
        raise ValueError(f"cannot parse config file {p}: {e}") from e
    if isinstance(doc, dict) and isinstance(doc.get("config"), dict):
        doc = doc["config"]
    if not isinstance(doc, dict):
        raise ValueError(f"{p}: expected a mapping, got {type(doc).__name__}")
    return doc


def with_file(cfg: RunConfig, path: str | Path) -> RunConfig:
    """``cfg`` with the options the config file at ``path`` names (``--config FILE``)."""
    doc = read_config_file(path)
    try:
        return with_doc(cfg, doc)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e


def load_config(path: str | Path) -> RunConfig:
    """A ``RunConfig`` from YAML or JSON: a bare config over the defaults, or a run's
    ``config.json``."""
    return with_file(RunConfig(out=""), path)


def preset(name: str) -> dict:
    """The preset ``name`` shipped in ``mosaic/presets/`` (``paper``: the paper's settings), as a
    config document."""
    from importlib import resources

    import yaml

    file = resources.files("mosaic.presets") / f"{name}.yaml"
    if not file.is_file():
        raise ValueError(f"unknown preset {name!r}")
    return yaml.safe_load(file.read_text())


def with_preset(cfg: RunConfig, name: str) -> RunConfig:
    """``cfg`` with the options the preset ``name`` names (``--paper``: ``with_preset(cfg,
    "paper")``)."""
    return with_doc(cfg, preset(name), f"preset {name}")
