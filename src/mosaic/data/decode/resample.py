"""The paper's temporal resampling (``mosaic.data.raw.preprocess.resample_time``), streamed: input
frames arrive one by one, output frames leave as soon as every input they blend has arrived.

Output ``i`` is a weighted sum of a few input frames: the Gaussian anti-alias filter (sigma ``(s -
1) / 2`` when shortening by ``s``, truncated at 4 sigma, edges clamped, as ``gaussian_filter1d(mode
="nearest")``) followed by linear interpolation at position ``pos[i]``. Where the inputs are evenly
spaced, ``pos[i] = (i + 0.5) * n / length - 0.5`` gives ``resample_time``'s numbers; timestamps give
other positions (:func:`positions_from_times`). Only the outputs whose window is open are held, so a
minute of video at 10 fps out costs a few frames of memory, not 600. """

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np


def even_positions(n_in: int, length: int) -> np.ndarray:
    """Input positions of ``length`` outputs over ``n_in`` evenly spaced inputs (centres
    aligned)."""
    return np.clip((np.arange(length) + 0.5) * (n_in / length) - 0.5, 0, n_in - 1)


def positions_from_times(times: np.ndarray, start: float, span: float, length: int) -> np.ndarray:
    """Input positions of ``length`` outputs evenly spread over ``[start, start + span)`` seconds,
    for inputs that start at ``times`` (sorted, seconds): each input covers the interval up to the
    next, so a dropped frame leaves its neighbours in place. Evenly spaced times give
    :func:`even_positions`."""
    times = np.asarray(times, np.float64)
    n = len(times)
    if n == 1:
        return np.zeros(length)
    step = float(np.median(np.diff(times)))
    centres = times + step / 2
    t = start + (np.arange(length) + 0.5) * (span / length)
    return np.clip(np.interp(t, centres, np.arange(n, dtype=np.float64),
                             left=(t[0] - centres[0]) / step, right=n - 1), 0, n - 1)


def blend_weights(n_in: int, pos: np.ndarray, antialias: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(first, weights)``: output ``i`` is ``sum_k weights[i, k] * x[first[i] + k]`` (weights past
    the last input are 0)."""
    length = len(pos)
    scale = n_in / length
    sigma = (scale - 1) / 2 if antialias and scale > 1 else 0.0
    radius = int(4.0 * sigma + 0.5)
    ks = np.arange(-radius, radius + 1)
    g = np.exp(-0.5 * (ks / sigma) ** 2) if sigma > 0 else np.ones(1)
    g = g / g.sum()
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, n_in - 1)
    w = pos - lo
    first = np.clip(lo - radius, 0, n_in - 1)
    width = 2 * radius + 2
    weights = np.zeros((length, width))
    rows = np.arange(length)[:, None]
    for base, share in ((lo, 1 - w), (hi, w)):
        idx = np.clip(base[:, None] + ks[None], 0, n_in - 1) - first[:, None]
        np.add.at(weights, (np.broadcast_to(rows, idx.shape), idx), share[:, None] * g[None])
    return first, weights


def stream_resample(frames: Iterable[np.ndarray], n_in: int, pos: np.ndarray,
                    antialias: bool = True) -> Iterator[np.ndarray]:
    """Resample a stream of ``n_in`` same-shaped frames to ``len(pos)`` outputs (float32), yielded
    in order as soon as each is complete.

    Raises:
        ValueError: the stream ended before ``n_in`` frames, or held frames of several shapes.
    """
    first, weights = blend_weights(n_in, pos, antialias)
    last = first + np.array([np.flatnonzero(r)[-1] if r.any() else 0 for r in weights])
    acc: dict[int, np.ndarray] = {}
    opened = done = 0
    length = len(pos)
    j = -1
    tmp = None
    for j, frame in enumerate(frames):
        if j >= n_in:
            break
        f = np.asarray(frame, np.float32)
        if tmp is None or tmp.shape != f.shape:
            tmp = np.empty_like(f)
        while opened < length and first[opened] <= j:
            acc[opened] = np.zeros_like(f)
            opened += 1
        for i in range(done, opened):
            if acc[i].shape != f.shape:
                raise ValueError(f"frame {j} has shape {f.shape}, earlier ones {acc[i].shape}")
            k = j - first[i]
            if k < weights.shape[1] and weights[i, k]:  # in place: no temporary frame per blend
                acc[i] += np.multiply(f, np.float32(weights[i, k]), out=tmp)
        while done < opened and last[done] <= j:
            yield acc.pop(done)
            done += 1
    if done < length:
        raise ValueError(f"the stream ended after {j + 1} of its {n_in} frames")


def to_uint8(frame: np.ndarray) -> np.ndarray:
    """A blended frame back to uint8, as ``resample_video`` rounds."""
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8)
