"""Every configuration of a run, typed and in one place; saved as ``RUN/config.json`` and loaded back.

``RunConfig`` holds a ``DatasetConfig`` (what to read and how to turn it into model inputs), a ``TrainConfig``
(with its ``ModelConfig``), a ``ProbeConfig`` and a ``ComputeConfig`` (where it runs: device, engine; never what
it computes, so a run trained on one machine resumes on another). Unknown keys are refused wherever a config is
read, so a typo or a file from another version is an error, not a silently ignored setting. ``load_config`` reads
YAML or JSON (a bare config, or a run's ``config.json``); ``with_overrides`` applies dotted-path settings such as
``{"train.epochs": 5}``, which is how the command line's flags reach a config.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mosaic.catalog.folds import N_FOLDS
from mosaic.catalog.names import BEHAVIORS


@dataclass
class ModelConfig:
    """Architecture of one MOSAIC model: per-modality encoders -> fusion -> MLP head."""

    dim: int = 128  # token dimension D of every modality encoder
    fusion: str = "attention"  # a name in mosaic.registry.FUSIONS
    fusion_options: dict[str, Any] = field(default_factory=dict)  # passed to the fusion, e.g. {"heads": 8}
    hidden: int = 256  # width of the MLP head after the fusion
    dropout: float = 0.1  # dropout of the head (and of the ``mlp`` modality encoders)
    encoders: dict[str, str] = field(default_factory=dict)  # modality -> encoder name (default by input shape)
    encoder_options: dict[str, dict] = field(default_factory=dict)  # per modality, e.g. {"haptic": {"width": 16}}
    modality_dropout: float = 0.0  # chance a sample's modality token is zeroed in training (one always kept)
    input_noise: float = 0.0  # std of Gaussian noise added to the (standardised) inputs in training


@dataclass
class TrainConfig:
    """How one MOSAIC model per (fold, behavior) is trained. ``paper()`` gives the paper's settings."""

    model: ModelConfig = field(default_factory=ModelConfig)  # the architecture
    # 22 epochs at lr 3e-3: as good as 40 at 1e-3 on validation folds at 55% of the steps (README, "Less
    # training"); the models are limited by their number of updates times the step size, not by the data seen
    epochs: int = 22  # passes over the training rows (fewer with early stopping)
    batch_size: int = 128  # samples per contrastive batch (the negatives of each other)
    lr: float = 3e-3  # AdamW learning rate
    weight_decay: float = 1e-2  # AdamW weight decay (not on the temperature)
    lr_schedule: str = "constant"  # a name in mosaic.registry.LR_SCHEDULES: "constant" or "cosine"
    loss: str = "multi-positive"  # a name in mosaic.registry.LOSSES: "multi-positive" or "infonce" (the paper's)
    init_temperature: float = 0.07  # initial temperature of the learnable logit scale
    descriptions_recipe: str = "factored-cat2"  # training texts: a name in mosaic.registry.DESCRIPTION_RECIPES
    n_descriptions: int = 20  # descriptions per (object, behavior) sampled from during training
    holdout_per_category: int = 0  # training objects per category held out for early stopping (0: none)
    patience: int = 10  # epochs without a better holdout loss before stopping
    seed: int = 0  # seeds the initialisation, batches and descriptions of every fold
    text_encoder: str = "minilm"  # a name in mosaic.registry.TEXT_ENCODERS
    text_encoder_options: dict[str, Any] = field(default_factory=dict)  # e.g. {"path": DIR} (sentence-transformers)
    # train behaviors of equal input shapes in one vectorised unit (faster; on a CPU cut to units of at most
    # mosaic.pipeline.CPU_UNIT_MEMBERS members, on a GPU whole)
    stack_behaviors: bool = True
    threads: int = 0  # torch threads for training; 0 = torch's default (every core: stacked units are large)

    @classmethod
    def paper(cls) -> TrainConfig:
        """The paper's settings: Adam, lr 1e-4, batch 10, 50 epochs, D=512, standard InfoNCE, its descriptions."""
        return cls(model=ModelConfig(dim=512, hidden=512), epochs=50, batch_size=10, lr=1e-4, weight_decay=0.0,
                   loss="infonce", descriptions_recipe="paper", n_descriptions=100, stack_behaviors=False)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        return from_dict(cls, d, "train")


