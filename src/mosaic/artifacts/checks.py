"""A model folder's checks: every field of its configs against its weights, its units and the rules
of its format (names, links, finite statistics, sizes); a folder that fails one is a
:class:`ModelFormatError` naming the file and field."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic import __version__
from mosaic.io import InvalidJSONError, read_json
from mosaic.names import UnsafeNameError, check_name

FORMAT = "mosaic-model"
VERSION = 1
#: the files of a unit folder whose checksums ``bundle.json`` records (its README is only a
#: description)
UNIT_FILES = ("config.json", "model.safetensors")


class ModelFormatError(ValueError):
    """A model folder of another format or version, or whose weights do not fit its config."""


def _check_inside(root: Path, paths, what: str) -> None:
    """Each of ``paths`` resolves inside ``root`` (a link out of a model folder is refused, naming
    it): a model folder is self-contained."""
    top = root.resolve()
    for p in paths:
        if os.path.lexists(p) and not Path(os.path.realpath(p)).is_relative_to(top):
            raise ModelFormatError(f"{p} leads out of its {what} {root} (to {os.path.realpath(p)}): a model folder "
                                   "holds its own files; copy them in instead of linking them")


def _check_modality_fields(path: Path, cfg: dict, modalities: list) -> None:
    """The fields keyed by modality name the modalities of the unit, each once: ``modalities``
    (safe, distinct names), ``input_shapes`` and ``standardisation`` (exactly those),
    ``input_transforms`` (registered transforms of some of them), ``frozen_encoders`` and
    ``modality_kinds`` (of some of them)."""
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
    """The length of a modality's standardisation statistics: its features (a vector's size, a
    series' last axis; ``mosaic.data.transforms.apply_standardization``)."""
    return int(shape[0]) if len(shape) == 1 else int(shape[-1])


def _finite_vector(path: Path, field: str, v, n: int | None = None, why: str = "") -> np.ndarray:
    """``v`` as a float32 vector: a list of (``n``) numbers, each finite as float32; else a
    ModelFormatError."""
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
    """Modality ``m``'s training mean and std: ``n`` finite numbers each (the features
    ``input_shapes`` gives it), every std > 0."""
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
    """A text encoder's record ``{id, dim, options}`` (options {} where absent; ``weights_hash`` and
    ``revision`` where recorded), checked for its types."""
    if not isinstance(doc, dict) or not set(doc) <= {"id", "dim", "options", "weights_hash", "revision"}:
        raise ModelFormatError(f"{path}: {field} must be {{id, dim, options}}, got {doc!r:.60}")
    for key in ("weights_hash", "revision"):
        if key in doc and not (isinstance(doc[key], str) and doc[key]):
            raise ModelFormatError(f"{path}: {field}.{key} must be a non-empty string, got {doc[key]!r:.40}")
    if not isinstance(doc.get("id"), str) or not doc["id"]:
        raise ModelFormatError(f"{path}: {field}.id must name a text encoder, got {doc.get('id')!r:.40}")
    _positive_int(path, f"{field}.dim", doc.get("dim"))
    options = doc.get("options", {})
    if not isinstance(options, dict):
        raise ModelFormatError(f"{path}: {field}.options must be a mapping, got {options!r:.40}")
    return {"id": doc["id"], "dim": doc["dim"], "options": options,
            **{k: doc[k] for k in ("weights_hash", "revision") if k in doc}}


def _positive_int(path: Path, field: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise ModelFormatError(f"{path}: {field} must be an integer > 0, got {v!r:.40}")


def _check_sizes(folder: Path, input_shapes: dict, text_dim, model_cfg, timing) -> None:
    """A unit's sizes (model.dim, model.hidden, fusion heads, input_shapes, text_encoder.dim:
    integers > 0) and timing (bounded: mosaic.data.layouts.recordings.timing_problem), then the
    model they make compared, tensor by tensor, with the shapes the weights' safetensors header
    declares; each a one-line ModelFormatError naming the file and field."""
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
    """The model the config makes, built on the meta device (shapes, no memory), against the
    weights' header."""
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
    """The state dict of a safetensors file; a missing, truncated or foreign file is a
    :class:`ModelFormatError` naming it and saying what to do (``remedy``)."""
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


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_parts(bundle: Path, doc: dict, units: dict) -> None:
    """Every unit is of the bundle's method and fold and (a bundle with checksums) its files are
    those exported with it: a folder mixing two exports is refused, naming the file. A bundle of an
    older mosaic has no checksums and is checked by method and fold only."""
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
    """The unit folder's files against its ``bundle.json`` entry ``{"fold", "sha256": {file:
    hex}}``."""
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
    """What fetch removes before comparing (``RunConfig.fetch_centre``): per behavior the mean
    training target of the exported fold's training objects, and the mean embedding of
    ``generic_commands()``."""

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
