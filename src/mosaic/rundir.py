"""The run directory: config, versions, trained models, representations and results, written atomically.

Layout::

    RUN/.lock                             held (flock) by the one process writing the run: pid, host, since
    RUN/config.json                       the run's configuration, seeds, package versions and CPU
    RUN/inputs.json                       fingerprint of the input files (refuses resuming on changed data)
    RUN/methods/<method>/train_config.json
    RUN/methods/<method>/fold<k>/<behavior>.npz          unified representations of every trial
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

from mosaic.config import RunConfig
from mosaic.io import InvalidJSONError, atomic_path, read_json, write_json, write_text
from mosaic.names import check_name

METHOD_OF_FUSION = {"attention": "mosaic", "concat": "mosaic-w/o-sa"}


def method_slug(method: str) -> str:
    """A file-system name for a method (``mosaic-w/o-sa`` -> ``mosaic-w_o-sa``)."""
    return method.replace("/", "_")


def versions() -> dict[str, str]:
    import sklearn
    import torch

    import mosaic

    return {"mosaic": mosaic.__version__, "python": platform.python_version(), "torch": torch.__version__,
            "numpy": np.__version__, "scikit-learn": sklearn.__version__, "platform": platform.platform(),
            "cpu": cpu_model(), "cpus": str(os.cpu_count())}


def cpu_model() -> str:
    """The processor's model name (Linux: ``/proc/cpuinfo``), else what ``platform`` knows. A run's seconds depend
    on it as much as on the core count: the same CY101 reproduce, bit for bit, took 113 s warm on a 2-core AMD
    EPYC and 93 s on a 2-core Xeon."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