#: how category recognition's "all" weighs the behaviors it combines (``ProbeConfig.combine``)
COMBINE_RULES = ("reliability", "train-accuracy")
#: what a category probe reads of each trial (``ProbeConfig.features``): the fused vector before the model's head
#: projects it into the text space, or the unified representation itself (the paper's)
PROBE_FEATURES = ("fused", "unified")


@dataclass
class ProbeConfig:
    """Category-recognition probe. ``mlp`` is the paper's (Linear(d, 256), ReLU, Linear(256, classes); Adam,
    lr 1e-4, 50 epochs), ``linear`` a true linear probe."""

    kind: str = "mlp"  # "mlp" or "linear"
    hidden: int = 256  # hidden width of the mlp probe
    # passes over the training rows (15: on validation folds, seeds 0-2, the same accuracy as 25 and 50 within 0.3
    # points on look and all, at 60% and 30% of their arithmetic: benchmarks/bench_seeds.py --validation 1
    # --probe-set epochs=25 --probe-set epochs=15; the paper's, 50)
    epochs: int = 15
    lr: float = 1e-3  # Adam learning rate
    batch_size: int = 32  # rows per step
    weight_decay: float = 0.0  # Adam weight decay
    seed: int = 0  # initialisation and batch order
    # how "all" weighs each behavior's probabilities (mosaic.tasks.reliability): "reliability" (inner
    # cross-validated accuracy of a ridge classifier on the behavior's inputs, training objects only, to the power
    # reliability_power) or "train-accuracy" (the paper's: the probe's training accuracy)
    combine: str = "reliability"
    reliability_power: float = 4.0
    # what the probe reads (PROBE_FEATURES): "fused", the fused vector the head projects into the text space
    # (chosen on validation folds: a projection head trained for a contrastive target discards what the target
    # does not name, e.g. look's category cues), or "unified", the unified representation (the paper's)
    features: str = "fused"

    @classmethod
    def paper(cls) -> ProbeConfig:
        return cls(kind="mlp", hidden=256, epochs=50, lr=1e-4, batch_size=10, combine="train-accuracy",
                   features="unified")


@dataclass
class DatasetConfig:
    """What to read and how raw recordings become model inputs (the extraction options enter cache keys)."""

    layout: str = "features"  # a name in mosaic.registry.LAYOUTS: features, binary, native, raw
    root: str | None = None  # data folder (None: $MOSAIC_DATA, else the per-user data folder)
    vision_encoder: str = "efficientnet-lite0"  # frozen image encoder of raw layouts (mosaic.registry.FROZEN_ENCODERS)
    audio_encoder: str = "aisfx"  # frozen audio encoder of raw layouts
    vision_options: dict[str, Any] = field(default_factory=dict)  # passed to the image encoder, e.g. {"path": DIR}
    audio_options: dict[str, Any] = field(default_factory=dict)  # passed to the audio encoder
    vision_params: dict[str, Any] = field(default_factory=dict)  # passed to the image encoder's preprocess
    audio_params: dict[str, Any] = field(default_factory=dict)  # passed to the audio encoder's preprocess
    antialias: bool = True  # low-pass before resampling recordings in time
    batch_size: int = 64  # frames per frozen-encoder batch (clips: a quarter of it)
    cache_dir: str | None = None  # frozen-feature cache (None: $MOSAIC_CACHE/features)
    # modality -> per-row input transform before standardisation (mosaic.registry.INPUT_TRANSFORMS);
    # None: the layout's default (features: CY101's colour histogram through "colour-marginals"), {}: none
    transforms: dict[str, str] | None = None
    # the modalities used where a behavior has them, e.g. ["surf", "audio"] (None: all); a modality ablation
    modalities: list[str] | None = None


