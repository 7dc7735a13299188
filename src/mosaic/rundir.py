"""The run directory: config, versions, trained models, representations and results, written
atomically.

Layout (run format ``RUN_FORMAT``, recorded in ``RUN/config.json``; a run of another format is refused)::

    RUN/.lock                             the one process writing the run: pid, host, since
    RUN/.lock.os                          held (filelock: flock / LockFileEx) by that process
    RUN/config.json                       the run format, the run's configuration, seeds, package versions and CPU
    RUN/catalog.json                      the dataset's objects, categories, property types, behaviors and splits
    RUN/inputs.json                       fingerprint of the input files (refuses resuming on changed data)
    RUN/methods/<method>/train_config.json
    RUN/methods/<method>/fold<k>/<behavior>.npz          unified representations and fused vectors of every trial
    RUN/methods/<method>/fold<k>/<behavior>.safetensors  the trained model
    RUN/methods/<method>/fold<k>/<behavior>.json         loss history, temperature, holdout objects
    RUN/commands/*.yaml                   generated fetch commands (original MOSAIC format)
    RUN/results/{category,fetch}.{json,csv}  and  RUN/tables.md
"""

from __future__ import annotations

import csv
import errno
import io
import os
import platform
import socket
import time
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic import __version__
from mosaic.config import RunConfig
from mosaic.io import InvalidJSONError, atomic_path, read_json, write_json, write_text
from mosaic.names import check_name
from mosaic.records import UnitInfo

METHOD_OF_FUSION = {"attention": "mosaic", "concat": "mosaic-w/o-sa"}
#: the version of this module's layout, saved as ``config.json``'s "run_format"; raise it when the
#: layout or what a file holds changes: runs of another version are refused, never read or upgraded
RUN_FORMAT = 1


class RunFormatError(ValueError):
    """A run directory written by another run format (or before runs recorded one)."""


def method_slug(method: str) -> str:
    """A file-system name for a method (``mosaic-w/o-sa`` -> ``mosaic-w_o-sa``)."""
    return method.replace("/", "_")


def versions() -> dict[str, str]:
    from importlib.metadata import version

    import torch

    import mosaic

    # scikit-learn's version from its metadata: importing it sets KMP_* environment variables
    return {"mosaic": mosaic.__version__, "python": platform.python_version(), "torch": torch.__version__,
            "numpy": np.__version__, "scikit-learn": version("scikit-learn"), "platform": platform.platform(),
            "cpu": cpu_model(), "cpus": str(os.cpu_count())}


