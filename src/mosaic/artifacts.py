"""Trained models as artifacts: self-describing unit folders, bundles of one method, loading and fetching.

A *unit* folder holds one trained (method, behavior) model::

    config.json         format, mosaic version, model config, modality order and input shapes, the modalities'
                        kinds and frozen encoders (id, weights hash), the preprocessing target lengths, the
                        text encoder (id, dim, options), the standardisation statistics, the training objects
    model.safetensors   the weights
    README.md           a model card: data, behavior, training settings, the run's metrics

A *bundle* (``mosaic export``) is a folder with ``bundle.json`` (method, behaviors, the dataset's catalog, and
the fetch centring of a run scored centred: its fold's mean training target per behavior and the mean
generic-command embedding) and one unit folder per behavior; :func:`load_model` reads it, :meth:`Model.embed`
embeds new trials, :func:`fetch` ranks candidates for a command, scored as the run's fetch evaluation scored it.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic import __version__
from mosaic.io import InvalidJSONError, read_json, write_json, write_text
from mosaic.names import UnsafeNameError, check_name

FORMAT = "mosaic-model"
VERSION = 1
#: the files of a unit folder whose checksums ``bundle.json`` records (its README is only a description)
UNIT_FILES = ("config.json", "model.safetensors")


class ModelFormatError(ValueError):
    """A model folder of another format or version, or whose weights do not fit its config."""


@dataclass
class Embedded:
    """One behavior's trials embedded by a model: one row per (object, trial).

    Attributes:
        vectors: ``(n, dim)``: the unified representations (``features`` "unified", what fetch compares with a
            command) or the fused vectors before the head ("fused": ``Model.embed(..., features="fused")``).
    """

    objects: np.ndarray
    trials: np.ndarray
    vectors: np.ndarray
    features: str = "unified"


class UnitModel:
    """One behavior's trained model with its preprocessing: :meth:`embed` maps model inputs to representations."""

    def __init__(self, path: str | Path, root: str | Path | None = None) -> None:
        """``root``: the model folder the unit belongs to (its files may link within it, never out of it;
        default: the unit folder itself)."""
        from mosaic.config import ModelConfig, from_dict
        from mosaic.data.transforms import Standardizer
        from mosaic.models.mosaic import MosaicModel

        self.path = Path(path)
        where = self.path / "config.json"
        _check_inside(Path(root or self.path), [self.path / f for f in UNIT_FILES],
                      "unit folder" if root is None else "model folder")
        cfg = _read_config(where)
        self.config = cfg
        try:
            self.behavior = cfg["behavior"]
            self.modalities = list(cfg["modalities"])
            self.input_shapes = {m: tuple(cfg["input_shapes"][m]) for m in self.modalities}
            self.transforms = dict(cfg.get("input_transforms", {}))  # before standardisation, as in training
            model_doc, text_dim = cfg["model"], cfg["text_encoder"]["dim"]
        except (KeyError, TypeError, AttributeError, ValueError) as e:  # a field missing or of the wrong kind
            raise ModelFormatError(f"{where}: incomplete model config ({type(e).__name__}: {e})") from e
        try:
            model_cfg = from_dict(ModelConfig, model_doc, "model")
        except ValueError as e:  # an unknown or missing option: named with its file
            raise ModelFormatError(f"{where}: {e}") from e
        # sizes checked against the weights' header before anything is allocated (a "dim": 20000 took 9.8 GB)
        _check_sizes(self.path, self.input_shapes, text_dim, model_cfg, cfg.get("timing"))
        _check_modality_fields(where, cfg, self.modalities)
        self.text = _text_encoder_doc(where, "text_encoder", cfg["text_encoder"])
        self.stats = {m: Standardizer(*_standardisation(where, m, cfg["standardisation"].get(m),
                                                        _stats_length(self.input_shapes[m])))
                      for m in self.modalities}
        self.model = MosaicModel(self.input_shapes, text_dim, model_cfg)
        weights = _read_weights(self.path / "model.safetensors")
        try:
            self.model.load_state_dict(weights)
        except RuntimeError as e:
            raise ModelFormatError(f"{self.path / 'model.safetensors'} does not fit {where}: "
                                   f"{str(e).splitlines()[0]}") from e
        bad = next((k for k, t in weights.items() if t.is_floating_point() and not bool(t.isfinite().all())), None)
        if bad is not None:
            raise ModelFormatError(f"{self.path / 'model.safetensors'}: tensor {bad} holds non-finite values (NaN or "
                                   "inf); the model would score everything NaN: export it again")
        self.model.eval()

    def embed_inputs(self, inputs: dict[str, np.ndarray], features: str = "unified") -> np.ndarray:
        """``(n, text_dim)`` L2-normalised representations of model inputs ``{modality: (n, *input_shape)}``
        (feature vectors, preprocessed time series), standardised with the training statistics; ``features``
        "fused": their fused vectors instead (``(n, fusion.out_dim)``, the head's input: what the run's category
        probes read by default)."""
        from mosaic.data.transforms import apply_input_transforms, apply_standardization
        from mosaic.training.trainer import embed_features

        _check_features(features)

        missing = [m for m in self.modalities if m not in inputs]
        if missing:
            raise ValueError(f"{self.behavior}: inputs lack {', '.join(missing)} (the model takes "
                             f"{', '.join(self.modalities)})")
        given = {m: np.asarray(inputs[m], np.float32) for m in self.modalities}
        try:
            x, _ = apply_input_transforms(given, self.transforms)
        except ValueError as e:  # e.g. a colour histogram of the wrong size for its transform
            raise ValueError(f"{self.behavior}: {e}") from e
        for m, a in x.items():  # the shapes the model was built for are those after the input transforms
            if a.shape[1:] != self.input_shapes[m]:
                via = f" (after its input transform {self.transforms[m]}: {a.shape[1:]})" if m in self.transforms \
                    else ""
                raise ValueError(f"{self.behavior}: {m} of shape {given[m].shape[1:]} per trial{via}, the model "
                                 f"takes {self.input_shapes[m]}")
        reps, fused = embed_features(self.model, apply_standardization(x, self.stats))
        return fused if features == "fused" else reps


