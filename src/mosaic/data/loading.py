"""Every dataset layout yields ``{behavior: BehaviorData}`` for the same model and tasks.

A layout (registered in ``mosaic.registry.LAYOUTS``) pairs a loader with a checker: ``features`` (the CY101
hand-crafted features) reads vectors directly; ``binary``, ``native`` and ``raw`` open a
:class:`~mosaic.data.layouts.recordings.RecordingSet` whose recordings go through the one raw extraction
path (resampling, frozen encoders behind the feature cache).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from mosaic.catalog import Catalog
from mosaic.config import ComputeConfig, DatasetConfig
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.layouts.features import DEFAULT_TRANSFORMS as FEATURE_TRANSFORMS
from mosaic.data.layouts.recordings import RecordingSet
from mosaic.data.transforms import transform_dataset
from mosaic.paths import DataMissingError, resolve_data_dir
from mosaic.registry import LAYOUTS

Loader = Callable[[DatasetConfig, "list[str] | None", "Catalog | None", bool], dict[str, BehaviorData]]


@dataclass(frozen=True)
class Layout:
    """How to load and check one layout; ``check(data) -> (report, exit code)``, ``format_check(report)``;
    ``default_transforms``: the input transforms its modalities get when the config names none."""

    name: str
    load: Loader
    check: Callable[[str | Path | None], tuple[dict, int]]
    format_check: Callable[[dict], str]
    default_transforms: dict[str, str] = field(default_factory=dict)


def dataset_transforms(config: DatasetConfig) -> dict[str, str]:
    """The input transforms a dataset config applies: its own, or its layout's default when it names none."""
    if config.transforms is not None:
        return dict(config.transforms)
    return dict(LAYOUTS.get(config.layout).default_transforms)


def load_dataset(config: DatasetConfig, behaviors: list[str] | None = None, catalog: Catalog | None = None,
                 progress: bool = True, compute: ComputeConfig | None = None) -> dict[str, BehaviorData]:
    """``{behavior: BehaviorData}`` of the dataset ``config`` describes (all its behaviors by default).

    ``compute`` (device, engine) reaches the layouts whose loader takes it (the recording layouts, whose frozen
    encoders run there); a layout registered without it loads as before.
    """
    load = LAYOUTS.get(config.layout).load
    if compute is not None and "compute" in inspect.signature(load).parameters:
        data = load(config, behaviors, catalog, progress, compute=compute)
    else:
        data = load(config, behaviors, catalog, progress)
    return transform_dataset(select_modalities(data, config.modalities), dataset_transforms(config))


def check_modality_choice(available: dict[str, list[str]], modalities: list[str] | None) -> None:
    """A ``dataset.modalities`` choice against each behavior's modalities: a name no behavior has, or a behavior
    left with none, is an error naming what there is (an ablation must not silently train on nothing)."""
    if modalities is None:
        return
    present = {m for mods in available.values() for m in mods}
    unknown = [m for m in modalities if m not in present]
    if unknown:
        raise ValueError(f"dataset.modalities: {', '.join(unknown)} in none of the behaviors loaded; they have "
                         f"{', '.join(sorted(present))}")
    for b, mods in available.items():
        if not set(mods) & set(modalities):
            raise ValueError(f"dataset.modalities {modalities} leaves behavior {b} nothing (it has "
                             f"{', '.join(mods)}); leave it out with --behaviors")


def select_modalities(data: dict[str, BehaviorData], modalities: list[str] | None) -> dict[str, BehaviorData]:
    """Each behavior with only the ``modalities`` it has (None: all of them); the rows stay those loaded."""
    check_modality_choice({b: list(d.modalities) for b, d in data.items()}, modalities)
    if modalities is None:
        return data
    out = {}
    for b, d in data.items():
        keep = {m: a for m, a in d.modalities.items() if m in modalities}
        report = replace(d.report, modalities={m: s for m, s in d.report.modalities.items() if m in keep})
        out[b] = BehaviorData(d.behavior, d.objects, d.trials, keep, report)
    return out