def cpu_model() -> str:
    """The processor's model name (Linux: ``/proc/cpuinfo``), else what ``platform`` knows, else
    "unknown"; recorded beside the core count in ``config.json``'s versions."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


class UnitSaveError(OSError):
    """A trained unit that could not be written (the disk full, the folder unwritable): one line
    naming the unit and the file. Nothing half-written is left (each file is written beside and
    moved into place; the ``.npz``, the unit's mark of completion, last), the units saved before it
    are kept, and the same command resumes."""

    def __init__(self, cause: Exception, unit: str, path: Path) -> None:
        code = getattr(cause, "errno", None)
        text = " ".join(str(getattr(cause, "strerror", None) or cause).split())
        if code is None and ("StorageFull" in text or "code: 28," in text):  # safetensors' own error of ENOSPC
            code = errno.ENOSPC
        reason = os.strerror(code) if code and not getattr(cause, "strerror", None) else text
        fix = "free some space" if code == errno.ENOSPC else "make it writable"
        super().__init__(code or errno.EIO, f"cannot save the trained unit {unit} ({reason}); the units saved "
                         f"before it are kept: {fix} and run the same command again to resume", str(path))


@dataclass(frozen=True)
class RunDir:
    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    # --- layout
    # -------------------------------------------------------------------------------------------
    @property
    def config_path(self) -> Path:
        return self.root / "config.json"

    def method_dir(self, method: str) -> Path:
        slug = check_name("method", method_slug(method), f"{self.root}: method {method!r}")
        return self.inside(self.root / "methods" / slug)

    def unit(self, method: str, fold: int, behavior: str) -> Path:
        check_name("behavior", behavior, f"{self.root}: unit {method} fold {fold}")
        return self.inside(self.method_dir(method) / f"fold{int(fold)}" / behavior)

    def inside(self, path: Path) -> Path:
        """``path`` when it resolves (links followed) inside the run directory; else a ValueError
        naming both."""
        if not path.resolve().is_relative_to(self.root.resolve()):
            raise ValueError(f"{path} resolves to {path.resolve()}, outside the run directory {self.root}; "
                             "refused (nothing is written outside a run)")
        return path

    @property
    def inputs_path(self) -> Path:
        return self.root / "inputs.json"

    @property
    def catalog_path(self) -> Path:
        """``RUN/catalog.json``: the dataset's objects, categories, property types, behaviors and
        splits."""
        return self.root / "catalog.json"

    def catalog(self):
        """The run's catalog (``RUN/catalog.json``): the dataset's objects, categories, behaviors
        and folds."""
        from mosaic.catalog import Catalog

        if not self.catalog_path.exists():
            raise FileNotFoundError(f"{self.root} is not a trained run (no {self.catalog_path.name}); "
                                    "train it with mosaic train")
        try:
            return Catalog.from_json(read_json(self.catalog_path))
        except InvalidJSONError as e:
            raise ValueError(f"corrupt {self.catalog_path}: {e.reason}") from e
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"corrupt {self.catalog_path}: {e}") from e

    @property
    def lock_path(self) -> Path:
        return self.root / ".lock"

    @property
    def os_lock_path(self) -> Path:
        return self.root / ".lock.os"

    @property
    def commands_dir(self) -> Path:
        return self.root / "commands"

    @property
    def results_dir(self) -> Path:
        return self.root / "results"

    # --- methods
    # ------------------------------------------------------------------------------------------
    def methods(self) -> list[str]:
        d = self.root / "methods"
        if not d.is_dir():
            return []
        out = []
        for p in sorted(d.iterdir()):
            cfg = p / "train_config.json"
            if cfg.exists():
                out.append(read_json(cfg)["method"])
        return out

    def method_config(self, method: str) -> dict:
        p = self.method_dir(method) / "train_config.json"
        if not p.exists():
            raise FileNotFoundError(f"{self.root} holds no trained method {method!r} (has: {self.methods()})")
        return read_json(p)

    # --- representations
    # ----------------------------------------------------------------------------------
    def has_unit(self, method: str, fold: int, behavior: str) -> bool:
        return self.unit(method, fold, behavior).with_suffix(".npz").exists()

    def save_unit(self, method: str, fold: int, behavior: str, objects: np.ndarray, trials: np.ndarray,
                  reps: np.ndarray, state: dict, info: UnitInfo, fused: np.ndarray | None = None) -> None:
        """One trained unit: its weights, its info, and (last) every row's representation and, where
        given, its fused vector (``MosaicModel.fuse``: what category probes read by default)."""
        from safetensors import SafetensorError
        from safetensors.torch import save_file

        arrays = {"reps": reps} if fused is None else {"reps": reps, "fused": fused}
        if not all(np.isfinite(a).all() for a in arrays.values()):  # a diverged model is never saved as done
            raise ValueError(f"{method} fold {fold} {behavior}: non-finite representations; not saved")
        base = self.unit(method, fold, behavior)
        target = base.with_suffix(".safetensors")
        try:
            with atomic_path(target) as tmp:
                save_file({k: v.contiguous() for k, v in state.items()}, str(tmp))
            target = base.with_suffix(".json")
            write_json(target, info.to_json())
            target = base.with_suffix(".npz")
            with atomic_path(target) as tmp:  # written last: its presence marks the unit done
                with open(tmp, "wb") as f:
                    np.savez(f, objects=objects.astype(str), trials=trials,
                             **{k: a.astype(np.float32) for k, a in arrays.items()})
        except (OSError, SafetensorError) as e:  # the disk full (safetensors says so in its own error), unwritable
            raise UnitSaveError(e, f"{method} fold {fold} {behavior}", target) from e

    def load_unit(self, method: str, fold: int, behavior: str, features: str = "unified"
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(objects, trials, x)`` of one (method, fold, behavior): ``x`` its unified
        representations (``features`` "unified") or its fused vectors ("fused";
        ``MosaicModel.fuse``)."""
        if features not in UNIT_FEATURES:
            raise ValueError(f"unknown unit features {features!r}; known: {', '.join(UNIT_FEATURES)}")
        key = UNIT_FEATURES[features]
        p = self.unit(method, fold, behavior).with_suffix(".npz")
        if not p.exists():
            raise FileNotFoundError(f"no representations for {method} fold {fold} {behavior} in {self.root}; "
                                    "train them first (mosaic train)")
        try:
            with np.load(p, allow_pickle=False) as z:
                objects, trials = z["objects"], z["trials"]
                reps = z[key]
        except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as e:  # truncated, empty, not npz
            raise ValueError(f"corrupt representation file {p}: {e}; delete it and run again to retrain") from e
        why = _unit_problem(objects, trials, reps)
        if why:
            raise ValueError(f"corrupt representation file {p}: {why}; delete it and run again to retrain")
        return objects, trials, reps

    def unit_info(self, method: str, fold: int, behavior: str) -> UnitInfo:
        """What the unit records beside its weights (``<behavior>.json``)."""
        p = self.unit(method, fold, behavior).with_suffix(".json")
        if not p.exists():
            raise FileNotFoundError(f"no trained unit {method} fold {fold} {behavior} in {self.root} (no {p.name})")
        try:
            return UnitInfo.from_json(read_json(p), p)
        except InvalidJSONError as e:
            raise ValueError(f"{p}: {e.reason}; delete the unit's files and run mosaic train again") from e

    def trained_units(self, method: str) -> dict[int, list[str]]:
        out: dict[int, list[str]] = {}
        for p in sorted(self.method_dir(method).glob("fold*/*.npz")):
            out.setdefault(int(p.parent.name[4:]), []).append(p.stem)
        return out

    # --- results
    # ------------------------------------------------------------------------------------------
    def write_rows(self, name: str, rows: list[dict]) -> None:
        write_json(self.results_dir / f"{name}.json", rows)
        write_text(self.results_dir / f"{name}.csv", rows_to_csv(rows))

    def read_rows(self, name: str) -> list[dict]:
        p = self.results_dir / f"{name}.json"
        return read_json(p) if p.exists() else []


#: what a unit file holds per row, by name: its array (the unified representation, and the head's
#: input)
UNIT_FEATURES = {"unified": "reps", "fused": "fused"}


def _unit_problem(objects: np.ndarray, trials: np.ndarray, reps: np.ndarray) -> str | None:
    """Why loaded representations cannot be used, or None."""
    if reps.ndim != 2 or objects.ndim != 1 or trials.ndim != 1:
        return (f"reps must be (rows, dim), objects and trials (rows,); got {reps.shape}, {objects.shape}, "
                f"{trials.shape}")
    if not (len(objects) == len(trials) == len(reps)):
        return f"{len(objects)} objects, {len(trials)} trials and {len(reps)} representations"
    if reps.dtype.kind != "f" or trials.dtype.kind not in "iu" or objects.dtype.kind != "U":
        return f"unexpected dtypes {objects.dtype}, {trials.dtype}, {reps.dtype}"
    if not np.isfinite(reps).all():
        return "non-finite representations (a diverged model)"
    return None


class RunLockedError(ValueError):
    """Another process holds the run directory."""


def _pid_alive(pid: int) -> bool:
    if os.name == "nt":  # os.kill(pid, 0) would end the process on Windows
        import ctypes

        handle = ctypes.windll.kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return ctypes.windll.kernel32.GetLastError() == 5  # access denied: alive, someone else's
        code = ctypes.c_ulong()
        ctypes.windll.kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
        ctypes.windll.kernel32.CloseHandle(handle)
        return code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, someone else's
        return True
    return True


def _holder(text: str) -> dict:
    out = {}
    for line in text.splitlines():
        k, _, v = line.partition("=")
        out[k.strip()] = v.strip()
    return out


def _refuse(run: RunDir, holder: dict) -> None:
    raise RunLockedError(f"{run.root} is in use by pid {holder.get('pid', '?')} on {holder.get('host', '?')} "
                         f"(since {holder.get('since', '?')}); wait for it, or use another --out")


@contextmanager
def run_lock(run: RunDir) -> Iterator[None]:
    """Hold the run's lock for the whole of a run: a second process writing the same directory is
    refused, naming the holder. Portable (``filelock``: ``flock`` on POSIX, ``LockFileEx`` on
    Windows) on ``RUN/.lock.os``; the holder (pid, host, since) is named in ``RUN/.lock``. The OS
    releases the lock when its process dies; where file locks are unsupported (some network file
    systems) a ``RUN/.lock`` whose pid no longer runs on this host is taken over as stale."""
    from filelock import FileLock, Timeout

    run.root.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(run.os_lock_path), timeout=0)
    held_os_lock = False
    try:
        lock.acquire()
        held_os_lock = True
    except Timeout:
        _refuse(run, _read_holder(run))
    except OSError as e:
        if e.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
            raise
        held = _read_holder(run)
        pid = held.get("pid", "")
        if pid.isdigit() and int(pid) != os.getpid() and (held.get("host") != socket.gethostname()
                                                          or _pid_alive(int(pid))):
            _refuse(run, held)
    try:
        me = f"pid={os.getpid()}\nhost={socket.gethostname()}\nsince={time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n"
        run.lock_path.write_text(me, encoding="utf-8")
        try:
            yield
        finally:
            try:
                run.lock_path.write_text("", encoding="utf-8")  # an empty lock file names no holder
            except OSError:
                pass
    finally:
        if held_os_lock:
            lock.release()