#: the engines ``ComputeConfig.engine`` takes
ENGINES = ("local", "ray")
#: what ``ComputeConfig.device`` takes (``meta``, shapes without values, is for tests)
DEVICE_PATTERN = re.compile(r"^(auto|cpu|mps|meta|cuda(:\d+)?)$")


def check_device(name: str) -> str:
    """``name`` if it is a device mosaic accepts, else a ``ValueError`` listing the accepted forms."""
    if not isinstance(name, str) or not DEVICE_PATTERN.match(name):
        raise ValueError(f"unknown device {name!r}; use auto, cpu, cuda, cuda:N or mps")
    return name


@dataclass
class ComputeConfig:
    """Where a run's work executes; results on CPU are the same whatever is chosen here."""

    device: str = "auto"  # auto (a GPU when present, resolved where the work runs), cpu, cuda, cuda:N, mps
    half: bool = False  # frozen-encoder extraction in float16 on a CUDA GPU (enters the feature-cache key)
    engine: str = "local"  # "local" (this machine) or "ray" (training units, probes, extraction as Ray tasks)
    workers: int = 0  # local engine: processes for training units / extraction (0: one per core from the CLI)
    ray_address: str | None = None  # Ray cluster to join (None: $RAY_ADDRESS, else a local Ray started here)

    def __post_init__(self) -> None:
        check_device(self.device)
        if self.engine not in ENGINES:
            raise ValueError(f"unknown engine {self.engine!r}; use {' or '.join(ENGINES)}")


@dataclass
class RunConfig:
    """Everything a run depends on; saved as ``config.json`` in the run directory."""

    out: str  # the run directory
    dataset: DatasetConfig = field(default_factory=DatasetConfig)  # the input data
    fusions: list[str] = field(default_factory=lambda: ["attention", "concat"])  # one method per fusion
    folds: list[int] = field(default_factory=lambda: list(range(N_FOLDS)))  # object folds to train
    behaviors: list[str] = field(default_factory=lambda: list(BEHAVIORS))  # one model per (fold, behavior)
    train: TrainConfig = field(default_factory=TrainConfig)  # training of every model
    probe: ProbeConfig = field(default_factory=ProbeConfig)  # category-recognition probe settings
    probes: list[str] = field(default_factory=lambda: ["mlp", "linear"])  # probe kinds evaluated
    fetch_seed: int = 0  # seeds the generated fetch commands and the trial drawn per candidate
    commands_per_fold: int = 20  # generated fetch commands per fold and level
    command_seeds: int = 3  # generated command sets (seeds fetch_seed, fetch_seed + 1, ...); intervals: folds x seeds
    fetch_centre: bool = True  # fetch scored after removing the mean training target / generic-command embedding
    text_cache: str | None = None  # text-embedding cache folder (None: $MOSAIC_CACHE/text)
    compute: ComputeConfig = field(default_factory=ComputeConfig)  # device and engine (not part of the results)
    all_objects: bool = False  # train on every object (one fold, no test objects): a model to deploy, not evaluate
    # > 0: validation folds: each fold trains without this many of its training objects per category and is
    # evaluated on them; its test objects are never used (to choose settings; mosaic.catalog.validation_catalog)
    validation: int = 0

    @classmethod
    def paper(cls, out: str) -> RunConfig:
        """The paper's training and probe settings (and fetch scored without centring)."""
        return cls(out=out, train=TrainConfig.paper(), probe=ProbeConfig.paper(), fetch_centre=False,
                   dataset=DatasetConfig(transforms={}))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RunConfig:
        return from_dict(cls, d, "").validate()

    def paper_comparable(self) -> bool:
        """Whether the paper's CY101 numbers compare with this run's: the real features, on the test folds."""
        return self.not_paper_comparable_because() is None

    def not_paper_comparable_because(self) -> str | None:
        """Why the paper's numbers do not compare with this run's, as "This run ..." ends (None: they do)."""
        if self.validation:
            return (f"is evaluated on validation folds ({self.validation} held-out training object(s) per category "
                    "in each fold), never on the test objects")
        if self.dataset.modalities is not None:
            return f"uses only the modalities {', '.join(self.dataset.modalities)}"
        if self.dataset.layout != "features" or self.all_objects:
            return "is not on the real CY101 features"
        return None

    def validate(self) -> RunConfig:
        """``self`` if every option is of its type and in its range, else ConfigError naming the option.

        The one place option ranges are checked: every config built from flags or read from a file passes here,
        and ``train_run`` checks a config built in code."""
        _check_run(self)
        return self


