"""Every dataset layout yields ``{behavior: BehaviorData}`` for the same model and tasks.

A layout (registered in ``mosaic.registry.LAYOUTS``) pairs a loader with a checker: ``features``
(the CY101 hand-crafted features) reads vectors directly; ``binary``, ``native`` and ``raw`` open a
:class:`~mosaic.data.layouts.recordings.RecordingSet` whose recordings go through the one raw
extraction path (resampling, frozen encoders behind the feature cache). """

from __future__ import annotations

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

Loader = Callable[..., dict[str, BehaviorData]]  # (config, behaviors, catalog, progress, compute) -> data


@dataclass(frozen=True)
class Layout:
    """One dataset layout, as registered in ``mosaic.registry.LAYOUTS``.

    Attributes:
        load: ``(config, behaviors, catalog, progress, compute) -> {behavior: BehaviorData}``.
        check: ``(data folder) -> (report, exit code)``; ``format_check(report)`` its text. catalog:
        ``(config) -> Catalog``: the dataset's names (objects, categories, behaviors, splits).
        recordings: ``(root, catalog) -> RecordingSet`` for layouts of raw recordings (None: feature
        vectors). default_transforms: the input transforms its modalities get when the config names
        none. new_objects: ``(folder, recording spec) -> RecordingSet``: a folder of new objects'
        recordings read as the trained dataset's (``Model.embed``; the spec is the one its
        ``RecordingSet.recording_spec`` gave the bundle); None: only folders with a native
        ``mosaic_dataset.json``.
    """

    name: str
    load: Loader
    check: Callable[[str | Path | None], tuple[dict, int]]
    format_check: Callable[[dict], str]
    catalog: Callable[[DatasetConfig], Catalog]
    recordings: Callable[[Path, Catalog | None], RecordingSet] | None = None
    default_transforms: dict[str, str] = field(default_factory=dict)
    new_objects: Callable[[Path, dict], RecordingSet] | None = None


def get_layout(name: str) -> Layout:
    """The layout registered as ``name`` (built in, registered in code, or a plugin's entry point);
    an entry that is no :class:`Layout` is a RegistryError naming where it comes from."""
    from mosaic.registry import RegistryError

    layout = LAYOUTS.get(name)
    if not isinstance(layout, Layout):
        raise RegistryError(f"dataset layout {name!r} from {LAYOUTS.origin(name)} is a {type(layout).__name__}, not "
                            "a mosaic.Layout (make one with mosaic.recordings_layout)")
    return layout


def dataset_transforms(config: DatasetConfig) -> dict[str, str]:
    """The input transforms a dataset config applies: its own, or its layout's default when it names
    none."""
    if config.transforms is not None:
        return dict(config.transforms)
    return dict(get_layout(config.layout).default_transforms)


def load_dataset(config: DatasetConfig, behaviors: list[str] | None = None, catalog: Catalog | None = None,
                 progress: bool = True, compute: ComputeConfig | None = None) -> dict[str, BehaviorData]:
    """``{behavior: BehaviorData}`` of the dataset ``config`` describes.

    Args:
        behaviors: the behaviors to load (None: all of the dataset's). catalog: the dataset's
        catalog (None: the layout's own, ``dataset_catalog(config)``). compute: device and engine of
        the frozen encoders of recording layouts (None: this process, CPU).
    """
    data = get_layout(config.layout).load(config, behaviors, catalog, progress, compute)
    return transform_dataset(select_modalities(data, config.modalities), dataset_transforms(config))


def check_modality_choice(available: dict[str, list[str]], modalities: list[str] | None) -> None:
    """A ``dataset.modalities`` choice against each behavior's modalities: a name no behavior has,
    or a behavior left with none, is an error naming what there is (an ablation must not silently
    train on nothing)."""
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
    """Each behavior with only the ``modalities`` it has (None: all of them); the rows stay those
    loaded."""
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
    """The catalog of the dataset ``config`` describes, from its layout (a native dataset's own,
    validated before anything runs; CY101's for the CY101 layouts)."""
    return get_layout(config.layout).catalog(config)