def _check_inside(root: Path, paths, what: str) -> None:
    """Each of ``paths`` resolves inside ``root`` (a link out of a model folder is refused, naming it): a model
    folder is self-contained."""
    top = root.resolve()
    for p in paths:
        if os.path.lexists(p) and not Path(os.path.realpath(p)).is_relative_to(top):
            raise ModelFormatError(f"{p} leads out of its {what} {root} (to {os.path.realpath(p)}): a model folder "
                                   "holds its own files; copy them in instead of linking them")


def _check_modality_fields(path: Path, cfg: dict, modalities: list) -> None:
    """The fields keyed by modality name the modalities of the unit, each once: ``modalities`` (safe, distinct
    names), ``input_shapes`` and ``standardisation`` (exactly those), ``input_transforms`` (registered transforms
    of some of them), ``frozen_encoders`` and ``modality_kinds`` (of some of them)."""
    from mosaic.registry import INPUT_TRANSFORMS

    if not modalities:
        raise ModelFormatError(f"{path}: modalities: a model takes at least one modality")
    for m in modalities:
        try:
            check_name("modality", m, f"{path}: modalities")
        except UnsafeNameError as e:
            raise ModelFormatError(str(e)) from None
    if len(set(modalities)) != len(modalities):
        raise ModelFormatError(f"{path}: modalities: {modalities!r:.80} names a modality twice")
    for field, exact in (("input_shapes", True), ("standardisation", True), ("input_transforms", False),
                         ("frozen_encoders", False), ("modality_kinds", False)):
        v = cfg.get(field, {})
        if not isinstance(v, dict):
            raise ModelFormatError(f"{path}: {field} must map modality names to values, got {v!r:.40}")
        other = sorted(set(v) - set(modalities))
        lacking = sorted(set(modalities) - set(v)) if exact else []
        if other or lacking:
            raise ModelFormatError(f"{path}: {field} " + (f"names {', '.join(map(str, other))}, not a modality of "
                                                          f"the model ({', '.join(modalities)})" if other else
                                                          f"lacks {', '.join(lacking)}"))
    for m, name in cfg.get("input_transforms", {}).items():
        if not isinstance(name, str) or name not in INPUT_TRANSFORMS.names():
            raise ModelFormatError(f"{path}: input_transforms.{m}: unknown input transform {name!r:.40}; known: "
                                   f"{', '.join(INPUT_TRANSFORMS.names())}")


def _stats_length(shape: tuple) -> int:
    """The length of a modality's standardisation statistics: its features (a vector's size, a series' last axis;
    ``mosaic.data.transforms.apply_standardization``)."""
    return int(shape[0]) if len(shape) == 1 else int(shape[-1])


def _finite_vector(path: Path, field: str, v, n: int | None = None, why: str = "") -> np.ndarray:
    """``v`` as a float32 vector: a list of (``n``) numbers, each finite as float32; else a ModelFormatError."""
    if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise ModelFormatError(f"{path}: {field} must be a list of numbers, got {v!r:.40}")
    if n is not None and len(v) != n:
        raise ModelFormatError(f"{path}: {field} has {len(v)} values, {why or f'{n} expected'}")
    with np.errstate(over="ignore"):
        a = np.asarray([_as_float(x) for x in v], np.float64).astype(np.float32)
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ModelFormatError(f"{path}: {field} holds non-finite values ({v[bad[0]]!r} at index {bad[0]}); the "
                               "folder is damaged, export it again")
    return a


def _as_float(x: int | float) -> float:
    try:
        return float(x)
    except OverflowError:  # an integer beyond any float
        return float("inf")


def _standardisation(path: Path, m: str, doc, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Modality ``m``'s training mean and std: ``n`` finite numbers each (the features ``input_shapes`` gives
    it), every std > 0."""
    if not isinstance(doc, dict) or set(doc) != {"mean", "std"}:
        raise ModelFormatError(f"{path}: standardisation.{m} must be {{mean: [...], std: [...]}}, got {doc!r:.40}")
    why = f"input_shapes.{m} makes {n} features"
    mean = _finite_vector(path, f"standardisation.{m}.mean", doc["mean"], n, why)
    std = _finite_vector(path, f"standardisation.{m}.std", doc["std"], n, why)
    if not (std > 0).all():
        i = int(np.flatnonzero(~(std > 0))[0])
        raise ModelFormatError(f"{path}: standardisation.{m}.std must be > 0, got {float(std[i])!r} at index {i}")
    return mean, std


def _text_encoder_doc(path: Path, field: str, doc) -> dict:
    """A text encoder's record ``{id, dim, options}`` (options {} where absent), checked for its types."""
    if not isinstance(doc, dict) or not set(doc) <= {"id", "dim", "options"}:
        raise ModelFormatError(f"{path}: {field} must be {{id, dim, options}}, got {doc!r:.60}")
    if not isinstance(doc.get("id"), str) or not doc["id"]:
        raise ModelFormatError(f"{path}: {field}.id must name a text encoder, got {doc.get('id')!r:.40}")
    _positive_int(path, f"{field}.dim", doc.get("dim"))
    options = doc.get("options", {})
    if not isinstance(options, dict):
        raise ModelFormatError(f"{path}: {field}.options must be a mapping, got {options!r:.40}")
    return {"id": doc["id"], "dim": doc["dim"], "options": options}