def _read_holder(run: RunDir) -> dict:
    try:
        with open(run.lock_path, "rb") as f:
            return _holder(f.read(4096).decode(errors="replace"))
    except OSError:
        return {}


class IncompleteRunError(ValueError):
    """A run whose planned units are not all trained (stopped, or still training)."""


def untrained_units(run: RunDir, cfg: RunConfig) -> list[str]:
    """``"<method> fold <k> <behavior>"`` of every unit the run's config plans and the run does not
    hold."""
    return [f"{method_of_fusion(f)} fold {k} {b}" for f in cfg.fusions for k in cfg.folds for b in cfg.behaviors
            if not run.has_unit(method_of_fusion(f), k, b)]


@contextmanager
def evaluating(run_path: str | Path, partial: bool = False) -> Iterator[tuple[RunDir, RunConfig]]:
    """``(run, config)`` held for an evaluation: the run's lock (a run another process is writing is
    refused, naming it), and every planned unit trained (else :class:`IncompleteRunError` counting
    and naming the missing; ``partial``: evaluate what is trained, the rows then say ``"partial":
    true``)."""
    run, cfg = RunDir(run_path), load_run_config(run_path)
    with run_lock(run):
        missing = untrained_units(run, cfg)
        if missing and not partial:
            raise IncompleteRunError(f"{run.root} is incomplete: {len(missing)} of its planned units are not trained "
                                     f"(first: {missing[0]}); resume it (mosaic train --config "
                                     f"{run.config_path} --out {run.root}), or evaluate what is trained with "
                                     "--partial")
        yield run, cfg


