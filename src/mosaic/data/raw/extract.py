"""One extraction path for every raw layout: preprocess, run the frozen encoders once, assemble
BehaviorData.

Per behavior: video resampled to the average frame count and encoded frame by frame (the per-frame
embeddings are cached, their time average is the ``vision`` row), audio resampled to the average
sample count and encoded as one clip (``audio``), torques resampled to 50 Hz over the duration
(``haptic``, ``(T, 7)`` float32, cached too). A warm cache reads no recording at all: only file
metadata is touched. """

from __future__ import annotations

import inspect
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mosaic import allocator
from mosaic.data.behavior_data import BehaviorData, BehaviorReport, assemble
from mosaic.data.layouts.recordings import RecordingError, RecordingSet, Trial
from mosaic.data.raw.prefetch import prefetch
from mosaic.data.raw.preprocess import (
    BehaviorTiming,
    fill_nan_time,
    resample_time,
    to_mono,
)
from mosaic.encoders.frozen.base import FrozenEncoder, load_frozen_encoder
from mosaic.encoders.frozen.cache import CacheKey, FeatureCache

HAPTIC_ID = "haptic-resample"
HAPTIC_VERSION = "1"


@dataclass
class ExtractOptions:
    """Preprocessing choices that enter the cache keys (``*_params`` go to
    ``encoder.preprocess``)."""

    vision_params: dict[str, Any] = field(default_factory=dict)
    audio_params: dict[str, Any] = field(default_factory=dict)
    antialias: bool = True
    batch_size: int = 64
    progress: bool = True
    device: str = "cpu"  # where the frozen encoders run (not in the keys: float32 results agree across devices)
    half: bool = False  # float16 on a CUDA GPU (in the keys, as "precision", when it is used)
    modalities: tuple[str, ...] | None = None  # only these are read and encoded (None: all; not in the keys)
    hub: dict[str, Any] = field(default_factory=dict)  # where Hub weights come from (not in the keys: hashed)
    malloc: str = "retain"  # the C allocator's policy while encoding (mosaic.allocator; not in the keys)


def _preprocess(enc: FrozenEncoder, x: np.ndarray, params: dict[str, Any], **auto: Any) -> np.ndarray:
    """``enc.preprocess(x, **params)``, adding ``auto`` arguments (e.g. ``sample_rate``) the encoder
    takes."""
    sig = inspect.signature(enc.preprocess)
    takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    extra = {k: v for k, v in auto.items() if k not in params and (takes_any or k in sig.parameters)}
    return np.asarray(enc.preprocess(x, **params, **extra))


class _Batcher:
    """Collects preprocessed items of several recordings and encodes them in batches of ``size``
    rows; ``done`` holds ``(tag, embeddings)`` in the order the items came (an :meth:`end` marker
    as ``(tag, None)``, in its place)."""

    def __init__(self, enc: FrozenEncoder, size: int) -> None:
        self.enc, self.size = enc, size
        self.items: list[tuple[Any, np.ndarray | None]] = []
        self.rows = 0
        self.done: list[tuple[Any, np.ndarray | None]] = []

    def add(self, tag: Any, x: np.ndarray) -> None:
        self.items.append((tag, x))
        self.rows += len(x)
        if self.rows >= self.size:
            self.flush()

    def end(self, tag: Any) -> None:
        """A marker (a recording's last chunk was added) that leaves with the items before it."""
        if self.items:
            self.items.append((tag, None))
        else:
            self.done.append((tag, None))

    def flush(self) -> None:
        if not self.items:
            return
        xs = [x for _, x in self.items if x is not None]
        out = np.asarray(self.enc.encode(np.concatenate(xs)), dtype=np.float32) if xs else None
        if xs and out.shape != (self.rows, self.enc.dim):
            raise ValueError(f"frozen encoder {self.enc.id} returned shape {out.shape} for {self.rows} inputs, "
                             f"expected ({self.rows}, {self.enc.dim})")
        i = 0
        for tag, x in self.items:
            if x is None:
                self.done.append((tag, None))
                continue
            self.done.append((tag, out[i:i + len(x)]))
            i += len(x)
        self.items, self.rows = [], 0


