"""``mosaic data check``: what a dataset holds and what is wrong with it, by name.

Features (the CY101 hand-crafted features): modalities, trials kept, NaN values, dropped / missing /
excluded rows. Recordings (``binary``, ``native``, ``raw``): every file is read; exit codes 0 when
every present file is usable (missing recordings are reported, not fatal), 1 when a file is unusable
(truncated, corrupt, wrong shape), 3 when a file was refused as unsafe (a pickle naming code). """

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mosaic.catalog import Catalog
from mosaic.data.layouts.features import load_behavior
from mosaic.data.layouts.recordings import HAPTIC_CHANNELS, RecordingError, RecordingSet
from mosaic.data.layouts.unpickle import CorruptPickleError, UnsafePickleError
from mosaic.paths import resolve_data_dir

EXIT_OK, EXIT_UNUSABLE, EXIT_REFUSED = 0, 1, 3


def manifest_issues(root: Path, behavior: str, hashes: dict[str, str] | None = None) -> dict[str, list[str]]:
    """A behavior's feature files against the CY101 manifest: ``{"modality_files_missing",
    "checksum_mismatch"}`` (file names). ``hashes`` (relative path -> sha256) saves hashing files
    already hashed."""
    from mosaic.data.download import remote_files, sha256_of

    missing, mismatch = [], []
    for f in remote_files():
        name = f.path.removeprefix("features/")
        modality = name.removeprefix(f"{behavior}_").removesuffix(".txt")
        if f.path == name or not name.startswith(f"{behavior}_") or "_" in modality:  # lift_slow_* is not lift's
            continue
        p = root / f.path
        if not p.is_file():
            missing.append(name)
        elif ((hashes or {}).get(f.path) or sha256_of(p)) != f.sha256:
            mismatch.append(name)
    return {"modality_files_missing": missing, "checksum_mismatch": mismatch}


def check_features(data: str | Path | None, catalog: Catalog, behaviors: list[str] | None = None
                   ) -> tuple[dict, int]:
    """``({"behaviors": {behavior: report}}, exit code)`` of the CY101 feature files of
    ``catalog``'s behaviors, in the JSON schema of ``mosaic data check --json``; the exit code is 1
    when a feature file is missing or differs from the manifest's sha256."""
    names = dict.fromkeys(catalog.check_behavior(b) for b in (behaviors or catalog.behavior_names))
    root = resolve_data_dir(data)
    from mosaic.data.layouts.features import DEFAULT_TRANSFORMS
    from mosaic.data.transforms import transform_dataset

    out = {}
    for b in names:  # the repairs the default input transforms make count too (an overflowed histogram bin)
        bd = transform_dataset({b: load_behavior(b, data)}, DEFAULT_TRANSFORMS)[b]
        out[b] = {**bd.report.to_json(), **manifest_issues(root, b), "display": catalog.behavior_display(b)}
    bad = any(r["modality_files_missing"] or r["checksum_mismatch"] for r in out.values())
    return {"behaviors": out}, EXIT_UNUSABLE if bad else EXIT_OK


def format_check(result: dict) -> str:
    lines = []
    for b, r in result["behaviors"].items():
        mods = ", ".join(f"{m} ({d})" for m, d in r["modalities"].items())
        lines.append(f"{b} [{r.get('display', b)}]: {r['trials']} trials kept; modalities: {mods}")
        lines.append(f"  NaN values: {r['nan_values']} in the files, {r['nan_values_kept']} in kept trials "
                     "(repaired with the training-fold mean at use)")
        if r.get("transformed"):
            shown = ", ".join(f"{m} -> {t}" for m, t in r["transformed"].items())
            lines.append(f"  input transforms: {shown}; values repaired: {r.get('transform_repairs', 0)} "
                         "(negative counts set to 0)")
        for key, label in (("modality_files_missing", "modality files missing (in the CY101 manifest)"),
                           ("checksum_mismatch", "files differing from the CY101 manifest (sha256)"),
                           ("dropped_rows", "dropped rows (malformed)"),
                           ("missing_trials", "missing trials"),
                           ("excluded_rows", "excluded rows (no_object / not in catalog)")):
            items = r.get(key, [])
            if not items and key in ("modality_files_missing", "checksum_mismatch"):
                continue
            shown = ", ".join(items[:8]) + (f", ... (+{len(items) - 8})" if len(items) > 8 else "")
            lines.append(f"  {label}: {len(items)}" + (f": {shown}" if items else ""))
    return "\n".join(lines)