def dataset_catalog(config: DatasetConfig) -> Catalog:
    """The catalog of the dataset ``config`` describes: its own (objects, categories, property types, behaviors,
    splits) for a native version-2 dataset, validated before anything runs; CY101's for every CY101 layout."""
    from mosaic.catalog import load_catalog

    if config.layout == "native":
        from mosaic.data.layouts.native import METADATA, read_native_metadata
        from mosaic.data.layouts.spec import spec_catalog

        root = resolve_data_dir(config.root)
        meta = read_native_metadata(root)
        if meta["version"] == 2:
            return spec_catalog(root / METADATA, meta)
    return load_catalog()


def check_dataset(layout: str, data: str | Path | None = None) -> tuple[dict, int]:
    """Validate a dataset without training anything: ``(report, exit code)``, non-zero where a file is refused
    or unusable."""
    return LAYOUTS.get(layout).check(data)


# --- features -------------------------------------------------------------------------------------------------
def _load_features(config: DatasetConfig, behaviors, catalog, progress) -> dict[str, BehaviorData]:
    from mosaic.data.layouts.features import load_features

    return load_features(config.root, behaviors, catalog)


def _check_features(data) -> tuple[dict, int]:
    from mosaic.data.check import check_features

    return check_features(data)


def _format_features(result: dict) -> str:
    from mosaic.data.check import format_check

    return format_check(result)


FEATURES = Layout("features", _load_features, _check_features, _format_features,
                  default_transforms=FEATURE_TRANSFORMS)


# --- recordings (binary, native, raw) ------------------------------------------------------------------------
def _recording_class(name: str) -> type[RecordingSet]:
    if name == "binary":
        from mosaic.data.layouts.binary import BinaryDataset as cls
    elif name == "native":
        from mosaic.data.layouts.native import NativeDataset as cls
    else:
        from mosaic.data.layouts.cy101_raw import RawCY101Dataset as cls
    return cls


def open_recordings(layout: str, data: str | Path | None, catalog: Catalog | None = None) -> RecordingSet:
    """The recordings at ``data`` (default: ``$MOSAIC_DATA`` / the per-user data folder) in ``layout``."""
    if layout not in ("binary", "native", "raw"):
        raise ValueError(f"unknown recording layout {layout!r}; known: binary, native, raw")
    root = resolve_data_dir(data)
    if not root.is_dir():
        raise DataMissingError(f"{layout} dataset not found: {root} does not exist.\n"
                               f"Make a synthetic one with:  mosaic data synthesize --out {root} --format "
                               f"{'binary' if layout != 'raw' else 'raw'}")
    return _recording_class(layout)(root, catalog)


def _recordings_layout(name: str) -> Layout:
    def load(config: DatasetConfig, behaviors, catalog, progress,
             compute: ComputeConfig | None = None) -> dict[str, BehaviorData]:
        from mosaic.data.raw.extract import ExtractOptions, extract
        from mosaic.engines import make_engine

        compute = compute or ComputeConfig(device="cpu")
        rs = open_recordings(name, config.root, catalog)
        opts = ExtractOptions(vision_params=dict(config.vision_params), audio_params=dict(config.audio_params),
                              antialias=config.antialias, batch_size=config.batch_size, progress=progress,
                              device=compute.device, half=compute.half,
                              modalities=None if config.modalities is None else tuple(config.modalities))
        if config.modalities is not None:  # checked before anything is extracted
            check_modality_choice({b: rs.modalities(b) for b in rs.select(behaviors)}, config.modalities)
        return extract(rs, behaviors, config.vision_encoder, config.audio_encoder, config.cache_dir, opts,
                       config.vision_options, config.audio_options, engine=make_engine(compute))

    def check(data) -> tuple[dict, int]:
        from mosaic.data.check import check_dataset_dir

        return check_dataset_dir(_recording_class(name), data, name)

    def format_check(result: dict) -> str:
        from mosaic.data.check import format_raw_check

        return format_raw_check(result)

    return Layout(name, load, check, format_check)


BINARY = _recordings_layout("binary")  # the MOSAIC binary layout (dataset_metadata.bin + pickles, read safely)
NATIVE = _recordings_layout("native")  # mosaic_dataset.json + one .npz per trial
RAW = _recordings_layout("raw")  # the raw CY101 download (JPEG frames, WAV, torque text files)