def _positive_int(path: Path, field: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise ModelFormatError(f"{path}: {field} must be an integer > 0, got {v!r:.40}")


def _check_sizes(folder: Path, input_shapes: dict, text_dim, model_cfg, timing) -> None:
    """A unit's sizes (model.dim, model.hidden, fusion heads, input_shapes, text_encoder.dim: integers > 0) and
    timing (bounded: mosaic.data.layouts.recordings.timing_problem), then the model they make compared, tensor by
    tensor, with the shapes the weights' safetensors header declares; each a one-line ModelFormatError naming the
    file and field."""
    path = folder / "config.json"
    _positive_int(path, "model.dim", model_cfg.dim)
    _positive_int(path, "model.hidden", model_cfg.hidden)
    if "heads" in model_cfg.fusion_options:
        _positive_int(path, "model.fusion_options.heads", model_cfg.fusion_options["heads"])
    _positive_int(path, "text_encoder.dim", text_dim)
    for m, shape in input_shapes.items():
        if not shape:
            raise ModelFormatError(f"{path}: input_shapes.{m} must be a list of sizes, got {list(shape)}")
        for s in shape:
            _positive_int(path, f"input_shapes.{m}", s)
    _check_timing(path, timing)
    _compare_with_weights(folder, input_shapes, text_dim, model_cfg)


def _check_timing(path: Path, timing) -> None:
    from mosaic.data.layouts.recordings import timing_problem
    from mosaic.data.raw.preprocess import BehaviorTiming

    if timing is None:  # a model of feature vectors: no preprocessing
        return
    try:
        why = timing_problem(BehaviorTiming(**timing))
    except TypeError as e:  # not a mapping, or unknown / missing fields
        why = f"must map {', '.join(BehaviorTiming.__dataclass_fields__)} to numbers ({e})"
    if why:
        raise ModelFormatError(f"{path}: timing: {why}")


def _weight_shapes(path: Path) -> dict[str, tuple[int, ...]]:
    """Tensor shapes from a safetensors header: nothing is loaded."""
    from safetensors import safe_open

    if not path.is_file():
        raise ModelFormatError(f"{path} (the weights) is missing; export the model again")
    try:
        with safe_open(str(path), framework="pt") as f:
            return {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}
    except Exception as e:  # every reader error means the same: the file is bad
        raise ModelFormatError(f"cannot read weights file {path} (truncated or corrupt?): {e}; export the model "
                               "again") from e


def _compare_with_weights(folder: Path, input_shapes: dict, text_dim: int, model_cfg) -> None:
    """The model the config makes, built on the meta device (shapes, no memory), against the weights' header."""
    import logging

    import torch

    from mosaic.models.mosaic import MosaicModel

    path, weights = folder / "config.json", folder / "model.safetensors"
    held = _weight_shapes(weights)
    quiet = logging.getLogger("mosaic.encoders")  # its random-initialisation note is for the real model
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        with torch.device("meta"):
            made = MosaicModel(input_shapes, text_dim, model_cfg).state_dict()
    except (ValueError, TypeError, RuntimeError) as e:  # heads not dividing dim, an unknown option, a width of -1
        raise ModelFormatError(f"{path}: model: {e}") from e
    finally:
        quiet.setLevel(level)
    for k in sorted(set(made) | set(held)):
        want, have = tuple(made[k].shape) if k in made else None, held.get(k)
        if want != have:
            raise ModelFormatError(f"{weights} does not fit {path}: {_field_of(k)} makes {k} "
                                   f"{list(want) if want else 'absent'}, the weights hold "
                                   f"{list(have) if have else 'none'}")


def _field_of(tensor: str) -> str:
    """The config fields that size a tensor of a MosaicModel."""
    if tensor.startswith("encoders."):
        return f"model.dim / input_shapes.{tensor.split('.')[1]}"
    if tensor.startswith("head.3"):
        return "text_encoder.dim / model.hidden"
    if tensor.startswith("head."):
        return "model.hidden / model.dim"
    return "model.dim / model.fusion_options"


def _check_features(features: str) -> None:
    from mosaic.config import PROBE_FEATURES

    if features not in PROBE_FEATURES:
        raise ValueError(f"unknown features {features!r}; known: {', '.join(PROBE_FEATURES)}")


def _read_weights(path: Path, remedy: str = "export the model again") -> dict:
    """The state dict of a safetensors file; a missing, truncated or foreign file is a :class:`ModelFormatError`
    naming it and saying what to do (``remedy``)."""
    from mosaic.encoders.weights import WeightsFileError, load_weights_file

    try:
        return load_weights_file(path)
    except FileNotFoundError as e:
        raise ModelFormatError(f"{path} (the weights) is missing; {remedy}") from e
    except WeightsFileError as e:
        raise ModelFormatError(f"{e}; {remedy}") from e


def _read_config(path: Path) -> dict:
    if not path.is_file():
        raise ModelFormatError(f"{path.parent} is not a mosaic model folder (no {path.name})")
    try:
        cfg = read_json(path)
    except InvalidJSONError as e:
        raise ModelFormatError(f"{e}; the folder is damaged, export it again") from e
    if not isinstance(cfg, dict) or cfg.get("format") != FORMAT:
        found = cfg.get("format") if isinstance(cfg, dict) else type(cfg).__name__
        raise ModelFormatError(f"{path}: not a mosaic model config (format {found!r})")
    if cfg.get("version") != VERSION:
        raise ModelFormatError(f"{path}: model format version {cfg.get('version')!r}; this mosaic "
                               f"({__version__}) reads version {VERSION}")
    return cfg


class Model:
    """A bundle of one method's models, one per behavior (``mosaic export``); see :func:`load_model`."""

    def __init__(self, path: str | Path) -> None:
        from mosaic.catalog import Catalog

        self.path = Path(path)
        top = self.path / "bundle.json"
        _check_inside(self.path, [top], "model folder")
        doc = _read_config(top)
        self.doc = doc
        try:
            self.method = doc["method"]
            self.catalog = Catalog.from_json(doc["catalog"], f"{top}: catalog")
            behaviors, text = doc["behaviors"], doc["text_encoder"]
            if not isinstance(behaviors, list) or not behaviors:  # a string would be taken letter by letter
                raise ModelFormatError(f"{top}: behaviors must be a non-empty list of names, got {behaviors!r:.60}")
            for b in behaviors:  # each a folder of the bundle: never a path out of it
                check_name("behavior", b, f"{top}: behaviors")
        except (KeyError, TypeError, AttributeError) as e:
            raise ModelFormatError(f"{top}: incomplete bundle ({type(e).__name__}: {e})") from e
        except UnsafeNameError as e:
            raise ModelFormatError(str(e)) from None
        if len(set(behaviors)) != len(behaviors):
            raise ModelFormatError(f"{top}: behaviors: {behaviors!r:.80} names a behavior twice")
        self.text = _text_encoder_doc(top, "text_encoder", text)
        _check_inside(self.path, [self.path / b for b in behaviors], "model folder")  # no unit linked in from out
        self.units = {b: UnitModel(self.path / b, self.path) for b in behaviors}
        _check_parts(top, doc, self.units)
        self.centring = _read_centring(top, doc, self.text["dim"])

    @property
    def behaviors(self) -> list[str]:
        return list(self.units)

    def embed(self, trials: str | Path | dict, cache_dir: str | Path | None = None,
              features: str = "unified") -> dict:
        """Representations of trials, per behavior (``features`` "fused": their fused vectors, for a classifier of
        your own; fetch takes the unified representations).

        ``trials``: a folder of new objects' recordings (raw frames, audio, time series: the saved preprocessing,
        frozen encoders and statistics are applied) -> ``{behavior: Embedded}``: a native dataset of its own
        (``mosaic_dataset.json``; no splits needed, any categories), or ``<behavior>/<object>/trial_<k>.npz``
        laid out as the trained dataset (its recording spec travels in ``bundle.json``); or model inputs
        ``{behavior: {modality: array}}`` -> ``{behavior: (n, dim) array}``."""
        _check_features(features)  # before any recording is read
        if isinstance(trials, dict):
            return {b: self.units[b].embed_inputs(x, features) for b, x in trials.items()}
        return self._embed_recordings(Path(trials), cache_dir, features)

    def _embed_recordings(self, root: Path, cache_dir, features: str) -> dict[str, Embedded]:
        from mosaic.data.raw.extract import ExtractOptions, extract_behavior
        from mosaic.data.raw.preprocess import BehaviorTiming
        from mosaic.encoders.frozen.base import load_frozen_encoder
        from mosaic.encoders.frozen.cache import FeatureCache

        ds = _new_objects(root, self.doc.get("recordings"), self.path / "bundle.json")
        out = {}
        for b in ds.behaviors():
            if b not in self.units:
                continue
            unit = self.units[b]
            frozen = unit.config["frozen_encoders"]
            encoders = {}
            for m, e in frozen.items():
                enc = load_frozen_encoder(e["id"], e["modality"], **e.get("options", {}))
                if enc.weights_hash != e["weights_hash"]:
                    raise ModelFormatError(f"{unit.path}: frozen encoder {e['id']} has weights {enc.weights_hash}, "
                                           f"the model was trained with {e['weights_hash']}")
                encoders[m] = enc
            data = extract_behavior(ds, b, encoders, FeatureCache(cache_dir), ExtractOptions(progress=False),
                                    BehaviorTiming(**unit.config["timing"]))
            if data.report.dropped_rows:  # left out as train leaves them out, never without a word
                import warnings

                warnings.warn(f"{root}: {b}: {len(data.report.dropped_rows)} trials left out (defective): "
                              f"{'; '.join(data.report.dropped_rows)}", stacklevel=3)
            out[b] = Embedded(data.objects, data.trials, unit.embed_inputs(data.modalities, features), features)
        return out

    def text_encoder(self, cache_dir: str | Path | None = None):
        """The text encoder the units were trained with (``bundle.json``'s, which every unit's equals); one of
        another dimension than recorded (a path option naming another model) is refused."""
        from mosaic.text.encoders import load_text_encoder

        enc = load_text_encoder(self.text["id"], cache_dir, **self.text["options"])
        if int(enc.dim) != self.text["dim"]:
            given = f" (options {json.dumps(self.text['options'], sort_keys=True):.120})" if self.text["options"] \
                else ""
            raise ModelFormatError(f"{self.path / 'bundle.json'}: text_encoder {self.text['id']}{given} makes "
                                   f"{enc.dim}-d embeddings, the model was trained with {self.text['dim']}-d ones")
        return enc


def _check_parts(bundle: Path, doc: dict, units: dict[str, UnitModel]) -> None:
    """Every unit is of the bundle's method and fold and (a bundle with checksums) its files are those exported
    with it: a folder mixing two exports is refused, naming the file. A bundle of an older mosaic has no checksums
    and is checked by method and fold only."""
    for b, unit in units.items():
        want = {"method": doc.get("method"), "behavior": b, "fold": doc.get("fold")}
        for k, v in want.items():
            if unit.config.get(k) != v:
                raise ModelFormatError(f"{unit.path / 'config.json'} is a unit of {k} {unit.config.get(k)!r}, "
                                       f"{bundle} of {v!r}: the folder mixes two exports; export it again")
        text = _text_encoder_doc(bundle, "text_encoder", doc.get("text_encoder"))
        if unit.text != text:  # the one fetch embeds commands with is the one the unit was trained with
            raise ModelFormatError(f"{bundle}: text_encoder {_describe_text(text)} is not the one "
                                   f"{unit.path / 'config.json'} was trained with ({_describe_text(unit.text)}): "
                                   "commands would be embedded by another model; export the folder again")
        if "units" in doc:
            _check_checksums(bundle, _get(doc["units"], b), want["fold"], unit.path)


def _describe_text(t: dict) -> str:
    return f"{t['id']} ({t['dim']}-d" + (f", options {json.dumps(t['options'], sort_keys=True):.120})" if t["options"]
                                        else ")")


def _check_checksums(bundle: Path, entry, fold, unit: Path) -> None:
    """The unit folder's files against its ``bundle.json`` entry ``{"fold", "sha256": {file: hex}}``."""
    if _get(entry, "fold") != fold:
        raise ModelFormatError(f"{bundle}: units.{unit.name} records fold {_get(entry, 'fold')!r}, the bundle is of "
                               f"fold {fold!r}; the folder is damaged, export it again")
    for f in UNIT_FILES:
        if _sha256(unit / f) != _get(entry.get("sha256"), f):
            raise ModelFormatError(f"{unit / f} is not the file exported with {bundle} (its sha256 differs from the "
                                   "one recorded): the folder mixes two exports or was changed; export it again")


def _get(d, key: str):
    """``d[key]`` where ``d`` is a mapping holding it, else None (a damaged ``bundle.json``)."""
    return d.get(key) if isinstance(d, dict) else None


@dataclass
class Centring:
    """What fetch removes before comparing (``RunConfig.fetch_centre``): per behavior the mean training target of
    the exported fold's training objects, and the mean embedding of ``generic_commands()``."""

    command_mean: np.ndarray
    target_means: dict[str, np.ndarray]


def _read_centring(path: Path, doc: dict, dim: int) -> Centring | None:
    c = doc.get("centring")  # absent: exported from a run scored uncentred, or by an older mosaic
    if c is None:
        return None
    if not isinstance(c, dict) or set(c) != {"command_mean", "target_means"} or not isinstance(c["target_means"],
                                                                                              dict):
        raise ModelFormatError(f"{path}: malformed centring (must be {{command_mean: [...], target_means: "
                               f"{{behavior: [...]}}}}, got {c!r:.60})")
    vectors = {"command_mean": c["command_mean"], **{f"target_means.{b}": v for b, v in c["target_means"].items()}}
    bad = [k for k, v in vectors.items() if not isinstance(v, list) or len(v) != dim]
    missing = [b for b in doc["behaviors"] if b not in c["target_means"]]
    other = [b for b in c["target_means"] if b not in doc["behaviors"]]
    if bad or missing or other:
        raise ModelFormatError(f"{path}: centring " + (
            f"vectors {', '.join(k.removeprefix('target_means.') for k in bad)} are not {dim}-d" if bad else
            f"has no mean for {', '.join(missing)}" if missing else
            f"has means for {', '.join(map(str, other))}, not behaviors of the bundle"))
    means = {k: _finite_vector(path, f"centring.{k}", v, dim) for k, v in vectors.items()}  # NaN: an all-NaN ranking
    return Centring(means.pop("command_mean"), {k.removeprefix("target_means."): v for k, v in means.items()})


def _new_objects(root: Path, spec: dict | None, bundle: Path):
    """The recordings of new objects at ``root``. Its own ``mosaic_dataset.json`` (version 2: its objects and
    categories, no splits needed; version 1: CY101's modalities), else trials laid out as the trained dataset's
    (``spec``: the bundle's recording spec)."""
    from mosaic.catalog import Catalog
    from mosaic.catalog.objects import ObjectInfo
    from mosaic.data.layouts.native import (
        METADATA,
        UNKNOWN_CATEGORY,
        NativeDataset,
        discover_metadata,
        read_native_metadata,
    )
    from mosaic.data.layouts.spec import spec_catalog

    if not root.is_dir():
        raise FileNotFoundError(f"{root} is not a folder of recordings")
    if (root / METADATA).is_file():
        meta = read_native_metadata(root)
        if meta["version"] == 2:
            return NativeDataset(root, spec_catalog(root / METADATA, meta, splits=False))
        names = {o for e in meta["behaviors"].values() for o in e["objects"]}
        cats = meta.get("categories", {})
        return NativeDataset(root, Catalog(objects={o: ObjectInfo(o, cats.get(o, UNKNOWN_CATEGORY), {})
                                                    for o in sorted(names)}, synonyms={}, property_types=()))
    if spec is None:
        raise FileNotFoundError(f"{root} has no {METADATA}, and {bundle} carries no recording spec to read its "
                                "trials by (it was exported from a run of another layout); describe the folder in a "
                                f"{METADATA} (docs/dataset-format.md)")
    meta = discover_metadata(root, spec)
    return NativeDataset(root, spec_catalog(root / METADATA, meta, splits=False), metadata=meta)


def candidates_of(embedded: dict[str, Embedded]) -> dict[str, dict[str, np.ndarray]]:
    """``{object: {behavior: (n_trials, dim) representations}}`` of ``Model.embed``'s output: what :func:`fetch`
    ranks. Fused vectors are not in the text space, so they are refused."""
    fused = [b for b, e in embedded.items() if e.features != "unified"]
    if fused:
        raise ValueError(f"fetch compares unified representations with the command; {', '.join(fused)} holds "
                         "fused vectors (embed with features='unified')")
    out: dict[str, dict[str, np.ndarray]] = {}
    for b, e in embedded.items():
        for o in np.unique(e.objects).tolist():
            out.setdefault(o, {})[b] = e.vectors[e.objects == o]
    return out


def load_model(path: str | Path) -> Model:
    """The bundle written by ``mosaic export`` / :func:`export_model` at ``path``; a folder whose parts disagree
    (units of another fold or checksum, sizes that do not fit the weights) is a :class:`ModelFormatError`
    naming the file."""
    return Model(path)


def fetch(command: str, candidates: dict[str, dict[str, np.ndarray]] | dict[str, Embedded], models: Model,
          text_cache: str | Path | None = None, centre: bool | None = None) -> list[dict]:
    """Rank ``candidates`` for ``command``: per behavior, the mean cosine similarity of the object's trials to the
    command's embedding; the total over behaviors orders them (best first).

    Args:
        command: what to fetch, e.g. "bring an object that is heavy".
        candidates: ``{object: {behavior: (n_trials, dim) representations}}``, or ``Model.embed``'s output
            ``{behavior: Embedded}`` (its objects are the candidates).
        models: the bundle whose text encoder embeds the command.
        text_cache: the text-embedding cache folder (None: the default one).
        centre: remove the bundle's mean training target from each behavior's representations and the mean
            generic-command embedding from the command, as the run's fetch evaluation did (None: whether the
            bundle carries a centring).

    Returns:
        ``[{"object", "total", "behaviors": {behavior: score}}]``, best first.
    """
    from mosaic.tasks.fetch import centre as remove_mean

    if not command.strip():
        raise ValueError("the command is empty; say what to fetch, e.g. \"bring an object that is heavy\"")
    centring = models.centring if centre is None or centre else None
    if centre and centring is None:
        raise ValueError(f"{models.path} carries no fetch centring (exported from a run scored uncentred, or by an "
                         "older mosaic); fetch with centre=False (--no-centre), or export the run again")
    if candidates and all(isinstance(v, Embedded) for v in candidates.values()):
        candidates = candidates_of(candidates)
    if not any(len(r) for per_b in candidates.values() for r in per_b.values()):
        raise ValueError("no candidates to rank: no object with a trial of the model's behaviors "
                         f"({', '.join(models.behaviors)}); check the trials with mosaic data check")
    q = np.asarray(models.text_encoder(text_cache).encode([command])[0], np.float32)
    q = q / max(float(np.linalg.norm(q)), 1e-12)
    if centring is not None:
        unknown = sorted({b for per_b in candidates.values() for b in per_b} - set(centring.target_means))
        if unknown:
            raise ValueError(f"no centring for behavior {', '.join(unknown)}: {models.path} has "
                             f"{', '.join(centring.target_means)}")
        q = remove_mean(q, centring.command_mean)
    means = centring.target_means if centring is not None else {}  # no mean: the representation as it is
    rows = []
    for o, per_b in candidates.items():
        scores = {b: round(float((remove_mean(np.asarray(r, np.float32), means.get(b)) @ q).mean()), 6)
                  for b, r in per_b.items()}
        rows.append({"object": o, "total": round(sum(scores.values()), 6), "behaviors": scores})
    return sorted(rows, key=lambda r: -r["total"])


# --- writing ---------------------------------------------------------------------------------------------------
def _frozen_encoders(cfg, rs, behavior: str) -> dict[str, dict]:
    from mosaic.data.raw.extract import ExtractOptions, _encoders

    out = {}
    encs = _encoders(rs, [behavior], cfg.dataset.vision_encoder, cfg.dataset.audio_encoder, ExtractOptions(),
                     cfg.dataset.vision_options, cfg.dataset.audio_options)
    for m, enc in encs.items():
        declared = rs.frozen_encoder(m)
        name = declared if declared else (cfg.dataset.vision_encoder if rs.modality_kind(m) == "frames"
                                          else cfg.dataset.audio_encoder)
        options = {} if declared else dict(cfg.dataset.vision_options if rs.modality_kind(m) == "frames"
                                           else cfg.dataset.audio_options)
        out[m] = {"id": name, "modality": "vision" if rs.modality_kind(m) == "frames" else "audio",
                  "weights_hash": enc.weights_hash, "dim": enc.dim, "options": options}
    return out


def export_model(run_path: str | Path, out: str | Path, method: str | None = None, fold: int | None = None) -> Path:
    """Bundle one method's models of a run, one per behavior, into ``out``: a folder :func:`load_model` and
    ``mosaic fetch --model`` read.

    Args:
        run_path: a trained run.
        out: the model folder to write (an earlier export there is replaced; any other folder is refused).
        method: the method to export (default: the run's first).
        fold: the fold whose models are exported (default: an ``--all-objects`` run's single fold, else 0).

    Returns:
        ``out``.

    The bundle is written into a staging folder beside ``out`` and renamed into place only once complete (an
    existing export is moved aside, replaced, then deleted), under a lock: an export that fails or is killed
    leaves ``out`` as it was, and a second export to the same folder meanwhile is refused."""
    from mosaic.data.loading import open_recordings
    from mosaic.rundir import RunDir, load_run_config
    from mosaic.text.encoders import load_text_encoder

    run = RunDir(run_path)
    cfg = load_run_config(run_path)
    method = method or (run.methods() or [None])[0]
    if method is None or method not in run.methods():
        raise FileNotFoundError(f"{run_path} holds no trained method {method!r} (has: {run.methods()})")
    units = run.trained_units(method)
    fold = (0 if cfg.all_objects or 0 in units else min(units)) if fold is None else fold
    if fold not in units:
        raise ValueError(f"{run_path}: {method} has no fold {fold} (trained: {sorted(units)})")
    catalog = run.catalog()
    from mosaic.registry import LAYOUTS

    rs = open_recordings(cfg.dataset.layout, cfg.dataset.root) if LAYOUTS.get(cfg.dataset.layout).recordings else None
    text = load_text_encoder(cfg.train.text_encoder, cfg.text_cache if cfg.text_cache and Path(cfg.text_cache).is_dir()
                             else None, **cfg.train.text_encoder_options)
    text_info = {"id": cfg.train.text_encoder, "dim": int(text.dim), "options": dict(cfg.train.text_encoder_options)}
    out = Path(out)
    behaviors = [b for b in catalog.behavior_names if b in units[fold]]
    target = Path(os.path.abspath(out))  # its parent holds the staging folder, whatever the working directory
    with _export_lock(target), _staging(target) as stage:
        doc = {"format": FORMAT, "version": VERSION, "mosaic_version": __version__, "method": method, "fold": fold,
               "behaviors": behaviors, "text_encoder": text_info, "catalog": catalog.to_json(),
               "units": {b: _export_unit(run, cfg, rs, catalog, method, fold, b, text_info, stage / b)
                         for b in behaviors}}
        if getattr(rs, "version", None) == 2:  # a native dataset's own: new objects' trials are read by its spec
            from mosaic.data.layouts.native import recording_spec

            doc["recordings"] = recording_spec(rs.metadata)
        if cfg.fetch_centre:
            doc["centring"] = _centring(cfg, run, catalog, text, behaviors, fold)
        write_json(stage / "bundle.json", doc)
        _replace_folder(stage, target)
    return out


def _export_unit(run, cfg, rs, catalog, method: str, fold: int, b: str, text_info: dict, d: Path) -> dict:
    """Write behavior ``b``'s unit folder ``d``; its entry in ``bundle.json`` (fold, sha256 of each file)."""
    base = run.unit(method, fold, b)
    info = run.unit_info(method, fold, b).to_json()
    spec = run.method_config(method)
    cfg_doc = {"format": FORMAT, "version": VERSION, "mosaic_version": __version__, "method": method,
               "behavior": b, "behavior_display": catalog.behaviors.get(b, b), "fold": fold,
               "model": spec["train"]["model"], "modalities": info["modalities"],
               "input_shapes": info["input_shapes"],
               "modality_kinds": {m: rs.modality_kind(m) for m in info["modalities"]} if rs is not None else {},
               "frozen_encoders": _frozen_encoders(cfg, rs, b) if rs is not None else {},
               "timing": rs.timing(b).to_json() if rs is not None else None, "text_encoder": text_info,
               "standardisation": info["standardisation"], "input_transforms": info.get("input_transforms", {}),
               "training_objects": info["training_objects"], "train": spec["train"],
               "dataset": {"name": catalog.name, "layout": cfg.dataset.layout}}
    d.mkdir(parents=True)
    write_json(d / "config.json", cfg_doc)
    weights = base.with_suffix(".safetensors")
    _read_weights(weights, f"delete {base.with_suffix('.npz')} and run mosaic train again to retrain the unit")
    (d / "model.safetensors").write_bytes(weights.read_bytes())
    write_text(d / "README.md", _model_card(cfg_doc, catalog, _metrics(run, method), centred=cfg.fetch_centre))
    return {"fold": fold, "sha256": {f: _sha256(d / f) for f in UNIT_FILES}}


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def _aside(out: Path, what: str) -> Path:
    """The hidden folder beside ``out`` an export stages into (``new``) or moves the previous export to (``old``)."""
    return out.parent / f".{out.name}.export-{what}"


@contextmanager
def _export_lock(out: Path) -> Iterator[None]:
    """Hold ``.<out>.export-lock`` beside ``out`` for the whole export; a second export to ``out`` is refused."""
    from filelock import FileLock, Timeout

    out.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(_aside(out, "lock")), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise ValueError(f"another export to {out} is under way (it holds {lock.lock_file}); wait for it to end, "
                         "or export to another --out") from None
    try:
        yield
    finally:
        lock.release()


@contextmanager
def _staging(out: Path) -> Iterator[Path]:
    """A fresh staging folder beside ``out`` (removed afterwards, whatever happens). Run under the export lock, it
    first clears what a killed export left: a previous export moved aside and not replaced goes back to ``out``."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} is a file; export to a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "bundle.json").is_file():
        raise ValueError(f"{out} is a folder that holds no model (no bundle.json); an export replaces its folder "
                         "whole: export to a new or empty folder")
    stage, old = _aside(out, "new"), _aside(out, "old")
    if old.is_dir() and not out.exists():
        os.rename(old, out)
    for leftover in (old, stage):
        shutil.rmtree(leftover, ignore_errors=True)
    stage.mkdir()
    try:
        yield stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _replace_folder(stage: Path, out: Path) -> None:
    """Put the complete ``stage`` in place of ``out``: the old export aside, the new one in (one rename each), the
    old one deleted."""
    old = _aside(out, "old")
    if out.exists():
        os.rename(out, old)
    try:
        os.rename(stage, out)
    except BaseException:
        if old.exists():  # the previous export back in place (killed here, the next export puts it back)
            os.rename(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)


def _centring(cfg, run, catalog, encoder, behaviors: list[str], fold: int) -> dict:
    """The exported fold's fetch centring, the means ``evaluate_fetch`` removes (from training targets and generic
    commands only)."""
    from mosaic.tasks.fetch import TargetSide, trained_objects

    side = TargetSide(cfg, encoder, trained_objects(run) or catalog.names, behaviors, catalog)
    return {"command_mean": side.command_mean.tolist(),
            "target_means": {b: side.train_mean(fold, b).tolist() for b in behaviors}}


def _metrics(run, method: str) -> list[dict]:
    rows = []
    for name in ("category", "fetch"):
        try:
            rows += [dict(r, task=name) for r in run.read_rows(name) if r.get("method") == method]
        except (FileNotFoundError, ValueError):
            pass
    return rows


def _model_card(cfg: dict, catalog, metrics: list[dict], centred: bool = False) -> str:
    """A unit's README; ``centred``: its bundle carries the fetch centring (``bundle.json``)."""
    b = cfg["behavior"]
    tr = cfg["train"]
    lines = [f"# mosaic model: {cfg['method']}, behavior {b} ({cfg['behavior_display']})", "",
             f"Dataset **{catalog.name}** ({cfg['dataset']['layout']} layout): {len(catalog.names)} objects of "
             f"{len(catalog.categories)} categories; property types {', '.join(catalog.property_types)}.",
             f"Trained on {len(cfg['training_objects'])} objects (fold {cfg['fold']}).", "",
             "## Inputs", ""]
    for m in cfg["modalities"]:
        enc = cfg["frozen_encoders"].get(m)
        lines.append(f"* `{m}` {cfg['modality_kinds'].get(m, '')} -> model input {cfg['input_shapes'][m]}"
                     + (f", frozen encoder {enc['id']} (weights {enc['weights_hash']})" if enc else ""))
    lines += ["", "## Training", "",
              f"fusion {cfg['model']['fusion']}, dim {cfg['model']['dim']}, {tr['epochs']} epochs, batch "
              f"{tr['batch_size']}, lr {tr['lr']}, loss {tr['loss']}, descriptions {tr['descriptions_recipe']}, "
              f"seed {tr['seed']}; text encoder {cfg['text_encoder']['id']} ({cfg['text_encoder']['dim']}-d).", "",
              *(["Fetch with this bundle is scored centred (the run's `fetch_centre`): `bundle.json` carries the "
                 "fold's mean training target per behavior and the mean generic-command embedding.", ""]
                if centred else []),
              "## Metrics of the run", ""]
    mine = [r for r in metrics if r.get("behavior") in (b, "all") or r.get("task") == "fetch"]
    if not mine:
        lines.append("(not evaluated)")
    for r in mine[:40]:
        if r["task"] == "category":
            read = {"fused": " on the fused vectors", "unified": " on the unified representations"}.get(
                r.get("features"), "")
            lines.append(f"* category, {r['behavior']}, {r['probe']} probe{read}: {r['mean']}%")
        elif r.get("wording") == "original":
            scored = {True: " (centred)", False: " (uncentred)"}.get(r.get("centred"), "")
            lines.append(f"* fetch {r['level']}, {r['condition']}: target {r['target']}%{scored}")
    lines += ["", f"mosaic {cfg['mosaic_version']}; load with `mosaic.load_model(<bundle folder>)`.", ""]
    return "\n".join(lines)
