"""``mosaic export``: a run's models bundled into a model folder, staged and renamed into place
under a lock."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mosaic import __version__
from mosaic.artifacts.card import bundle_card
from mosaic.artifacts.checks import (
    FORMAT,
    UNIT_FILES,
    VERSION,
    _read_weights,
    _sha256,
)
from mosaic.io import read_json, write_json, write_text


def _frozen_encoders(cfg, rs, behavior: str) -> dict[str, dict]:
    from mosaic.data.raw.extract import ExtractOptions, _encoders
    from mosaic.encoders.hub import hub_options

    out = {}
    opts = ExtractOptions(hub=hub_options(cfg.compute))
    encs = _encoders(rs, [behavior], cfg.dataset.vision_encoder, cfg.dataset.audio_encoder, opts,
                     cfg.dataset.vision_options, cfg.dataset.audio_options)
    for m, enc in encs.items():
        declared = rs.frozen_encoder(m)
        name = declared if declared else (cfg.dataset.vision_encoder if rs.modality_kind(m) == "frames"
                                          else cfg.dataset.audio_encoder)
        options = {} if declared else dict(cfg.dataset.vision_options if rs.modality_kind(m) == "frames"
                                           else cfg.dataset.audio_options)
        out[m] = {**portable_encoder(name, enc, options), "modality": "vision" if rs.modality_kind(m) == "frames"
                  else "audio", "dim": enc.dim}
    return out


#: encoder options that say where weights lie on this machine: never in a bundle (given at load time)
LOCAL_OPTIONS = ("path", "cache_dir", "allow_download")


def portable_encoder(name: str, enc, options: dict) -> dict:
    """What a bundle records of an encoder: its portable id (``enc.id`` for a family member such as
    ``hf:org/name``, else the registered name), revision and weights hash, and its options without
    the machine-local ones (``LOCAL_OPTIONS``): never an absolute path."""
    from mosaic.registry import FROZEN_ENCODERS, TEXT_ENCODERS

    family = FROZEN_ENCODERS.family_of(name) or TEXT_ENCODERS.family_of(name)
    doc = {"id": enc.id if family else name, "options": {k: v for k, v in options.items() if k not in LOCAL_OPTIONS}}
    if getattr(enc, "weights_hash", None):
        doc["weights_hash"] = enc.weights_hash
    if getattr(enc, "revision", None):
        doc["revision"] = enc.revision
    return doc


def export_model(run_path: str | Path, out: str | Path, method: str | None = None, fold: int | None = None) -> Path:
    """Bundle one method's models of a run, one per behavior, into ``out``: a folder
    :func:`load_model` and ``mosaic fetch --model`` read.

    Args:
        run_path: a trained run. out: the model folder to write (an earlier export there is
        replaced; any other folder is refused). method: the method to export (default: the run's
        first). fold: the fold whose models are exported (default: an ``--all-objects`` run's single
        fold, else 0).

    Returns:
        ``out``.

    The bundle is written into a staging folder beside ``out`` and renamed into place only once
    complete (an existing export is moved aside, replaced, then deleted), under a lock: an export
    that fails or is killed leaves ``out`` as it was, and a second export to the same folder
    meanwhile is refused."""
    from mosaic.data.loading import get_layout, open_recordings
    from mosaic.rundir import RunDir, load_run_config
    from mosaic.text.encoders import run_text_encoder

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
    layout = get_layout(cfg.dataset.layout)
    rs = open_recordings(layout.name, cfg.dataset.root) if layout.recordings else None
    text = run_text_encoder(cfg, cfg.text_cache if cfg.text_cache and Path(cfg.text_cache).is_dir() else None)
    text_info = {**portable_encoder(cfg.train.text_encoder, text.encoder, dict(cfg.train.text_encoder_options)),
                 "dim": int(text.dim)}
    out = Path(out)
    behaviors = [b for b in catalog.behavior_names if b in units[fold]]
    target = Path(os.path.abspath(out))  # its parent holds the staging folder, whatever the working directory
    with _export_lock(target), _staging(target) as stage:
        doc = {"format": FORMAT, "version": VERSION, "mosaic_version": __version__, "method": method, "fold": fold,
               "behaviors": behaviors, "text_encoder": text_info, "catalog": catalog.to_json(),
               "units": {b: _export_unit(run, cfg, rs, catalog, method, fold, b, text_info, stage / b)
                         for b in behaviors}}
        spec = rs.recording_spec() if rs is not None else None
        if spec is not None or (rs is not None and layout.new_objects is not None):
            # new objects' trials are read by it: the layout's new_objects (Model.embed)
            doc["recordings"] = {**(spec or {}), "layout": cfg.dataset.layout}
        if cfg.fetch_centre:
            doc["centring"] = _centring(cfg, run, catalog, text, behaviors, fold)
        from mosaic.artifacts.scoring import export_scoring

        scoring = export_scoring(run, cfg, method, fold, text, catalog, behaviors, stage)
        if scoring is not None:  # the calibrated scorer and active fetch (mosaic train --calibration)
            doc["scoring"] = scoring
        write_json(stage / "bundle.json", doc)
        write_text(stage / "README.md", bundle_card(doc, {b: read_json(stage / b / "config.json") for b in behaviors},
                                                    _metrics(run, method)))
        _replace_folder(stage, target)
    return out


def _export_unit(run, cfg, rs, catalog, method: str, fold: int, b: str, text_info: dict, d: Path) -> dict:
    """Write behavior ``b``'s unit folder ``d``; its entry in ``bundle.json`` (fold, sha256 of each
    file)."""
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


def _aside(out: Path, what: str) -> Path:
    """The hidden folder beside ``out`` an export stages into (``new``) or moves the previous export
    to (``old``)."""
    return out.parent / f".{out.name}.export-{what}"


@contextmanager
def _export_lock(out: Path) -> Iterator[None]:
    """Hold ``.<out>.export-lock`` beside ``out`` for the whole export; a second export to ``out``
    is refused."""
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
    """A fresh staging folder beside ``out`` (removed afterwards, whatever happens). Run under the
    export lock, it first clears what a killed export left: a previous export moved aside and not
    replaced goes back to ``out``."""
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
    """Put the complete ``stage`` in place of ``out``: the old export aside, the new one in (one
    rename each), the old one deleted."""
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
    """The exported fold's fetch centring, the means ``evaluate_fetch`` removes (from training
    targets and generic commands only)."""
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