def _validate(modality: str, a: np.ndarray, kind: str | None = None, channels: int = HAPTIC_CHANNELS) -> str | None:
    """Why an array cannot be that modality (of that kind: frames, audio, timeseries; CY101's by its
    modality's name), or None: the checks extraction makes, so what ``data check`` calls usable
    ``train`` uses."""
    kind = kind or {"vision": "frames", "audio": "audio", "haptic": "timeseries"}.get(modality)
    if kind == "frames":
        if a.ndim != 4 or a.shape[-1] != 3 or a.dtype != np.uint8 or a.shape[0] == 0:
            return f"{modality} must be (frames >= 1, H, W, 3) uint8, got {a.shape} {a.dtype}"
    elif kind == "audio":
        if a.ndim not in (1, 2) or a.shape[0] == 0:
            return f"{modality} must be (samples,) or (samples, channels), got {a.shape}"
    elif kind == "timeseries":
        if a.ndim != 2 or a.shape[1] != channels or a.shape[0] < 2:
            return f"{modality} must be (samples >= 2, {channels}), got {a.shape}"
    return None


def _read_checked(rs: RecordingSet, t, m: str) -> tuple[tuple[int, ...], np.dtype, dict]:
    """``(shape, dtype, stats)`` of one recording, read as extraction reads it: a streamed video
    decoded to its end frame by frame (small, bounded memory), anything else read whole. ``stats``:
    the layout's ``recording_stats`` (rates, dropped frames) and, for audio, the clipped samples.

    Raises:
        RecordingError: the recording cannot be used, naming its file and why.
    """
    from mosaic.data.decode.audio import clipped_samples

    kind = rs.modality_kind(m)
    stats = dict(rs.recording_stats(t, m) or {})
    if stats and kind == "frames":
        for _ in rs.read_frames(t, m, 4, 16):  # every frame decoded, a few kept
            pass
        return tuple(stats.pop("shape")), np.dtype(np.uint8), stats
    a = np.asarray(rs.read(t, m))
    why = _validate(m, a, kind, rs.channels(m) if kind == "timeseries" else HAPTIC_CHANNELS)
    if why:
        raise RecordingError(why)
    stats.pop("shape", None)
    if kind == "audio" and "clipped_samples" not in stats:
        stats["clipped_samples"] = clipped_samples(a) if a.dtype.kind == "f" else 0
    if a.dtype.kind == "f":
        stats["nan_values"] = int((~np.isfinite(a)).sum())
    return a.shape, a.dtype, stats


def _modality_summary(rs: RecordingSet, m: str, lengths: list[int], shapes: set, stats: list[dict]) -> dict:
    """What ``data check`` reports of one modality over a behavior's usable recordings."""
    rate = rs.rate(m)
    found = [s["found_rate"] for s in stats if s.get("found_rate")]
    out = {"mean_length": float(np.mean(lengths)) if lengths else None, "min_length": min(lengths) if lengths
           else None, "max_length": max(lengths) if lengths else None, "shapes": sorted(list(s) for s in shapes),
           "declared_rate": rate,
           "mean_seconds": float(np.mean(lengths)) / rate if lengths and rate else None,
           "found_rates": [round(min(found), 3), round(max(found), 3)] if found else None}
    for k in ("dropped_frames", "clipped_samples"):
        if any(k in s for s in stats):
            out[k] = int(sum(s.get(k, 0) for s in stats))
    return out


def check_recordings(rs: RecordingSet, behaviors: list[str] | None = None, progress: bool = True) -> tuple[dict, int]:
    """Read every recording of ``rs``; ``({"format", "root", "behaviors": {b: report}, "totals"},
    exit code)``. Per modality: lengths, shapes, the declared rate and the seconds it gives, the
    rates found (file recordings' timestamps), dropped frames and clipped audio samples."""
    result: dict = {"format": rs.format, "root": str(rs.root), "behaviors": {}}
    totals = {"trials": 0, "usable": 0, "missing": 0, "defective": 0, "refused": 0, "repaired": 0, "excluded": 0}
    for b in rs.select(behaviors):
        trials = rs.trials(b)
        issues = rs.issues(b)
        mods = rs.modalities(b)
        lengths: dict[str, list[int]] = {m: [] for m in mods}
        shapes: dict[str, set] = {m: set() for m in mods}
        stats: dict[str, list[dict]] = {m: [] for m in mods}
        nan_values = 0
        usable = 0
        for t in tqdm(trials, desc=f"check {b}", file=sys.stderr, disable=not progress, leave=False):
            ok = True
            for m in mods:
                try:
                    shape, _, st = _read_checked(rs, t, m)
                except RecordingError as e:
                    (issues.refused if e.kind == "refused" else issues.defective).append(f"{m}:{t.name} ({e})")
                    ok = False
                    continue
                nan_values += st.pop("nan_values", 0)
                lengths[m].append(int(shape[0]))
                shapes[m].add(tuple(int(s) for s in shape[1:]))
                stats[m].append(st)
            usable += ok
        texts = {o for o in {t.object for t in trials} if rs.texts(b, o) is not None}
        entry = {
            "modalities": {m: _modality_summary(rs, m, v, shapes[m], stats[m]) for m, v in lengths.items()},
            "trials": len(trials), "usable_trials": usable, "nan_values": nan_values,
            "objects_with_text": len(texts),
            **issues.to_json(),
            "notes": rs.notes(b),
            "streams": rs.streams(b),
        }
        result["behaviors"][b] = entry
        totals["trials"] += len(trials)
        totals["usable"] += usable
        for k in ("missing", "defective", "refused", "repaired", "excluded"):
            totals[k] += len(entry[k])
    result["totals"] = totals
    rc = EXIT_REFUSED if totals["refused"] else EXIT_UNUSABLE if totals["defective"] else EXIT_OK
    result["exit_code"] = rc
    return result, rc