@dataclass(frozen=True)
class RunDir:
    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    # --- layout -------------------------------------------------------------------------------------------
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
        """``path`` when it resolves (links followed) inside the run directory; else a ValueError naming both."""
        if not path.resolve().is_relative_to(self.root.resolve()):
            raise ValueError(f"{path} resolves to {path.resolve()}, outside the run directory {self.root}; "
                             "refused (nothing is written outside a run)")
        return path

    @property
    def inputs_path(self) -> Path:
        return self.root / "inputs.json"

    @property
    def catalog_path(self) -> Path:
        """``RUN/catalog.json``: the dataset's objects, categories, property types, behaviors and splits."""
        return self.root / "catalog.json"

    def catalog(self):
        """The run's catalog (CY101's for a run written before runs carried theirs)."""
        from mosaic.catalog import Catalog, load_catalog

        if not self.catalog_path.exists():
            return load_catalog()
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
    def commands_dir(self) -> Path:
        return self.root / "commands"

    @property
    def results_dir(self) -> Path:
        return self.root / "results"

    # --- methods ------------------------------------------------------------------------------------------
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

    # --- representations ----------------------------------------------------------------------------------
    def has_unit(self, method: str, fold: int, behavior: str) -> bool:
        return self.unit(method, fold, behavior).with_suffix(".npz").exists()

    def save_unit(self, method: str, fold: int, behavior: str, objects: np.ndarray, trials: np.ndarray,
                  reps: np.ndarray, state: dict, info: dict, fused: np.ndarray | None = None) -> None:
        """One trained unit: its weights, its info, and (last) every row's representation and, where given, its
        fused vector (``MosaicModel.fuse``: what category probes read by default)."""
        from safetensors.torch import save_file

        arrays = {"reps": reps} if fused is None else {"reps": reps, "fused": fused}
        if not all(np.isfinite(a).all() for a in arrays.values()):  # a diverged model is never saved as done
            raise ValueError(f"{method} fold {fold} {behavior}: non-finite representations; not saved")
        base = self.unit(method, fold, behavior)
        with atomic_path(base.with_suffix(".safetensors")) as tmp:
            save_file({k: v.contiguous() for k, v in state.items()}, str(tmp))
        write_json(base.with_suffix(".json"), info)
        with atomic_path(base.with_suffix(".npz")) as tmp:  # written last: its presence marks the unit done
            with open(tmp, "wb") as f:
                np.savez(f, objects=objects.astype(str), trials=trials,
                         **{k: a.astype(np.float32) for k, a in arrays.items()})

    def load_unit(self, method: str, fold: int, behavior: str, features: str = "unified"
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(objects, trials, x)`` of one (method, fold, behavior): ``x`` its unified representations
        (``features`` "unified") or its fused vectors ("fused"; ``MosaicModel.fuse``)."""
        if features not in UNIT_FEATURES:
            raise ValueError(f"unknown unit features {features!r}; known: {', '.join(UNIT_FEATURES)}")
        key = UNIT_FEATURES[features]
        p = self.unit(method, fold, behavior).with_suffix(".npz")
        if not p.exists():
            raise FileNotFoundError(f"no representations for {method} fold {fold} {behavior} in {self.root}; "
                                    "train them first (mosaic train)")
        try:
            with np.load(p, allow_pickle=False) as z:
                held = set(z.files)
                objects, trials = z["objects"], z["trials"]
                reps = z[key] if key in held or "reps" not in held else None  # no reps at all: corrupt
        except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as e:  # truncated, empty, not npz
            raise ValueError(f"corrupt representation file {p}: {e}; delete it and run again to retrain") from e
        if reps is None:
            raise MissingFeaturesError(f"{p} holds no {features} vectors (trained by a mosaic before they were "
                                       "saved); delete it and run again to retrain, or probe the representations "
                                       "(--probe-features unified)")
        why = _unit_problem(objects, trials, reps)
        if why:
            raise ValueError(f"corrupt representation file {p}: {why}; delete it and run again to retrain")
        return objects, trials, reps

    def add_fused(self, method: str, fold: int, behavior: str, fused: np.ndarray) -> None:
        """Write ``fused`` (one row per row of the unit file) into a unit file saved without fused vectors,
        atomically: the file keeps every array it had."""
        p = self.unit(method, fold, behavior).with_suffix(".npz")
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if fused.ndim != 2 or len(fused) != len(arrays["reps"]) or not np.isfinite(fused).all():
            raise ValueError(f"{p}: fused vectors of shape {fused.shape} (finite: {bool(np.isfinite(fused).all())}) "
                             f"for {len(arrays['reps'])} rows")
        with atomic_path(p) as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, **arrays, fused=fused.astype(np.float32))

    def units_without(self, features: str) -> list[Path]:
        """The run's unit files that hold no ``features`` vectors (saved by an older mosaic), in path order."""
        key = UNIT_FEATURES[features]
        out = []
        for p in sorted(self.root.glob("methods/*/fold*/*.npz")):
            try:
                with np.load(p, allow_pickle=False) as z:
                    if key not in z.files:
                        out.append(p)
            except (ValueError, OSError, EOFError, zipfile.BadZipFile):
                continue  # a damaged file is reported as such when it is read
        return out

    def trained_units(self, method: str) -> dict[int, list[str]]:
        out: dict[int, list[str]] = {}
        for p in sorted(self.method_dir(method).glob("fold*/*.npz")):
            out.setdefault(int(p.parent.name[4:]), []).append(p.stem)
        return out

    # --- results ------------------------------------------------------------------------------------------
    def write_rows(self, name: str, rows: list[dict]) -> None:
        write_json(self.results_dir / f"{name}.json", rows)
        write_text(self.results_dir / f"{name}.csv", rows_to_csv(rows))

    def read_rows(self, name: str) -> list[dict]:
        p = self.results_dir / f"{name}.json"
        return read_json(p) if p.exists() else []


#: what a unit file holds per row, by name: its array (the unified representation, and the head's input)
UNIT_FEATURES = {"unified": "reps", "fused": "fused"}


class MissingFeaturesError(ValueError):
    """A unit file from an older mosaic lacks the vectors asked for (it has the representations)."""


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
    """Hold ``RUN/.lock`` for the whole of a run: a second process writing the same directory is refused, naming
    the holder. The OS releases a flock when its process dies; where flock is unsupported (some network file
    systems) a lock file whose pid no longer runs on this host is taken over as stale."""
    import fcntl

    run.root.mkdir(parents=True, exist_ok=True)
    fd = os.open(run.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            _refuse(run, _holder(os.pread(fd, 4096, 0).decode(errors="replace")))
        except OSError as e:
            if e.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
                raise
            held = _holder(os.pread(fd, 4096, 0).decode(errors="replace"))
            pid = held.get("pid", "")
            if pid.isdigit() and int(pid) != os.getpid() and (held.get("host") != socket.gethostname()
                                                              or _pid_alive(int(pid))):
                _refuse(run, held)
        me = f"pid={os.getpid()}\nhost={socket.gethostname()}\nsince={time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n"
        os.ftruncate(fd, 0)
        os.pwrite(fd, me.encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)  # an empty lock file names no holder
    finally:
        os.close(fd)  # releases the flock


def write_run_config(cfg: RunConfig) -> None:
    """``RUN/config.json``: the configuration, the package versions and when it was written."""
    import time

    write_json(RunDir(cfg.out).config_path, {"config": cfg.to_dict(), "versions": versions(),
                                             "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")})


def load_run_config(run: str | Path) -> RunConfig:
    """The ``RunConfig`` a run directory was made with."""
    p = RunDir(run).config_path
    if not p.exists():
        raise FileNotFoundError(f"{run} is not a run directory (no config.json); create one with mosaic train")
    try:
        doc = read_json(p)
    except InvalidJSONError as e:
        raise ValueError(f"corrupt run config {p}: {e.reason}") from e
    if not isinstance(doc, dict) or not isinstance(doc.get("config"), dict):
        raise ValueError(f"corrupt run config {p}: no \"config\" mapping")
    try:
        return RunConfig.from_dict(doc["config"])
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from e


def eval_text_cache(cfg: RunConfig) -> str | None:
    """The text cache an evaluation uses: the run's, where that folder exists, else the default one. A
    ``config.json`` from elsewhere names folders of another machine; evaluating never creates them."""
    return cfg.text_cache if cfg.text_cache and Path(cfg.text_cache).is_dir() else None


def method_of_fusion(fusion: str) -> str:
    """The method name of a fusion: the paper's two, else ``mosaic-<fusion>`` (e.g. a registered fusion)."""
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
