"""Video files (PyAV) and image folders (Pillow) as streams of frames: probed cheaply (packets
demuxed, not decoded; files counted), decoded one frame at a time, resized while decoded.

A stream's frames carry their own times: a video file's presentation timestamps, an image folder's
``k / rate``. A trial ``window`` ``(t0, t1)`` (seconds on the file's own clock) keeps the frames
that start in it (within half a frame: ``k / fps`` as a float rounds either way). ``size``
resizes every frame so its shorter side is ``size`` pixels (the frozen encoder's input size), in the
decoder (swscale) or Pillow, before a frame leaves it. """

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.data.decode.errors import DecodeError
from mosaic.extras import require

VIDEO_EXTENSIONS = (".mp4", ".webm", ".mkv", ".avi", ".mov")
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png")


@dataclass(frozen=True)
class StreamInfo:
    """What a probe finds: frame start ``times`` (seconds, sorted, inside the window), the window's
    ``start`` and ``span`` (seconds), the frame size, the rate the file states (None: none) and the
    frames missing from its time line."""

    path: Path
    times: np.ndarray
    start: float
    span: float
    width: int
    height: int
    stated_rate: float | None
    dropped: int

    @property
    def frames(self) -> int:
        return len(self.times)

    @property
    def found_rate(self) -> float | None:
        """Frames per second the timestamps give (median interval)."""
        return 1.0 / float(np.median(np.diff(self.times))) if len(self.times) > 1 else self.stated_rate


def _dropped(times: np.ndarray) -> int:
    """Frames missing from an even time line: gaps of more than 1.5 median intervals."""
    if len(times) < 3:
        return 0
    d = np.diff(times)
    step = float(np.median(d))
    return int(np.sum(np.maximum(np.rint(d / step) - 1, 0))) if step > 0 else 0


def _window(times: np.ndarray, window: tuple[float, float] | None, rate: float, path: Path
            ) -> tuple[np.ndarray, float, float]:
    """The frame times inside ``window`` and the window's start and span (the whole stream
    without one: its first frame to the end of its last)."""
    if len(times) == 0:
        raise DecodeError(f"{path}: no frames")
    if window is None:
        step = float(np.median(np.diff(times))) if len(times) > 1 else 1.0 / rate
        return times, float(times[0]), float(times[-1] - times[0] + step)
    t0, t1 = window
    half = 0.5 * (float(np.median(np.diff(times))) if len(times) > 1 else 1.0 / rate)  # a frame starts near t0
    kept = times[(times >= t0 - half) & (times < t1 - half)]
    if len(kept) == 0:
        raise DecodeError(f"{path}: no frame in the window [{t0:g}, {t1:g}) s (the stream spans "
                          f"{times[0]:.3f} to {times[-1]:.3f} s)")
    return kept, float(t0), float(t1 - t0)


def _open(path: Path):
    av = require("av", "data", "reading video files")

    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as e:
        raise DecodeError(f"{path}: not a readable video file ({type(e).__name__}: {e})") from e
    if not container.streams.video:
        container.close()
        raise DecodeError(f"{path}: holds no video stream (not a video file, or truncated)")
    return container


def probe_video(path: Path, rate: float, window: tuple[float, float] | None = None) -> StreamInfo:
    """A video file's frame times from its packets (demuxed, not decoded); ``rate``: the declared
    one (used where the file has a single frame)."""
    av = require("av", "data", "reading video files")

    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        tb = float(stream.time_base)
        pts = [p.pts for p in container.demux(stream) if p.pts is not None and p.size > 0]
        stated = float(stream.average_rate) if stream.average_rate else None
        w, h = stream.codec_context.width, stream.codec_context.height
    except av.error.FFmpegError as e:
        raise DecodeError(f"{path}: cannot be read to its end ({type(e).__name__}: {e}); truncated?") from e
    finally:
        container.close()
    times = np.sort(np.asarray(pts, np.float64)) * tb
    kept, start, span = _window(times, window, rate, path)
    return StreamInfo(path, kept, start, span, int(w), int(h), stated, _dropped(kept))


def target_size(width: int, height: int, size: int | None) -> tuple[int, int]:
    """``(width, height)`` with the shorter side ``size`` (floor, as the encoders' own resize;
    unchanged without a size)."""
    if not size:
        return width, height
    scale = size / min(width, height)
    return max(size, int(width * scale)), max(size, int(height * scale))