def check_dataset(layout: str, data: str | Path | None = None) -> tuple[dict, int]:
    """Validate a dataset without training anything: ``(report, exit code)``, non-zero where a file
    is refused or unusable."""
    return get_layout(layout).check(data)


# --- features
# ------------------------------------------------------------------------------------------------
def _load_features(config: DatasetConfig, behaviors, catalog, progress, compute=None) -> dict[str, BehaviorData]:
    from mosaic.data.layouts.features import load_features

    return load_features(config.root, behaviors, catalog)


def _check_features(data) -> tuple[dict, int]:
    from mosaic.data.check import check_features

    return check_features(data, _features_catalog(None))


def _format_features(result: dict) -> str:
    from mosaic.data.check import format_check

    return format_check(result)


def _features_catalog(config) -> Catalog:
    from mosaic.data.layouts.features import features_catalog

    return features_catalog(config)


FEATURES = Layout("features", _load_features, _check_features, _format_features, _features_catalog,
                  default_transforms=FEATURE_TRANSFORMS)


# --- recordings (binary, native, raw)
# ------------------------------------------------------------------------
def open_recordings(layout: str, data: str | Path | None, catalog: Catalog | None = None) -> RecordingSet:
    """The recordings at ``data`` (default: ``$MOSAIC_DATA`` / the per-user data folder) in
    ``layout``."""
    opener = get_layout(layout).recordings
    if opener is None:
        raise ValueError(f"the {layout} layout holds no recordings (recording layouts: "
                         f"{', '.join(recording_layouts())})")
    root = resolve_data_dir(data)
    if not root.is_dir():
        hint = (f"\nMake a synthetic one with:  mosaic data synthesize --out {root} --format "
                f"{'binary' if layout != 'raw' else 'raw'}") if layout in ("binary", "native", "raw") else ""
        raise DataMissingError(f"{layout} dataset not found: {root} does not exist.{hint}")
    return opener(root, catalog)


def recording_layouts() -> list[str]:
    """The names of the layouts of raw recordings (plugins' among them)."""
    return [n for n in LAYOUTS.names() if get_layout(n).recordings is not None]


def recordings_layout(name: str, opener: Callable[[Path, Catalog | None], RecordingSet],
                      catalog: Callable[[DatasetConfig], Catalog],
                      new_objects: Callable[[Path, dict], RecordingSet] | None = None) -> Layout:
    """A layout of raw recordings: ``opener(root, catalog)`` indexes them; they go through the one
    extraction path (resampling, frozen encoders behind the feature cache). ``new_objects``: see
    :class:`Layout` (what lets ``Model.embed`` read a folder of new objects in this layout)."""
    def load(config: DatasetConfig, behaviors, catalog, progress,
             compute: ComputeConfig | None = None) -> dict[str, BehaviorData]:
        from mosaic.data.raw.extract import ExtractOptions, extract
        from mosaic.encoders.hub import hub_options
        from mosaic.engines import make_engine

        compute = compute or ComputeConfig(device="cpu")
        rs = open_recordings(name, config.root, catalog)
        opts = ExtractOptions(vision_params=dict(config.vision_params), audio_params=dict(config.audio_params),
                              antialias=config.antialias, batch_size=config.batch_size, progress=progress,
                              device=compute.device, half=compute.half, hub=hub_options(compute), malloc=compute.malloc,
                              modalities=None if config.modalities is None else tuple(config.modalities))
        if config.modalities is not None:  # checked before anything is extracted
            check_modality_choice({b: rs.modalities(b) for b in rs.select(behaviors)}, config.modalities)
        return extract(rs, behaviors, config.vision_encoder, config.audio_encoder, config.cache_dir, opts,
                       config.vision_options, config.audio_options, engine=make_engine(compute))

    def check(data) -> tuple[dict, int]:
        from mosaic.data.check import check_dataset_dir

        return check_dataset_dir(lambda root: opener(root, None), data, name)

    def format_check(result: dict) -> str:
        from mosaic.data.check import format_raw_check

        return format_raw_check(result)

    return Layout(name, load, check, format_check, catalog, opener, new_objects=new_objects)