def _precision(enc: FrozenEncoder) -> dict[str, str]:
    """``{"precision": "float16"}`` for an encoder running in half precision: its features differ,
    so do its keys (float32 keys stay as they were); and the encoder's ``front_end`` where it names
    one (a changed preprocessing is not served features of the old one)."""
    out = {"precision": "float16"} if getattr(enc, "half", False) else {}
    front_end = getattr(enc, "front_end", None)
    return {**out, "front_end": front_end} if isinstance(front_end, str) else out


def vision_key(enc: FrozenEncoder, trial: Trial, timing: BehaviorTiming, opts: ExtractOptions,
               modality: str = "vision", decode: dict | None = None) -> CacheKey:
    """``decode``: what the layout's streamed decoding does (``RecordingSet.decode_params``; none
    for the default read-and-resample, whose keys stay as they were)."""
    params = {"frames": timing.video_frames, "antialias": opts.antialias, "resample": "linear-centre",
              "preprocess": opts.vision_params, **_precision(enc), **({"decode": decode} if decode else {})}
    return CacheKey(enc.id, enc.weights_hash, params, trial.sources[modality].identity)


def audio_key(enc: FrozenEncoder, trial: Trial, timing: BehaviorTiming, opts: ExtractOptions,
              modality: str = "audio", decode: dict | None = None) -> CacheKey:
    params = {"samples": timing.audio_samples, "sample_rate": timing.audio_rate, "antialias": opts.antialias,
              "resample": "linear-centre", "mono": "mean", "preprocess": opts.audio_params, **_precision(enc)}
    return CacheKey(enc.id, enc.weights_hash, params, trial.sources[modality].identity)


def haptic_key(trial: Trial, timing: BehaviorTiming, opts: ExtractOptions, modality: str = "haptic") -> CacheKey:
    params = {"samples": timing.haptic_samples, "antialias": opts.antialias, "resample": "linear-centre",
              "nan": "interpolate"}
    return CacheKey(HAPTIC_ID, HAPTIC_VERSION, params, trial.sources[modality].identity)


@dataclass
class _Acc:
    """Per-behavior results and defects while extracting."""

    values: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    dropped: dict[str, str] = field(default_factory=dict)
    nan_values: int = 0

    def fail(self, trial: Trial, modality: str, err: RecordingError) -> None:
        self.dropped.setdefault(trial.name, f"{modality}:{trial.name} ({err.kind}: {err})")


def _read_vision(rs: RecordingSet, t: Trial, timing: BehaviorTiming, opts: ExtractOptions, acc: _Acc,
                 modality: str, size: int | None) -> Iterator[np.ndarray]:
    """Chunks of the trial's frames resampled in time (streamed by layouts of video files)."""
    try:
        yield from rs.read_frames(t, modality, timing.video_frames, size, opts.antialias)
    except RecordingError:
        raise
    except ValueError as e:  # a decoder's error names the file
        raise RecordingError(str(e), "corrupt") from e


def _read_audio(rs: RecordingSet, t: Trial, timing: BehaviorTiming, opts: ExtractOptions, acc: _Acc,
                modality: str, size: int | None) -> Iterator[np.ndarray]:
    try:
        wave = to_mono(rs.read(t, modality))
        if not np.isfinite(wave).all():  # repaired by interpolation (silence if none is finite), counted
            acc.nan_values += int((~np.isfinite(wave)).sum())
            wave = np.nan_to_num(fill_nan_time(wave)[0])
        out = resample_time(wave, timing.audio_samples, opts.antialias)
    except RecordingError:
        raise
    except ValueError as e:  # e.g. a waveform too short to resample: that recording is unusable
        raise RecordingError(str(e), "corrupt") from e
    yield out


def _audio_timing(rs: RecordingSet, modality: str, timing: BehaviorTiming) -> BehaviorTiming:
    """The behavior's timing for one of its audio modalities: a second microphone at another rate
    than the first gets the same duration in its own samples (the first's timing unchanged)."""
    rate = rs.rate(modality)
    if rate is None or timing.avg_audio_samples is None or int(rate) == int(timing.audio_rate):
        return timing
    return replace(timing, avg_audio_samples=timing.avg_audio_samples * float(rate) / timing.audio_rate,
                   audio_rate=int(rate))