class ConfigError(ValueError):
    """An option of the wrong type or out of its range; the message names the option."""


#: per config class: option -> (kind, low, high); None is unbounded; "int" accepts no bool, "float" any finite real
_RANGES: dict[str, dict[str, tuple[str, float | None, float | None]]] = {
    "ModelConfig": {"dim": ("int", 1, None), "hidden": ("int", 1, None), "dropout": ("float", 0.0, 0.99),
                    "modality_dropout": ("float", 0.0, 0.99), "input_noise": ("float", 0.0, None)},
    "TrainConfig": {
        "epochs": ("int", 1, None), "batch_size": ("int", 1, None), "lr": ("float", 1e-12, 10.0),
        "weight_decay": ("float", 0.0, None), "init_temperature": ("float", 1e-4, 100.0),
        "n_descriptions": ("int", 1, None),
        # 4 training objects per category in a fold: at most 3 held out, so at least one is fitted
        "holdout_per_category": ("int", 0, 3), "patience": ("int", 1, None), "seed": ("int", 0, 2**32 - 1),
        "threads": ("int", 0, 1024),
    },
    "ProbeConfig": {"hidden": ("int", 1, None), "epochs": ("int", 1, None), "lr": ("float", 1e-12, 10.0),
                    "batch_size": ("int", 1, None), "weight_decay": ("float", 0.0, None),
                    "seed": ("int", 0, 2**32 - 1), "reliability_power": ("float", 0.0, 64.0)},
    "DatasetConfig": {"batch_size": ("int", 1, None)},
    "ComputeConfig": {"workers": ("int", 0, 1024)},
    # validation: how many a category can hold out depends on the dataset's folds (checked when training)
    "RunConfig": {"fetch_seed": ("int", 0, 2**32 - 1), "commands_per_fold": ("int", 1, None),
                  "validation": ("int", 0, None)},
}


def _check_value(name: str, value: Any, kind: str, low: float | None, high: float | None) -> None:
    import math

    if kind == "int" and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigError(f"{name} must be an integer, got {value!r:.40}")
    if kind == "float" and (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)):
        raise ConfigError(f"{name} must be a finite number, got {value!r:.40}")
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = f"at least {low}" if high is None else f"in {low}..{high}"
        raise ConfigError(f"{name} must be {bounds}, got {value}")


def _check_fields(obj: Any, where: str) -> None:
    for f in dataclasses.fields(obj):  # nested configs first: --seed sets train.seed, named before fetch_seed
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            _check_fields(v, _join(where, f.name))
    for name, (kind, low, high) in _RANGES.get(type(obj).__name__, {}).items():
        _check_value(_join(where, name), getattr(obj, name), kind, low, high)


def _check_list(name: str, value: Any, allowed: Any) -> None:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{name} must be a non-empty list, got {value!r:.60}")
    for v in value:
        if isinstance(v, bool) or v not in allowed:
            shown = ", ".join(map(str, allowed)) if len(allowed) < 100 else "0, 1, 2, ..."
            raise ConfigError(f"{name}: {v!r:.40} is not one of {shown}")
    if len(set(value)) != len(value):
        raise ConfigError(f"{name} lists an entry twice: {value}")


def _check_names(name: str, value: Any) -> None:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise ConfigError(f"{name} must be a non-empty list of names, got {value!r:.60}")
    if len(set(value)) != len(value):
        raise ConfigError(f"{name} lists an entry twice: {value}")


