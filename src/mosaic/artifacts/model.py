"""Loading a model folder and using it: :class:`Model` (a bundle of one method's units),
:meth:`Model.embed` for new objects' recordings, :func:`fetch` to rank them for a command."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.artifacts.checks import (
    UNIT_FILES,
    ModelFormatError,
    _check_features,
    _check_inside,
    _check_modality_fields,
    _check_parts,
    _check_sizes,
    _read_centring,
    _read_config,
    _read_weights,
    _standardisation,
    _stats_length,
    _text_encoder_doc,
)
from mosaic.names import UnsafeNameError, check_name


@dataclass
class Embedded:
    """One behavior's trials embedded by a model: one row per (object, trial).

    Attributes:
        vectors: ``(n, dim)``: the unified representations (``features`` "unified", what fetch
        compares with a
            command) or the fused vectors before the head ("fused": ``Model.embed(...,
            features="fused")``).
    """

    objects: np.ndarray
    trials: np.ndarray
    vectors: np.ndarray
    features: str = "unified"


class UnitModel:
    """One behavior's trained model with its preprocessing: :meth:`embed` maps model inputs to
    representations."""

    def __init__(self, path: str | Path, root: str | Path | None = None) -> None:
        """``root``: the model folder the unit belongs to (its files may link within it, never out
        of it; default: the unit folder itself)."""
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
        # sizes checked against the weights' header before anything is allocated (a "dim": 20000
        # took 9.8 GB)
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
        """``(n, text_dim)`` L2-normalised representations of model inputs ``{modality: (n,
        *input_shape)}`` (feature vectors, preprocessed time series), standardised with the training
        statistics; ``features`` "fused": their fused vectors instead (``(n, fusion.out_dim)``, the
        head's input: what the run's category probes read by default)."""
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


class Model:
    """A bundle of one method's models, one per behavior (``mosaic export``); see
    :func:`load_model`."""

    def __init__(self, path: str | Path, encoder_paths: dict[str, str | Path] | None = None,
                 hub_cache: str | Path | None = None, allow_download: bool = False) -> None:
        """``encoder_paths``: local copies of the bundle's encoders, by the portable id it records
        (``{"hf:org/name": DIR, "sentence-transformers": DIR}``); the others are found by id (the
        Hub cache ``hub_cache``, downloaded only when ``allow_download``). Every encoder's weights
        hash is checked against the one recorded."""
        from mosaic.catalog import Catalog

        self.sources = EncoderSources(dict(encoder_paths or {}), hub_cache, allow_download)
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
        from mosaic.artifacts.scoring import read_scoring

        self.scoring = read_scoring(self.path, doc, self.text["dim"])  # None: exported without calibration models

    @property
    def behaviors(self) -> list[str]:
        return list(self.units)

    def save_pretrained(self, out: str | Path) -> Path:
        """This bundle written to the folder ``out``, its files only, with its model card
        (``mosaic.artifacts.hub.save_pretrained``); ``out``, which ``load_model`` reads and
        ``mosaic push`` uploads."""
        from mosaic.artifacts.hub import save_pretrained

        return save_pretrained(self, out)

    def embed(self, trials: str | Path | dict, cache_dir: str | Path | None = None,
              features: str = "unified") -> dict:
        """Representations of trials, per behavior (``features`` "fused": their fused vectors, for a
        classifier of your own; fetch takes the unified representations).

        ``trials``: a folder of new objects' recordings (raw frames, audio, time series: the saved
        preprocessing, frozen encoders and statistics are applied) -> ``{behavior: Embedded}``: a
        native dataset of its own (``mosaic_dataset.json``; no splits needed, any categories), or
        ``<behavior>/<object>/trial_<k>.npz`` (or ``trial_<k>/`` folders of files) laid out as the
        trained dataset (its recording spec travels in ``bundle.json``); a LeRobot dataset with its
        ``mosaic_lerobot.json``; or model inputs ``{behavior: {modality: array}}`` ->
        ``{behavior: (n, dim) array}``."""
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
                enc = self.sources.found(e, lambda e=e: load_frozen_encoder(
                    e["id"], e["modality"], hub=self.sources.hub(e), **self.sources.options(e)))
                check_weights(unit.path / "config.json", "frozen encoder", e, enc.weights_hash)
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
        """The text encoder the units were trained with (``bundle.json``'s, which every unit's
        equals); one of another dimension than recorded (a path option naming another model) is
        refused."""
        from mosaic.text.encoders import load_text_encoder

        enc = self.sources.found(self.text, lambda: load_text_encoder(
            self.text["id"], cache_dir, hub=self.sources.hub(self.text), **self.sources.options(self.text)))
        check_weights(self.path / "bundle.json", "text_encoder", self.text, enc.weights_hash)
        if int(enc.dim) != self.text["dim"]:
            given = f" (options {json.dumps(self.text['options'], sort_keys=True):.120})" if self.text["options"] \
                else ""
            raise ModelFormatError(f"{self.path / 'bundle.json'}: text_encoder {self.text['id']}{given} makes "
                                   f"{enc.dim}-d embeddings, the model was trained with {self.text['dim']}-d ones")
        return enc


@dataclass
class EncoderSources:
    """Where a loaded bundle's encoders come from on this machine: local copies by portable id, the
    Hub cache, whether downloads are allowed."""

    paths: dict[str, str | Path]
    hub_cache: str | Path | None = None
    allow_download: bool = False

    def options(self, doc: dict) -> dict:
        """The recorded options, and the local copy given for the encoder as ``path``."""
        given = self.paths.get(doc["id"])
        return {**doc.get("options", {}), **({"path": str(given)} if given is not None else {})}

    def hub(self, doc: dict) -> dict:
        """Where Hub weights come from (given to the encoders that take them): the Hub cache,
        whether to download, the recorded revision."""
        return {"cache_dir": None if self.hub_cache is None else str(self.hub_cache),
                "allow_download": self.allow_download, "revision": doc.get("revision")}

    def found(self, doc: dict, load):
        """``load()``, a missing encoder told as: which id, and how to give its local copy."""
        try:
            return load()
        except FileNotFoundError as e:
            raise FileNotFoundError(f"encoder {doc['id']} of the model is not found on this machine ({e}); give its "
                                    f"local copy: load_model(..., encoder_paths={{{doc['id']!r}: DIR}}) or mosaic "
                                    f"fetch --encoder-path {doc['id']}=DIR") from e


def check_weights(where: Path, kind: str, doc: dict, got: str | None) -> None:
    """A ModelFormatError naming both hashes when an encoder's weights are not the recorded ones
    (a bundle of no recorded hash is not checked)."""
    want = doc.get("weights_hash")
    if want and got != want:
        raise ModelFormatError(f"{where}: {kind} {doc['id']} found here has weights {got}, the model was trained "
                               f"with weights {want}: another copy or version of the encoder; give the one it was "
                               f"trained with (load_model(..., encoder_paths={{{doc['id']!r}: DIR}}))")


def _new_objects(root: Path, spec: dict | None, bundle: Path):
    """The recordings of new objects at ``root``. A LeRobot dataset (``meta/info.json``) by its
    own mapping file; its own ``mosaic_dataset.json`` (version 2: its objects and categories, no
    splits needed; version 1: CY101's modalities), else trials read as the trained dataset's
    (``spec``: the bundle's recording spec; its ``layout``'s ``new_objects`` reads them, the native
    layout's where it names none)."""
    from mosaic.catalog import Catalog
    from mosaic.catalog.objects import ObjectInfo
    from mosaic.data.layouts.native import (
        METADATA,
        UNKNOWN_CATEGORY,
        NativeDataset,
        read_native_metadata,
    )
    from mosaic.data.layouts.spec import spec_catalog
    from mosaic.data.loading import get_layout
    from mosaic.registry import LAYOUTS

    if not root.is_dir():
        raise FileNotFoundError(f"{root} is not a folder of recordings")
    from mosaic.data.layouts.lerobot import LeRobotDataset, is_lerobot

    if is_lerobot(root):  # a LeRobot dataset of new episodes, with its own mapping file
        return LeRobotDataset(root, splits=False)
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
    layout = spec.get("layout", "native") if isinstance(spec, dict) else None  # no layout: the native one's spec
    if not isinstance(layout, str):
        raise ModelFormatError(f"{bundle}: recordings must be a mapping naming its layout, got {spec!r:.60}")
    if layout not in LAYOUTS:
        raise ModelFormatError(f"{bundle}: the model was trained on the {layout!r} layout, which this mosaic does not "
                               f"have (is the plugin that adds it installed?); layouts: {', '.join(LAYOUTS.names())}")
    reader = get_layout(layout).new_objects
    if reader is None:
        raise ModelFormatError(f"{bundle}: the {layout} layout reads no folder of new objects; describe the folder "
                               f"in a {METADATA} (docs/dataset-format.md)")
    return reader(root, spec)


def candidates_of(embedded: dict[str, Embedded]) -> dict[str, dict[str, np.ndarray]]:
    """``{object: {behavior: (n_trials, dim) representations}}`` of ``Model.embed``'s output: what
    :func:`fetch` ranks. Fused vectors are not in the text space, so they are refused."""
    fused = [b for b, e in embedded.items() if e.features != "unified"]
    if fused:
        raise ValueError(f"fetch compares unified representations with the command; {', '.join(fused)} holds "
                         "fused vectors (embed with features='unified')")
    out: dict[str, dict[str, np.ndarray]] = {}
    for b, e in embedded.items():
        for o in np.unique(e.objects).tolist():
            out.setdefault(o, {})[b] = e.vectors[e.objects == o]
    return out


def load_model(path: str | Path, revision: str | None = None, cache_dir: str | Path | None = None,
               local_files_only: bool = False, token: str | bool | None = None, *,
               encoder_paths: dict[str, str | Path] | None = None, hub_cache: str | Path | None = None,
               allow_download: bool = False) -> Model:
    """The bundle written by ``mosaic export`` / :func:`export_model` / :meth:`Model.save_pretrained`.

    Args:
        path: a bundle folder, or a Hub repository ``user/repo`` (see
            ``mosaic.artifacts.hub.resolve_bundle``).
        revision, cache_dir, local_files_only, token: the repository's branch, tag or commit, the Hub
            cache it is read through, whether to read the cache only (offline), the Hub token.
        encoder_paths: local copies of the bundle's encoders by portable id (``{"hf:org/name": DIR}``).
        hub_cache: the Hub cache its encoders are found in (default: ``cache_dir``).
        allow_download: whether missing encoder weights may be downloaded.

    Returns:
        The :class:`Model`. A folder whose parts disagree (units of another fold or checksum, sizes
        that do not fit the weights) is a :class:`ModelFormatError` naming the file; an encoder whose
        weights hash differs from the recorded one is refused when used, naming both hashes."""
    from mosaic.artifacts.hub import resolve_bundle

    folder = resolve_bundle(path, revision, cache_dir, local_files_only, token)
    return Model(folder, encoder_paths, hub_cache if hub_cache is not None else cache_dir, allow_download)


def fetch(command: str, candidates: dict[str, dict[str, np.ndarray]] | dict[str, Embedded] | list[str],
          models: Model, text_cache: str | Path | None = None, centre: bool | None = None, *, policy: str = "all",
          perform: Callable[[str, str], np.ndarray | dict | None] | None = None, budget: int | None = None,
          confidence: float | None = None, min_gain: float | None = None,
          budget_share: float | None = None) -> list[dict]:
    """Rank ``candidates`` for ``command``: per behavior, the mean cosine similarity of the object's
    trials to the command's embedding; the total over behaviors orders them (best first).

    Args:
        command: what to fetch, e.g. "bring an object that is heavy". candidates: ``{object:
        {behavior: (n_trials, dim) representations}}``, or ``Model.embed``'s output
            ``{behavior: Embedded}`` (its objects are the candidates).
        models: the bundle whose text encoder embeds the command. text_cache: the text-embedding
        cache folder (None: the default one). centre: remove the bundle's mean training target from
        each behavior's representations and the mean
            generic-command embedding from the command, as the run's fetch evaluation did (None:
            whether the bundle carries a centring).

        policy: ``all`` (every behavior's trials, Algorithm 2) or ``active``: the bundle's
            calibrated score model (exported from a run with calibration models) chooses the
            interactions by expected information gain (``mosaic.tasks.active``) until the top
            posterior reaches ``confidence``, ``budget`` interactions or ``budget_share`` of every
            one were made, or no interaction is expected to raise the top posterior by
            ``min_gain`` (None: ``mosaic.tasks.active.StopRule``'s defaults, the CLI's).
        perform: active only: ``(candidate, behavior) -> trial`` performs an interaction (a robot):
            the trial's unified representation ``(dim,)``, or its model inputs ``{modality:
            array}`` (one trial, embedded by the behavior's unit), or None (it cannot be done).
            Without it the candidates' recorded trials are read, one per interaction; with it
            ``candidates`` may be just the candidates' names.

    Returns:
        ``[{"object", "total", "behaviors": {behavior: score}}]``, best first; active: also each
        row's ``posterior``, its ``behaviors`` the interactions performed on it (their log ratios).
    """
    from mosaic.tasks.fetch import centre as remove_mean

    if not command.strip():
        raise ValueError("the command is empty; say what to fetch, e.g. \"bring an object that is heavy\"")
    if policy not in ("all", "active"):
        raise ValueError(f"unknown policy {policy!r}; known: all, active")
    if policy == "active":
        from mosaic.tasks.active import StopRule

        given = {"budget": budget, "budget_share": budget_share, "confidence": confidence, "min_gain": min_gain}
        return _active(command, candidates, models, text_cache, perform,
                       StopRule(**{k: v for k, v in given.items() if v is not None}))
    if perform is not None:
        raise ValueError("perform is the active policy's: fetch with policy='active'")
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


def _active(command: str, candidates, models: Model, text_cache, perform, rule) -> list[dict]:
    """``fetch``'s active policy (``mosaic.artifacts.scoring.active_fetch``)."""
    from mosaic.artifacts.scoring import active_fetch

    if models.scoring is None:
        raise ValueError(f"{models.path} carries no calibrated score model: train the run's calibration models "
                         "(mosaic.train_calibration(RUN), or mosaic train --calibration with the run's settings) and "
                         "export it again")
    if isinstance(candidates, dict) and candidates and all(isinstance(v, Embedded) for v in candidates.values()):
        candidates = candidates_of(candidates)
    names = list(candidates)
    if len(names) < 2:
        raise ValueError("active fetch needs at least two candidates")
    read = {o: {b: 0 for b in models.behaviors} for o in names}

    def trial(o: str, b: str):
        if perform is not None:
            got = perform(o, b)
            if isinstance(got, dict):  # one trial's model inputs
                got = models.units[b].embed_inputs({m: np.asarray(x)[None] for m, x in got.items()})[0]
            return None if got is None else np.asarray(got, np.float64)
        rows = candidates[o].get(b) if isinstance(candidates, dict) else None
        if rows is None or read[o][b] >= len(rows):
            return None
        read[o][b] += 1
        return np.asarray(rows[read[o][b] - 1], np.float64)

    q = np.asarray(models.text_encoder(text_cache).encode([command])[0], np.float64)
    return active_fetch(command, q, names, models.behaviors, models.scoring, models.catalog, trial, rule)


# --- writing
# ---------------------------------------------------------------------------------------------------