def iter_video(info: StreamInfo, size: int | None = None, threads: bool = True) -> Iterator[np.ndarray]:
    """The frames of a probed video inside its window, in order, ``(H, W, 3)`` uint8 RGB, resized
    (:func:`target_size`) while decoded; decoding stops at the window's end.

    Raises:
        DecodeError: the file cannot be decoded (truncated, corrupt), naming it.
    """
    av = require("av", "data", "reading video files")

    container = _open(info.path)
    w, h = target_size(info.width, info.height, size)
    first, last = info.times[0] - 1e-6, info.times[-1] + 1e-6
    try:
        stream = container.streams.video[0]
        if threads:
            stream.thread_type = "AUTO"
        if first > 0.5:  # a later trial of a long recording: seek to the keyframe before its window
            container.seek(int(first / float(stream.time_base)), stream=stream, backward=True)
        for frame in container.decode(stream):
            t = frame.time
            if t is None or t < first:
                continue
            if t > last:
                break
            yield frame.to_ndarray(width=w, height=h, format="rgb24", interpolation="BILINEAR")
    except av.error.FFmpegError as e:
        raise DecodeError(f"{info.path}: cannot be decoded ({type(e).__name__}: {e}); truncated or corrupt?") from e
    finally:
        container.close()


def image_files(folder: Path) -> list[Path]:
    """The images of a frame folder, ordered by name."""
    return sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file())


def probe_images(folder: Path, rate: float, window: tuple[float, float] | None = None) -> StreamInfo:
    """An image folder as a stream at ``rate`` frames per second (the first image's size)."""
    from PIL import Image

    files = image_files(folder)
    if not files:
        raise DecodeError(f"{folder}: no .jpg / .png images")
    try:
        with Image.open(files[0]) as im:
            w, h = im.size
    except OSError as e:
        raise DecodeError(f"{files[0]}: not a readable image ({e})") from e
    times = np.arange(len(files)) / float(rate)
    kept, start, span = _window(times, window, rate, folder)
    return StreamInfo(Path(folder), kept, start, span, int(w), int(h), float(rate), 0)


def iter_images(info: StreamInfo, rate: float, size: int | None = None) -> Iterator[np.ndarray]:
    """The images of a probed folder inside its window, ``(H, W, 3)`` uint8 RGB, resized
    (:func:`target_size`) as they are read."""
    from PIL import Image

    files = image_files(info.path)
    w, h = target_size(info.width, info.height, size)
    first = int(round(info.times[0] * rate))
    for f in files[first:first + info.frames]:
        try:
            with Image.open(f) as im:
                im = im.convert("RGB")
                if im.size != (info.width, info.height):
                    raise DecodeError(f"{f}: {im.size[0]}x{im.size[1]}, the folder's first image "
                                      f"{info.width}x{info.height}")
                if (w, h) != im.size:
                    im = im.resize((w, h), Image.BILINEAR)
                yield np.asarray(im, np.uint8)
        except OSError as e:
            raise DecodeError(f"{f}: not a readable image ({e})") from e


def write_video(path: Path, frames, rate: float, codec: str = "libx264", bitrate: int | None = None,
                crf: int | None = None, preset: str | None = None) -> Path:
    """Write ``(H, W, 3)`` uint8 frames (an iterable) as a video file (H.264 in MP4 by default):
    what the tests, examples and benchmarks record with (``crf``, ``preset``: libx264's
    options)."""
    import fractions

    av = require("av", "data", "reading video files")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as out:
        stream = None
        for f in frames:
            f = np.asarray(f, np.uint8)
            if stream is None:
                stream = out.add_stream(codec, rate=fractions.Fraction(rate).limit_denominator(1001))
                stream.width, stream.height = f.shape[1] - f.shape[1] % 2, f.shape[0] - f.shape[0] % 2
                stream.pix_fmt = "yuv420p"
                if bitrate:
                    stream.bit_rate = bitrate
                opts = {"crf": str(crf)} if crf is not None else {}
                if preset:
                    opts["preset"] = preset
                if opts:
                    stream.options = opts
            frame = av.VideoFrame.from_ndarray(f[:stream.height, :stream.width], format="rgb24")
            out.mux(stream.encode(frame))
        if stream is not None:
            out.mux(stream.encode())
    return path