#: encoder batches read and preprocessed ahead of the encoder (it never waits for the reader
#: between batches; frames: 3 x 64 preprocessed 224 px frames, about 115 MB)
PREFETCH_BATCHES = 3
#: per frozen modality kind (frames, audio): how to read a recording (chunks), its cache key, its
#: batch size, the unit its progress counts, and the automatic ``preprocess`` arguments
_FROZEN = {
    "frames": (_read_vision, vision_key, lambda n: n, "trial", lambda timing: {}),
    "audio": (_read_audio, audio_key, lambda n: max(1, n // 4), "clip",
              lambda timing: {"sample_rate": timing.audio_rate}),
}


def _extract_frozen(rs: RecordingSet, modality: str, trials: list[Trial], enc: FrozenEncoder, cache: FeatureCache,
                    timing: BehaviorTiming, opts: ExtractOptions, acc: _Acc) -> None:
    """Frozen embeddings of one modality for ``trials``: from the cache, else read (a video
    streamed in chunks, resized to the encoder's ``input_size`` where the layout decodes), preprocess
    and encode in batches (then cached). Reading and preprocessing run a few chunks ahead of the
    encoder, in a thread."""
    kind = rs.modality_kind(modality)
    read, key_of, batch_of, unit, auto = _FROZEN[kind]
    if kind == "audio":
        timing = _audio_timing(rs, modality, timing)
    params = opts.vision_params if kind == "frames" else opts.audio_params
    size = getattr(enc, "input_size", None) if kind == "frames" else None
    keys = {t.name: key_of(enc, t, timing, opts, modality, rs.decode_params(t, modality, size)) for t in trials}
    todo = []
    for t in trials:
        v = cache.get(keys[t.name], dim=enc.dim)
        if v is None:
            todo.append(t)
        else:
            acc.values.setdefault(t.name, {})[modality] = v
    if not todo:
        return
    allocator.apply(opts.malloc)

    def chunks():  # (trial, preprocessed chunk | None at its end | the trial's RecordingError)
        for t in todo:
            try:
                for x in read(rs, t, timing, opts, acc, modality, size):
                    yield t, _preprocess(enc, x, params, **auto(timing))
            except RecordingError as e:
                yield t, e
                continue
            yield t, None

    batcher = _Batcher(enc, batch_of(opts.batch_size))
    parts: dict[str, list[np.ndarray]] = {}
    bar = tqdm(total=len(todo), desc=f"{todo[0].behavior}: {enc.id}", unit=unit, file=sys.stderr,
               disable=not opts.progress, leave=False)
    ahead = PREFETCH_BATCHES * batcher.size  # rows: the encoder's next batches wait ready for it
    for t, x in prefetch(chunks(), weight=_rows, limit=ahead):
        if isinstance(x, RecordingError):
            acc.fail(t, modality, x)
            bar.update()
        elif x is None:
            batcher.end((t, True))
            bar.update()
        else:
            batcher.add((t, False), x)
        _drain(batcher, cache, modality, keys, acc, parts)
    batcher.flush()
    _drain(batcher, cache, modality, keys, acc, parts)
    bar.close()


def _rows(item: tuple) -> int:
    """A prefetched chunk's rows (a marker or an error: 0)."""
    x = item[1]
    return len(x) if isinstance(x, np.ndarray) else 0


def _drain(batcher: _Batcher, cache: FeatureCache, modality: str, keys: dict[str, CacheKey], acc: _Acc,
           parts: dict[str, list[np.ndarray]]) -> None:
    """The trials whose every chunk is encoded: their embeddings cached and kept (a trial that
    failed part way is dropped with its chunks)."""
    for (t, _), emb in batcher.done:
        if t.name in acc.dropped:
            parts.pop(t.name, None)
            continue
        if emb is not None:
            parts.setdefault(t.name, []).append(emb)
            continue
        got = parts.pop(t.name, [])
        v = got[0] if len(got) == 1 else np.concatenate(got)
        cache.put(keys[t.name], v)
        acc.values.setdefault(t.name, {})[modality] = v
    batcher.done.clear()


def _extract_haptic(rs: RecordingSet, trials: list[Trial], cache: FeatureCache, timing: BehaviorTiming,
                    opts: ExtractOptions, acc: _Acc, modality: str = "haptic") -> None:
    """A multichannel time series (CY101's joint torques), resampled to 50 Hz over the behavior's
    duration."""
    channels = rs.channels(modality)
    for t in trials:
        key = haptic_key(t, timing, opts, modality)
        v = cache.get(key)
        if v is None:
            try:
                raw = np.asarray(rs.read(t, modality))
                if raw.ndim != 2 or raw.shape[1] != channels or raw.shape[0] < 2:
                    raise RecordingError(f"{modality} must be (samples >= 2, {channels}), got {raw.shape}",
                                         "corrupt")
            except RecordingError as e:
                acc.fail(t, modality, e)
                continue
            fixed, n_fixed = fill_nan_time(raw)
            acc.nan_values += n_fixed + int(np.isnan(fixed).sum())
            v = resample_time(fixed, timing.haptic_samples, opts.antialias).astype(np.float32)
            cache.put(key, v)
        acc.values.setdefault(t.name, {})[modality] = v


def _extract_vector(rs: RecordingSet, trials: list[Trial], acc: _Acc, modality: str) -> None:
    """A feature vector, used as it is stored (NaNs repaired later with the training-fold mean)."""
    for t in trials:
        try:
            v = np.asarray(rs.read(t, modality), dtype=np.float32).reshape(-1)
        except RecordingError as e:
            acc.fail(t, modality, e)
            continue
        acc.values.setdefault(t.name, {})[modality] = v


def _chosen(rs: RecordingSet, behavior: str, opts: ExtractOptions) -> list[str]:
    """The behavior's modalities that ``opts.modalities`` keeps (all of them by default)."""
    return [m for m in rs.modalities(behavior) if opts.modalities is None or m in opts.modalities]


def extract_behavior(rs: RecordingSet, behavior: str, encoders: dict[str, FrozenEncoder], cache: FeatureCache,
                     opts: ExtractOptions | None = None, timing: BehaviorTiming | None = None) -> BehaviorData:
    """``BehaviorData`` of one behavior: trials with every modality readable, in (object, trial)
    order.

    ``timing``: the target lengths (default: this dataset's averages); a trained model's, for new
    trials."""
    opts = opts or ExtractOptions()
    trials = rs.trials(behavior)
    issues = rs.issues(behavior)
    mods = _chosen(rs, behavior, opts)
    acc = _Acc()
    if trials:
        timing = timing or rs.timing(behavior)
        for kind in ("frames", "audio", "timeseries", "vector"):  # CY101: vision, audio, haptic, as always
            for m in mods:
                if rs.modality_kind(m) != kind:
                    continue
                if kind in _FROZEN:
                    _extract_frozen(rs, m, trials, encoders[m], cache, timing, opts, acc)
                elif kind == "timeseries":
                    _extract_haptic(rs, trials, cache, timing, opts, acc, m)
                else:
                    _extract_vector(rs, trials, acc, m)
    kept = [t for t in trials if t.name not in acc.dropped and set(mods) <= set(acc.values.get(t.name, {}))]
    rows: dict[str, list[np.ndarray]] = {}
    shapes: dict[str, tuple[int, ...]] = {}
    for m in mods:
        kind = rs.modality_kind(m)
        if kind == "timeseries":
            ch = rs.channels(m)
            shapes[m] = (timing.haptic_samples, ch) if trials else (0, ch)
            rows[m] = [acc.values[t.name][m] for t in kept]
        elif kind == "vector":
            rows[m] = [acc.values[t.name][m] for t in kept]
            shapes[m] = rows[m][0].shape if rows[m] else (0,)
        else:  # the per-frame (per-clip) embeddings' time average is the modality's vector
            shapes[m] = (encoders[m].dim,)
            rows[m] = [acc.values[t.name][m].mean(axis=0) for t in kept]
    report = BehaviorReport(
        nan_values=acc.nan_values,
        dropped_rows=issues.defective + issues.refused + list(acc.dropped.values()),
        missing_trials=list(issues.missing),
        excluded_rows=list(issues.excluded),
    )
    if issues.repaired and opts.progress:  # BehaviorReport has no field for repairs: say them here
        shown = "; ".join(issues.repaired[:5]) + (f"; ... (+{len(issues.repaired) - 5})" if len(issues.repaired) > 5
                                                   else "")
        print(f"{behavior}: {len(issues.repaired)} recordings repaired: {shown}", file=sys.stderr)
    return assemble(behavior, [(t.object, t.trial) for t in kept], rows, shapes, report)


def _encoders(rs: RecordingSet, behaviors: list[str], vision_encoder: str | FrozenEncoder,
              audio_encoder: str | FrozenEncoder, opts: ExtractOptions, vision_options: dict | None,
              audio_options: dict | None) -> dict[str, FrozenEncoder]:
    """The frozen encoders ``behaviors`` need, built on ``opts.device`` (instances are used as
    given)."""
    needs = list(dict.fromkeys(m for b in behaviors for m in _chosen(rs, b, opts)))
    chosen = {"frames": (vision_encoder, vision_options), "audio": (audio_encoder, audio_options)}
    kind_of = {"frames": "vision", "audio": "audio"}
    out: dict[str, FrozenEncoder] = {}
    for m in needs:
        kind = rs.modality_kind(m)
        if kind not in chosen:
            continue
        enc, o = chosen[kind]
        declared = rs.frozen_encoder(m)
        if declared is not None and declared != (enc if isinstance(enc, str) else getattr(enc, "id", None)):
            enc, o = declared, None  # the dataset's own choice for this modality
        out[m] = enc if not isinstance(enc, str) else load_frozen_encoder(enc, kind_of[kind], opts.device, opts.half,
                                                                          hub=opts.hub, **(o or {}))
    return out


def extract_one(rs: RecordingSet, behavior: str, vision_encoder: str, audio_encoder: str,
                cache_dir: str | Path | None, opts: ExtractOptions, vision_options: dict | None,
                audio_options: dict | None) -> BehaviorData:
    """One behavior with its own encoders and cache handle: what a Ray task runs (on the worker's
    device)."""
    encoders = _encoders(rs, [behavior], vision_encoder, audio_encoder, opts, vision_options, audio_options)
    return extract_behavior(rs, behavior, encoders, FeatureCache(cache_dir), opts)


def extract(rs: RecordingSet, behaviors: list[str] | None = None, vision_encoder: str | FrozenEncoder =
            "efficientnet-lite0", audio_encoder: str | FrozenEncoder = "aisfx", cache_dir: str | Path | None = None,
            opts: ExtractOptions | None = None, vision_options: dict | None = None,
            audio_options: dict | None = None, engine: Any = None) -> dict[str, BehaviorData]:
    """``{behavior: BehaviorData}`` of a dataset in any raw layout, frozen features from (and into)
    the cache.

    ``engine`` (Ray, or the local one with several workers): one task per behavior, each building
    its encoders where it runs; the cache folder must then be one every worker can reach (a shared
    file system for Ray). """
    opts = opts or ExtractOptions()
    chosen = rs.select(behaviors)
    spread = engine is not None and (engine.name != "local" or getattr(engine, "workers", 1) > 1)
    if spread and isinstance(vision_encoder, str) and isinstance(audio_encoder, str) and len(chosen) > 1:
        calls = [(rs, b, vision_encoder, audio_encoder, cache_dir, opts, vision_options, audio_options)
                 for b in chosen]
        done = dict(engine.map(extract_one, calls, gpu=opts.device not in ("cpu", "meta"), parallel=True))
        return {b: done[i] for i, b in enumerate(chosen)}
    encoders = _encoders(rs, chosen, vision_encoder, audio_encoder, opts, vision_options, audio_options)
    cache = FeatureCache(cache_dir)
    out = {b: extract_behavior(rs, b, encoders, cache, opts) for b in chosen}
    if opts.progress:
        s = cache.stats
        print(f"frozen features: {s.hits} cached, {s.writes} computed"
              + (f", {s.repaired} unreadable cache entries recomputed" if s.repaired else ""), file=sys.stderr)
    return out