def _binary(root: Path, catalog: Catalog | None) -> RecordingSet:
    from mosaic.data.layouts.binary import BinaryDataset

    return BinaryDataset(root, catalog)


def _native(root: Path, catalog: Catalog | None) -> RecordingSet:
    from mosaic.data.layouts.native import NativeDataset

    return NativeDataset(root, catalog)


def _raw(root: Path, catalog: Catalog | None) -> RecordingSet:
    from mosaic.data.layouts.cy101_raw import RawCY101Dataset

    return RawCY101Dataset(root, catalog)


def _hdf5(root: Path, catalog: Catalog | None) -> RecordingSet:
    from mosaic.data.layouts.hdf5 import Hdf5Dataset

    return Hdf5Dataset(root, catalog)


def _rosbag(root: Path, catalog: Catalog | None) -> RecordingSet:
    from mosaic.data.layouts.rosbag import RosbagDataset

    return RosbagDataset(root, catalog)


def _mapped(module: str, cls: str) -> tuple[Callable, Callable]:
    """The catalog and new-objects reader of a mapped adapter (``mosaic.data.layouts.mapping``)."""
    def dataset_class():
        import importlib

        return getattr(importlib.import_module(module), cls)

    def catalog(config: DatasetConfig) -> Catalog:
        from mosaic.data.layouts.mapping import mapped_catalog

        return mapped_catalog(dataset_class(), config)

    def new_objects(root: Path, spec: dict) -> RecordingSet:
        from mosaic.data.layouts.mapping import new_objects as read_new

        return read_new(dataset_class(), root, spec)
    return catalog, new_objects


def _native_new_objects(root: Path, spec: dict) -> RecordingSet:
    from mosaic.data.layouts.native import METADATA, NativeDataset, discover_metadata
    from mosaic.data.layouts.spec import spec_catalog

    meta = discover_metadata(root, spec)
    return NativeDataset(root, spec_catalog(root / METADATA, meta, splits=False), metadata=meta)


def _lerobot(root: Path, catalog: Catalog | None) -> RecordingSet:
    from mosaic.data.layouts.lerobot import LeRobotDataset

    return LeRobotDataset(root, catalog)


def _catalog_of(module: str, function: str) -> Callable[[DatasetConfig], Catalog]:
    def catalog(config: DatasetConfig) -> Catalog:
        import importlib

        return getattr(importlib.import_module(module), function)(config)
    return catalog


# the MOSAIC binary layout (dataset_metadata.bin + pickles, read safely)
BINARY = recordings_layout("binary", _binary, _catalog_of("mosaic.data.layouts.binary", "binary_catalog"))
# mosaic_dataset.json + one .npz per trial
NATIVE = recordings_layout("native", _native, _catalog_of("mosaic.data.layouts.native", "native_catalog"),
                           _native_new_objects)
# the raw CY101 download (JPEG frames, WAV, torque text files)
RAW = recordings_layout("raw", _raw, _catalog_of("mosaic.data.layouts.cy101_raw", "raw_catalog"))
# robomimic / ALOHA HDF5 files by a mapping file (mosaic_hdf5.yaml)
HDF5 = recordings_layout("hdf5", _hdf5, *_mapped("mosaic.data.layouts.hdf5", "Hdf5Dataset"))
# ROS 2 bags (sqlite3, mcap) and MCAP files by a mapping file (mosaic_rosbag.yaml)
ROSBAG = recordings_layout("rosbag", _rosbag, *_mapped("mosaic.data.layouts.rosbag", "RosbagDataset"))
# a LeRobot dataset folder (v2.1, v3.0) + mosaic_lerobot.json mapping its episodes and keys
LEROBOT = recordings_layout("lerobot", _lerobot, _catalog_of("mosaic.data.layouts.lerobot", "lerobot_catalog"))
