"""End-to-end runs: train MOSAIC per (fold, behavior), then the tasks, then the tables and figures.

This module only orchestrates: the configs are in ``mosaic.config``, the data in ``mosaic.data``,
training in ``mosaic.training``, the evaluations in ``mosaic.tasks`` and the tables and plots in
``mosaic.report``. """

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tqdm.auto import tqdm

from mosaic.catalog import (
    Catalog,
    Fold,
    get_fold,
    resolve_behaviors,
    resolve_folds,
    validation_catalog,
)
from mosaic.config import RunConfig, TrainConfig
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.fingerprint import changed_inputs, fingerprint
from mosaic.data.loading import dataset_catalog, dataset_transforms, load_dataset
from mosaic.data.transforms import standardization_stats
from mosaic.engines import LocalEngine, Pending, RayEngine, make_engine, wants_gpu
from mosaic.io import InvalidJSONError, read_json, write_json
from mosaic.paths import resolve_data_dir
from mosaic.records import UnitInfo
from mosaic.registry import FUSIONS
from mosaic.rundir import (
    RunDir,
    check_run_format,
    load_run_config,
    method_of_fusion,
    run_lock,
    write_run_config,
)
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch
from mosaic.text.encoders import run_text_encoder
from mosaic.tracking import LiveTracking, check_log, live_tracking
from mosaic.training.text_targets import description_bank
from mosaic.training.trainer import TrainResult
from mosaic.training.units import (
    CPU_UNIT_MEMBERS,
    MissingUnits,
    UnitJob,
    costliest_first,
    split_units,
    stacked_units,
    train_unit,
)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _first_difference(old, new, where: str = "") -> str | None:
    """The dotted name of the first setting that differs, with both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in list(dict.fromkeys([*old, *new])):
            d = _first_difference(old.get(k), new.get(k), f"{where}.{k}" if where else k)
            if d:
                return d
        return None
    return None if old == new else f"{where}: {old!r} in the run, {new!r} now"


def _unit_specs(cfg: RunConfig, run: RunDir) -> list[tuple[Path, dict, TrainConfig]]:
    """Per fusion: its method's ``train_config.json``, the settings it must hold (checked on resume)
    and its training config."""
    specs = []
    for fusion in cfg.fusions:
        FUSIONS.get(fusion)  # an unknown fusion is an error naming the known ones, before anything is written
        tc = dataclasses.replace(cfg.train, model=dataclasses.replace(cfg.train.model, fusion=fusion))
        method = method_of_fusion(fusion)
        spec = {"method": method, "train": tc.to_dict(), "dataset": dataclasses.asdict(cfg.dataset)}
        if cfg.validation:  # models trained without the held-out objects must not be scored on the test folds
            spec["validation"] = cfg.validation
        cfg_path = run.method_dir(method) / "train_config.json"
        if cfg_path.exists():
            try:
                held = read_json(cfg_path)
            except InvalidJSONError as e:
                raise ValueError(f"corrupt {cfg_path}: {e.reason}; delete it (and its method folder) to retrain") from e
            diff = _first_difference(held, spec)
            if diff:
                raise ValueError(f"{cfg_path} was trained with other settings ({diff}); use another --out, "
                                 "or delete it")
        specs.append((cfg_path, spec, tc))
    return specs


def _resolved(cfg: RunConfig) -> RunConfig:
    """``cfg`` with its data and cache folders absolute (``./DATA``, ``DATA`` and ``$MOSAIC_DATA``
    are one)."""
    ds = cfg.dataset
    root = str(resolve_data_dir(ds.root).resolve())
    cache = str(Path(ds.cache_dir).resolve()) if ds.cache_dir else None
    return dataclasses.replace(cfg, dataset=dataclasses.replace(ds, root=root, cache_dir=cache,
                                                                transforms=dataset_transforms(ds)))


def _check_inputs(cfg: RunConfig, run: RunDir, behaviors: list[str]) -> dict:
    """The inputs' fingerprint merged into the one recorded; refuses data that changed since
    training."""
    now = fingerprint(cfg.dataset, behaviors)
    recorded = read_json(run.inputs_path)["files"] if run.inputs_path.exists() else {}
    why = changed_inputs(recorded, now, behaviors)
    if why:
        raise ValueError(f"the data in {cfg.dataset.root} changed since {run.root} was trained: {'; '.join(why[:3])}"
                         f"{f' (+{len(why) - 3} more)' if len(why) > 3 else ''}; use another --out")
    return {**recorded, **now}


def _check_recordings_first(cfg: RunConfig, behaviors: list[str]) -> None:
    """Before any extraction (minutes of frozen encoders), the checks ``mosaic data check`` makes
    from the recordings' headers (missing files, wrong shapes or dtypes, durations the declared
    rates disagree with): the defective trials of every behavior named at once, and a behavior
    without a usable trial an error now rather than after the behaviors before it were extracted.
    Nothing for the features layout."""
    from mosaic.data.loading import get_layout, open_recordings

    if get_layout(cfg.dataset.layout).recordings is None:
        return
    rs = open_recordings(cfg.dataset.layout, cfg.dataset.root)
    empty = []
    for b in behaviors:
        trials, issues = rs.trials(b), rs.issues(b)
        bad = issues.defective + issues.refused
        if bad:
            _log(f"{b}: {len(bad)} trial{'s' * (len(bad) > 1)} defective, left out: {'; '.join(bad[:5])}"
                 f"{f'; ... (+{len(bad) - 5})' if len(bad) > 5 else ''}")
        for note in rs.notes(b):
            _log(f"warning: {note}")
        if not trials:
            empty.append(f"{b} ({'; '.join((bad + issues.missing)[:3]) or 'no trials'})")
    if empty:
        raise ValueError(f"{rs.format} dataset {rs.root}: no usable trial of {', '.join(empty)}; see mosaic data "
                         f"check --dataset {cfg.dataset.layout} --data {rs.root}")


def _load_summary(cfg: RunConfig, behavior: str, report, inputs: dict) -> str:
    """One line per behavior: what loading kept, dropped, repaired or found missing (nothing is lost
    silently)."""
    dropped = report.dropped_rows
    shown = f": {'; '.join(dropped[:3])}{f'; ... (+{len(dropped) - 3})' if len(dropped) > 3 else ''}" if dropped \
        else ""
    parts = [f"{report.trials} trials kept", f"{len(dropped)} rows dropped (malformed){shown}",
             f"{report.nan_values_kept} non-finite values repaired", f"{len(report.missing_trials)} trials missing"]
    if report.transformed:
        parts.append(f"{', '.join(f'{m} through {t}' for m, t in report.transformed.items())} "
                     f"({report.transform_repairs} values repaired)")
    if cfg.dataset.layout == "features":
        from mosaic.data.check import manifest_issues

        hashes = {rel: e["sha256"] for rel, e in inputs.items() if "sha256" in e}
        issues = manifest_issues(Path(cfg.dataset.root), behavior, hashes)
        if issues["modality_files_missing"]:
            parts.append(f"modality files missing: {', '.join(issues['modality_files_missing'])}")
        if issues["checksum_mismatch"]:
            parts.append(f"differing from the CY101 manifest: {', '.join(issues['checksum_mismatch'])}")
    return f"{behavior}: " + "; ".join(parts)


def train_run(cfg: RunConfig, progress: bool = True, engine: LocalEngine | RayEngine | None = None,
              tracking: LiveTracking | None = None, catalog: Catalog | None = None) -> RunDir:
    """Train every (fusion, fold, behavior) not yet in the run directory; a stopped run resumes
    here.

    The run directory is locked for the whole run; nothing is written to it before the options are
    valid, the settings agree with what it holds and the data loaded: a failed command leaves it as
    it was.

    Args:
        cfg: the run's configuration; its ``behaviors`` and ``folds`` (None: all) are resolved
            against the dataset's catalog and saved so in ``RUN/config.json``.
        progress: progress bars and per-behavior loading summaries on stderr.
        engine: one already started, whose workers then go on to other work (``reproduce``);
            None: the ``compute`` settings' own.
        tracking: trackers already open, fed by ``engine``'s channel (``reproduce``: one tracked run
            for training and tasks); None: those ``cfg.log`` names, open while the units train.
        catalog: the folds to train in place of the dataset's (``train_calibration``'s
            cross-fitting folds); None: the dataset's.

    Returns:
        The run directory.
    """
    cfg = _resolved(cfg.validate())
    check_log(cfg.log)  # a tracker unknown or not installed is an error before anything is written
    if cfg.compute.engine == "local" and not isinstance(engine, RayEngine):
        from mosaic.devices import resolve_device

        resolve_device(cfg.compute.device)  # the device is there, before any file is written (Ray: on the workers)
    run = RunDir(cfg.out)
    for d in (run.root, *run.root.parents):
        if d.exists() and not d.is_dir():
            raise ValueError(f"--out {run.root}: {d} is a file, not a folder")
    check_run_format(run)  # a run of another format is refused before anything is written to it
    try:
        run.root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"--out {run.root}: cannot create the run directory ({e.strerror})") from e
    with run_lock(run):
        return _train_locked(cfg, run, progress, engine, tracking, catalog)


def train_calibration(run_path: str | Path, progress: bool = True,
                      engine: LocalEngine | RayEngine | None = None, repeats: int | None = None) -> RunDir:
    """The run's calibration models (``RUN/calibration``, a run folder of its own), trained once: per
    fold, the same settings trained without one training object per category
    (``mosaic.tasks.scoring.calibration_catalog``), so their representations of those objects are
    of objects they never saw. The calibrated fetch scorer is fitted on them; nothing of a fold's test
    objects enters them.

    ``repeats`` (default: the run's ``calibration_repeats``): that many such models per fold, each
    holding out other objects (``RUN/calibration``, ``RUN/calibration_1``, ...): more calibration
    objects for a small dataset.

    Returns:
        The (first) calibration run folder.
    """
    from mosaic.rundir import load_run_config
    from mosaic.tasks.scoring import calibration_catalog, calibration_dir

    run = RunDir(run_path)
    cfg = load_run_config(run.root)
    catalog = run.catalog()
    if cfg.all_objects:  # its one fold trained on every object: held out of all of them
        catalog = dataclasses.replace(catalog, splits=())
    for r in range(cfg.calibration_repeats if repeats is None else repeats):
        sub = dataclasses.replace(cfg, out=str(calibration_dir(run.root, r)), validation=0, all_objects=False,
                                  folds=list(cfg.folds), log=[])  # the run's trackers log the run
        train_run(sub, progress, engine, catalog=calibration_catalog(catalog, cfg.train.seed, r))
    return RunDir(calibration_dir(run.root))


def for_dataset(cfg: RunConfig, catalog: Catalog) -> RunConfig:
    """``cfg`` with its behaviors and folds resolved against the dataset's catalog (None: all of the
    dataset's; an ``all_objects`` run has the one fold of every object)."""
    folds = [0] if cfg.all_objects else resolve_folds(cfg.folds, catalog)
    return dataclasses.replace(cfg, behaviors=resolve_behaviors(cfg.behaviors, catalog), folds=folds)


def run_folds(cfg: RunConfig, catalog: Catalog) -> list[Fold]:
    """The folds a run trains: the dataset's, or one fold of every object (``all_objects``)."""
    if cfg.all_objects:
        return [Fold(index=0, train=tuple(catalog.names), test=())]
    return [get_fold(k, catalog) for k in cfg.folds]


def _train_locked(cfg: RunConfig, run: RunDir, progress: bool, engine: LocalEngine | RayEngine | None,
                  tracking: LiveTracking | None, folds_of: Catalog | None = None) -> RunDir:
    catalog = dataset_catalog(cfg.dataset)  # the dataset's own (validated here), CY101's for CY101 layouts
    if folds_of is not None:  # cross-fitting folds (train_calibration)
        catalog = dataclasses.replace(catalog, splits=folds_of.splits)
    if cfg.validation:  # saved with the run, so every evaluation of it scores the held-out objects
        catalog = validation_catalog(catalog, cfg.validation, cfg.train.seed)
    cfg = for_dataset(cfg, catalog)
    behaviors = cfg.behaviors
    folds = run_folds(cfg, catalog)
    specs = _unit_specs(cfg, run)
    inputs = _check_inputs(cfg, run, behaviors)
    todo = []
    for _path, spec, tc in specs:
        for b in behaviors:
            missing = tuple(f for f in folds if not run.has_unit(spec["method"], f.index, b))
            if missing:
                todo.append(MissingUnits(spec["method"], tc, b, missing))
    if not todo:
        _write_run_files(cfg, run, catalog, inputs, specs)
        return run
    engine = engine or make_engine(cfg.compute)
    with engine.started(imports=(__name__,)), _tracking(cfg, engine, tracking) as live:  # workers start now
        return _train_todo(cfg, run, catalog, inputs, specs, todo, engine, progress, live)


@contextmanager
def _tracking(cfg: RunConfig, engine: LocalEngine | RayEngine, given: LiveTracking | None
              ) -> Iterator[LiveTracking]:
    """``given``, else the trackers ``cfg.log`` names fed from ``engine``'s units, open for the
    block."""
    if given is not None:
        yield given
        return
    with live_tracking(cfg.log, cfg.out, cfg.to_dict(), engine) as live:
        yield live


def _write_run_files(cfg: RunConfig, run: RunDir, catalog: Catalog, inputs: dict, specs: list) -> None:
    """Written only once the options are valid, every method's settings agree with the run and the
    data loaded; ``config.json`` records every fusion the run holds (a ``--fusion concat`` into a
    run of attention models keeps both), in the registry's order."""
    write_run_config(dataclasses.replace(cfg, fusions=_held_fusions(run, cfg.fusions)))
    write_json(run.catalog_path, catalog.to_json())
    write_json(run.inputs_path, {"layout": cfg.dataset.layout, "root": cfg.dataset.root, "files": inputs})
    for cfg_path, spec, _tc in specs:
        write_json(cfg_path, spec)


def _held_fusions(run: RunDir, fusions: list[str]) -> list[str]:
    """The union of ``fusions`` and those of the run's ``config.json`` (if any), in a stable order:
    the fusion registry's, then any other in the order first met."""
    held = list(fusions)
    if run.config_path.exists():
        held = [*load_run_config(run.root).fusions, *held]
    known = [f for f in FUSIONS.names() if f in held]
    return known + [f for f in dict.fromkeys(held) if f not in known]


def _train_todo(cfg: RunConfig, run: RunDir, catalog: Catalog, inputs: dict, specs: list,
                todo: list[MissingUnits], engine: LocalEngine | RayEngine, progress: bool,
                live: LiveTracking) -> RunDir:
    needed = sorted({t.behavior for t in todo})
    _check_recordings_first(cfg, needed)
    data = load_dataset(cfg.dataset, needed, progress=progress, compute=cfg.compute)
    for b in needed:
        _log(_load_summary(cfg, b, data[b].report, inputs))
    encoder = run_text_encoder(cfg, cfg.text_cache, cfg.compute.device)
    banks = description_bank(encoder, catalog.names, needed, cfg.train.n_descriptions, cfg.train.seed,
                             catalog=catalog, recipe=cfg.train.descriptions_recipe)
    _write_run_files(cfg, run, catalog, inputs, specs)
    shared = {b: (engine.share(data[b]), engine.share(banks[b])) for b in needed}  # sent once per behavior
    units = stacked_units(todo, data, cfg.train.stack_behaviors)
    units = split_units(units, None if engine.accelerated(cfg.compute) else CPU_UNIT_MEMBERS)
    units = costliest_first(units, data, {b: banks[b].shape[-1] for b in needed})
    calls = [UnitJob(tuple(u.behaviors), u.members, tuple(catalog.names), u.train, cfg.compute.device,
                     catalog, events=live.sink).arguments(shared) for u in units]
    bar = tqdm(total=len(units), desc="training", unit="model set", disable=not progress, file=sys.stderr)
    for i, results in engine.map(train_unit, calls, gpu=wants_gpu(cfg.compute), parallel=True):
        unit = units[i]  # saved as each unit finishes: a stopped run keeps what is done
        live.pump()  # its epochs reach the trackers before it is saved
        bar.set_postfix_str(f"{unit.method} {', '.join(unit.behaviors)}")
        fold_of = {(b, f.index): f for b, f in unit.members}
        for r in results:
            d = data[r.behavior]
            run.save_unit(unit.method, r.fold, r.behavior, d.objects, d.trials, r.reps, r.model.state_dict(),
                          _unit_info(r, d, fold_of[(r.behavior, r.fold)]), fused=r.fused)
        bar.update()
    bar.close()
    return run


def _unit_info(result: TrainResult, data: BehaviorData, fold: Fold) -> UnitInfo:
    """What a trained unit records: its inputs' shapes, transforms and training statistics, and its
    training."""
    fit = [o for o in fold.train if o not in set(result.holdout)]
    stats = standardization_stats(data.modalities, data.rows_of(fit))
    return UnitInfo(modalities=tuple(data.modality_names), input_shapes=dict(data.input_shapes),
                    input_transforms=dict(data.report.transformed), standardisation=stats,
                    training_objects=tuple(fit), holdout=tuple(result.holdout), history=tuple(result.history),
                    best_epoch=result.best_epoch, temperature=result.temperature)


def reproduce(cfg: RunConfig, progress: bool = True, sinapov: bool = True) -> dict:
    """Both fusions x folds x behaviors, both tasks, all generated levels, the baseline; tables
    printed."""
    from mosaic.report.tables import write_tables

    t0 = time.time()
    timing: dict[str, float] = {}
    check_log(cfg.validate().log)  # before the trackers write anything (their default places are in the run)
    engine = make_engine(cfg.compute)
    # the same workers train, then probe; then, while fetch is scored here, one runs the baseline's
    # SVMs and the other draws the figures that need no fetch result (training curves, latent maps,
    # category figures)
    with engine.started(imports=(__name__, "mosaic.tasks.category")), \
            live_tracking(cfg.log, cfg.out, cfg.to_dict(), engine) as live:
        train_run(cfg, progress, engine, live)
        timing["train"] = time.time() - t0
        _log(f"trained in {timing['train']:.1f}s; evaluating category recognition")
        t = time.time()
        category = evaluate_category(cfg.out, engine=engine)
        live.log_results("category", category)
        timing["category"] = time.time() - t
        baseline_rows = (engine.submit(_sinapov_rows, cfg) if sinapov and cfg.paper_comparable()
                         else Pending.ready([]))
        first_figures = engine.submit(_figures_before_fetch, cfg.out)
        _log("evaluating fetch")
        t = time.time()
        if cfg.fetch_scorer == "calibrated" or cfg.policy == "active":  # its score model's calibration models
            train_calibration(cfg.out, progress, engine)
        fetch = evaluate_fetch(cfg.out, ceiling=True)
        live.log_results("fetch", fetch)
        timing["fetch"] = time.time() - t
        t = time.time()
        _write_report(cfg, [baseline_rows, first_figures])
        timing["report"] = time.time() - t
        baseline = baseline_rows()
    tables = write_tables(cfg.out)
    timing["total"] = time.time() - t0
    write_json(Path(cfg.out) / "results" / "reproduce.json",
               {"category": category, "fetch": fetch, "baseline": baseline,
                "seconds": {k: round(v, 2) for k, v in timing.items()}})
    _log("time (s): " + ", ".join(f"{k} {v:.1f}" for k, v in timing.items()))
    return {"category": category, "fetch": fetch, "baseline": baseline, "tables": tables}


def _write_report(cfg: RunConfig, pending: list[Callable[[], object]]) -> None:
    """The fetch figures drawn here while the work in ``pending`` (the baseline, the figures drawn
    in a worker) finishes elsewhere; then, that done, the HTML report of the finished run (it reuses
    the figures saved in ``RUN/report``) and its screenshot where a Chromium is installed."""
    try:
        from mosaic.report.figures import draw_fetch_figures
        from mosaic.report.html import build_report
    except ImportError as e:  # matplotlib is a dependency; a broken install (or one replaced mid-run) only loses
        _log(f"no figures or report written: {e}")  # the figures, and says which import failed
        return
    draw_fetch_figures(cfg.out)
    for wait in pending:
        wait()
    page = build_report(cfg.out)
    _log(f"report: {page}")
    from mosaic.report.render import find_browser, screenshot

    if find_browser():  # a picture of the page beside it
        errors = screenshot(page, Path(cfg.out) / "report" / "screenshot.png")
        if errors:
            _log(f"report: the browser logged {errors}")


def _figures_before_fetch(out: str) -> dict | None:
    """The report's figures that need no fetch result (``draw_figures_before_fetch``), drawn and
    saved in ``RUN/report`` wherever this runs; None without matplotlib (the report is skipped then
    anyway)."""
    try:
        from mosaic.report.figures import draw_figures_before_fetch
    except ImportError:
        return None
    return draw_figures_before_fetch(out)


def _sinapov_rows(cfg: RunConfig) -> list[dict]:
    """The reproduced Sinapov 2014 baseline's behavior rows (its folds saved in the run and the user
    cache)."""
    from mosaic.baselines.run import run_sinapov2014

    _log("running the Sinapov 2014 baseline")
    saved = load_run_config(cfg.out)  # its behaviors and folds resolved against the dataset's
    out = run_sinapov2014(cfg.dataset.root, Path(cfg.out) / "baselines" / "sinapov2014", saved.folds,
                          saved.behaviors, cfg.train.seed)
    return out["category"]