def _check_run(cfg: RunConfig) -> None:
    _check_fields(cfg, "")
    if cfg.dataset.layout == "native":  # a dataset of its own: behaviors and folds are checked against it in train
        _check_list("folds", cfg.folds, range(0, 1 << 20))
        _check_names("behaviors", cfg.behaviors)
    else:
        _check_list("folds", cfg.folds, list(range(N_FOLDS)))
        _check_list("behaviors", cfg.behaviors, list(BEHAVIORS))
    if not isinstance(cfg.fusions, list) or not cfg.fusions or not all(isinstance(f, str) and f for f in cfg.fusions):
        raise ConfigError(f"fusions must be a non-empty list of names, got {cfg.fusions!r:.60}")
    _check_list("probes", cfg.probes, ["mlp", "linear"])
    if cfg.probe.combine not in COMBINE_RULES:
        raise ConfigError(f"probe.combine: {cfg.probe.combine!r:.40} is not one of {', '.join(COMBINE_RULES)}")
    if cfg.probe.features not in PROBE_FEATURES:
        raise ConfigError(f"probe.features: {cfg.probe.features!r:.40} is not one of {', '.join(PROBE_FEATURES)}")
    if cfg.validation and cfg.all_objects:
        raise ConfigError("validation and all_objects exclude each other: validation folds hold out training "
                          "objects of the dataset's folds, all_objects trains on every object")
    _check_transforms(cfg.dataset.transforms)
    mods = cfg.dataset.modalities
    if mods is not None and (not isinstance(mods, list) or not mods or not all(isinstance(m, str) and m for m in mods)):
        raise ConfigError(f"dataset.modalities must be a non-empty list of modality names, got {mods!r:.60}")
    for name in ("out", "text_cache", "dataset.root", "dataset.cache_dir"):
        obj, attr = (cfg.dataset, name[8:]) if name.startswith("dataset.") else (cfg, name)
        v = getattr(obj, attr)
        if v is not None and not isinstance(v, str):
            raise ConfigError(f"{name} must be a path (a string), got {v!r:.40}")
        if isinstance(v, str) and "\0" in v:
            raise ConfigError(f"{name} contains a NUL character")


def _check_transforms(transforms: Any) -> None:
    """The shape of ``dataset.transforms``; its names are looked up in the registry when the data loads, before
    anything is written."""
    if transforms is not None and (not isinstance(transforms, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in transforms.items())):
        raise ConfigError(f"dataset.transforms must map modality names to transform names, got {transforms!r:.60}")


def from_dict(cls: type, d: Any, where: str) -> Any:
    """``cls`` from a dict, nested dataclasses included; unknown keys raise naming their path."""
    if not isinstance(d, dict):
        raise ValueError(f"{where or 'config'}: expected a mapping, got {type(d).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"unknown options {', '.join(_join(where, k) for k in unknown)} "
                         "(a config written by another mosaic version?)")
    kwargs = {}
    for k, v in d.items():
        t = hints[k]
        kwargs[k] = from_dict(t, v, _join(where, k)) if dataclasses.is_dataclass(t) else v
    try:
        return cls(**kwargs)
    except TypeError as e:  # a required field missing
        raise ValueError(f"{where or 'config'}: {e}") from e


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def with_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """A copy of ``cfg`` with dotted-path settings applied: ``{"train.model.dim": 64, "out": "RUN"}``."""
    d = cfg.to_dict()
    for path, value in overrides.items():
        node = d
        *parents, leaf = path.split(".")
        for p in parents:
            if not isinstance(node.get(p), dict):
                raise ValueError(f"unknown option {path}")
            node = node[p]
        if leaf not in node:
            raise ValueError(f"unknown option {path}")
        node[leaf] = value
    return RunConfig.from_dict(d)


def load_config(path: str | Path) -> RunConfig:
    """A ``RunConfig`` from YAML or JSON: a bare config, or a run's ``config.json`` (``{"config": ...}``)."""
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
    if isinstance(doc, dict) and "out" not in doc:
        doc = {**doc, "out": ""}
    try:
        return RunConfig.from_dict(doc)
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from e