def write_run_config(cfg: RunConfig) -> None:
    """``RUN/config.json``: the run format, the configuration, the package versions and when it was
    written."""
    write_json(RunDir(cfg.out).config_path, {"run_format": RUN_FORMAT, "config": cfg.to_dict(),
                                             "versions": versions(), "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")})


def check_run_format(run: RunDir) -> None:
    """Nothing for a folder without ``config.json`` (a new run) or with one of this ``RUN_FORMAT``;
    otherwise a ``RunFormatError`` (a ``ValueError``) naming the file, or a ``ValueError`` where it
    is not JSON."""
    if run.config_path.exists():
        _read_run_doc(run.config_path)


def load_run_config(run: str | Path) -> RunConfig:
    """The ``RunConfig`` a run directory of this ``RUN_FORMAT`` was made with. Raises
    ``FileNotFoundError`` where it has no ``config.json``, ``RunFormatError`` where that was written
    by another run format, and ``ValueError`` where it is damaged."""
    p = RunDir(run).config_path
    if not p.exists():
        raise FileNotFoundError(f"{run} is not a run directory (no config.json); create one with mosaic train")
    doc = _read_run_doc(p)
    if not isinstance(doc.get("config"), dict):
        raise ValueError(f"corrupt run config {p}: no \"config\" mapping")
    try:
        return RunConfig.from_dict(doc["config"])
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from e


def _read_run_doc(p: Path) -> dict:
    """``config.json``'s document, checked to be a mapping of this ``RUN_FORMAT``."""
    try:
        doc = read_json(p)
    except InvalidJSONError as e:
        raise ValueError(f"corrupt run config {p}: {e.reason}") from e
    if not isinstance(doc, dict):
        raise ValueError(f"corrupt run config {p}: not a mapping")
    if doc.get("run_format") != RUN_FORMAT:
        raise _other_format(p, doc)
    return doc


def _other_format(p: Path, doc: dict) -> RunFormatError:
    """The refusal of ``config.json`` ``p`` of another run format: the version found, and the ways
    on."""
    found = doc.get("run_format")
    packages = doc.get("versions")
    by = packages.get("mosaic") if isinstance(packages, dict) else None
    return RunFormatError(
        f"{p}: run format version {found!r}{' (written before runs had one)' if found is None else ''}; this "
        f"mosaic ({__version__}) reads run format version {RUN_FORMAT}: train into a new --out, or use "
        f"the mosaic version that wrote it{f' ({by})' if by else ''}")


def eval_text_cache(cfg: RunConfig) -> str | None:
    """The text cache an evaluation uses: the run's, where that folder exists, else the default one.
    A ``config.json`` from elsewhere names folders of another machine; evaluating never creates
    them."""
    return cfg.text_cache if cfg.text_cache and Path(cfg.text_cache).is_dir() else None


def method_of_fusion(fusion: str) -> str:
    """The method name of a fusion: the paper's two, else ``mosaic-<fusion>`` (e.g. a registered
    fusion)."""
    return METHOD_OF_FUSION.get(fusion, f"mosaic-{fusion}")


def rows_to_csv(rows: list[dict]) -> str:
    """Rows as CSV; list values (folds, distractors) become ``;``-joined cells."""
    if not rows:
        return ""
    cols = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    for r in rows:
        w.writerow({k: ";".join(map(str, v)) if isinstance(v, list) else v for k, v in r.items()})
    return buf.getvalue()