def check_dataset_dir(open_fn: Callable[[Path], RecordingSet], data: str | Path | None, fmt: str) -> tuple[dict, int]:
    """Open and check a dataset; an unsafe or unreadable metadata file is a report, not a
    traceback."""
    root = resolve_data_dir(data)
    try:
        rs = open_fn(root)
    except UnsafePickleError as e:
        return {"format": fmt, "root": str(root), "error": str(e), "refused": [f"{e.path} ({e.refused})"],
                "exit_code": EXIT_REFUSED}, EXIT_REFUSED
    except RecordingError as e:  # e.g. a metadata file linking out of the dataset root
        rc = EXIT_REFUSED if e.kind == "refused" else EXIT_UNUSABLE
        return {"format": fmt, "root": str(root), "error": str(e), "exit_code": rc}, rc
    except (CorruptPickleError, ValueError) as e:
        return {"format": fmt, "root": str(root), "error": str(e), "exit_code": EXIT_UNUSABLE}, EXIT_UNUSABLE
    return check_recordings(rs)


def _modality_text(m: str, v: dict) -> str:
    """``camera (mean length 60.0, 2.00 s at 30 fps declared, 29.97 found, 0 dropped frames)``."""
    if v["mean_length"] is None:
        return f"{m} (-)"
    parts = [f"mean length {v['mean_length']:.1f}"]
    if v.get("mean_seconds") is not None:
        parts.append(f"{v['mean_seconds']:.2f} s at {v['declared_rate']:g}/s declared")
    if v.get("found_rates"):
        lo, hi = v["found_rates"]
        parts.append(f"{lo:g}/s found" if lo == hi else f"{lo:g}-{hi:g}/s found")
    if "dropped_frames" in v:
        parts.append(f"{v['dropped_frames']} dropped frames")
    if "clipped_samples" in v:
        parts.append(f"{v['clipped_samples']} clipped samples")
    return f"{m} ({', '.join(parts)})"


def format_raw_check(result: dict) -> str:
    """Human text of a ``check_recordings`` / ``check_dataset_dir`` result."""
    if "behaviors" not in result:
        return f"{result['format']} dataset {result['root']}: {result.get('error', 'unusable')}"
    lines = [f"{result['format']} dataset {result['root']}"]
    for b, r in result["behaviors"].items():
        mods = ", ".join(_modality_text(m, v) for m, v in r["modalities"].items())
        lines.append(f"{b}: {r['usable_trials']} of {r['trials']} trials usable; {mods}")
        for key in ("missing", "defective", "refused", "repaired", "excluded"):
            items = r[key]
            shown = "; ".join(items[:5]) + (f"; ... (+{len(items) - 5})" if len(items) > 5 else "")
            lines.append(f"  {key}: {len(items)}" + (f": {shown}" if items else ""))
        lines += [f"  {m}: declared {v['declared_rate']:g} Hz, found "
                  + (f"{v['found_rate']:.4g} Hz" if v["found_rate"] is not None else "- (no timestamps)")
                  + f", {v['dropped']} dropped"
                  + (f", trials of {v['mean_seconds']:.3g} s on average" if v.get("mean_seconds") else "")
                  for m, v in r.get("streams", {}).items()]
        lines += [f"  warning: {n}" for n in r.get("notes", [])]
    t = result["totals"]
    lines.append(f"totals: {t['usable']} of {t['trials']} trials usable, {t['missing']} missing, "
                 f"{t['defective']} defective, {t['refused']} refused, {t['repaired']} repaired "
                 f"(exit code {result['exit_code']})")
    return "\n".join(lines)
