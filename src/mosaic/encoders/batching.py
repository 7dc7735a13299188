"""Batching of frozen-encoder inputs: RGB frames and mono waveforms to tensors, chunked
inference."""

from __future__ import annotations

from collections.abc import Callable
from math import gcd

import numpy as np
import torch

from mosaic.devices import resolve_device, to_host, uses_half


def run_batched(fn: Callable[[torch.Tensor], torch.Tensor], batch: np.ndarray, batch_size: int,
                device: str | torch.device = "cpu", half: bool = False) -> np.ndarray:
    """``fn`` over ``batch`` in chunks of ``batch_size`` on ``device`` (each chunk copied there, in
    float16 when ``half``), under ``torch.inference_mode``; ``(N, dim)`` float32 on the CPU."""
    x = torch.as_tensor(np.ascontiguousarray(batch, dtype=np.float32))
    outs = []
    with torch.inference_mode():
        for i in range(0, x.shape[0], batch_size):
            chunk = x[i:i + batch_size].to(device)
            outs.append(to_host(fn(chunk.half() if half else chunk).float()))
    if not outs:
        raise ValueError("encode got an empty batch")
    return np.concatenate(outs).astype(np.float32)


def chunk_size(requested: int | None, device: torch.device, cpu: int, accelerator: int) -> int:
    """Rows per inference chunk: ``requested`` when given, else ``cpu`` on a CPU and ``accelerator``
    elsewhere.

    A convolutional network's activations for a few frames stay in a CPU core's cache, for 64 frames
    they do not: EfficientNet-Lite0 runs 1.7x faster per frame in chunks of 4 than of 64 on one core
    (26 against 45 ms), with the same values, while a GPU wants large batches."""
    return int(requested) if requested else (cpu if device.type == "cpu" else accelerator)


def place(model: torch.nn.Module, device: str | torch.device, half: bool) -> tuple[torch.device, bool]:
    """Move a frozen network to ``device`` (float16 when ``half`` and it is a CUDA GPU) -> (device,
    half used)."""
    dev = resolve_device(device)
    use_half = uses_half(dev, half)
    model.to(dev)
    if use_half:
        model.half()
    return dev, use_half


def image_batch(x: np.ndarray) -> torch.Tensor:
    """RGB frames ``(H, W, 3)`` or ``(N, H, W, 3)`` (uint8 0-255, or float 0-1) -> ``(N, 3, H, W)``
    float 0-1."""
    a = np.asarray(x)
    if a.ndim == 3:
        a = a[None]
    if a.ndim != 4 or a.shape[-1] != 3:
        raise ValueError(f"expected RGB frames (H, W, 3) or (N, H, W, 3), got shape {a.shape}")
    a = np.ascontiguousarray(a) if a.flags.writeable else a.copy()
    t = torch.from_numpy(a).permute(0, 3, 1, 2)
    return t.float() / 255.0 if a.dtype == np.uint8 else t.float()


def image_frames(x: np.ndarray) -> np.ndarray:
    """RGB frames ``(H, W, 3)`` or ``(N, H, W, 3)`` (uint8, or float 0-1, rounded to 8 bits) ->
    ``(N, H, W, 3)`` uint8."""
    a = np.asarray(x)
    if a.ndim == 3:
        a = a[None]
    if a.ndim != 4 or a.shape[-1] != 3:
        raise ValueError(f"expected RGB frames (H, W, 3) or (N, H, W, 3), got shape {a.shape}")
    if a.dtype != np.uint8:
        a = np.clip(np.round(a.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    return a


#: PIL's filters by name
PIL_FILTERS = ("bilinear", "bicubic")


def pil_resize_center_crop(x: np.ndarray, size: int, resample: str, crop: str) -> torch.Tensor:
    """RGB frames -> ``(N, 3, size, size)`` float 0-1, as the reference image pipelines make them:
    the shorter side resized to ``size`` by PIL (``resample`` "bilinear" or "bicubic"; the longer
    side floored), 8-bit, then the centre square cut at offsets rounded as torchvision's
    ``CenterCrop`` rounds (``crop`` "round") or as transformers' ``center_crop`` floors them
    ("floor")."""
    from PIL import Image

    frames = image_frames(x)
    n, h, w = frames.shape[:3]
    nh, nw = (int(size * h / w), size) if w <= h else (size, int(size * w / h))
    offset = (lambda d: int(round(d / 2.0))) if crop == "round" else (lambda d: d // 2)
    top, left = offset(nh - size), offset(nw - size)
    filt = {"bilinear": Image.Resampling.BILINEAR, "bicubic": Image.Resampling.BICUBIC}[resample]
    out = np.empty((n, size, size, 3), np.uint8)
    for i, f in enumerate(frames):
        im = Image.fromarray(f)
        if (nw, nh) != (w, h):
            im = im.resize((nw, nh), filt)
        out[i] = np.asarray(im)[top:top + size, left:left + size]
    return torch.from_numpy(out).permute(0, 3, 1, 2).float() / 255.0


def resize_center_crop(x: torch.Tensor, size: int, mode: str) -> torch.Tensor:
    """Resize ``(N, C, H, W)`` so the shorter side is ``size`` (antialiased), then crop the centre
    square."""
    h, w = x.shape[-2:]
    scale = size / min(h, w)
    nh, nw = max(size, int(h * scale)), max(size, int(w * scale))  # floor, as torchvision and CLIP do
    if (nh, nw) != (h, w):
        x = torch.nn.functional.interpolate(x, size=(nh, nw), mode=mode, antialias=True, align_corners=False)
    top, left = (nh - size) // 2, (nw - size) // 2
    return x[..., top:top + size, left:left + size].clamp(0.0, 1.0)


def audio_batch(x: np.ndarray, sample_rate: int, target_rate: int) -> np.ndarray:
    """Mono waveforms ``(S,)`` or ``(N, S)`` at ``sample_rate`` -> ``(N, S')`` float32 at
    ``target_rate``."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2:
        raise ValueError(f"expected mono waveforms (S,) or (N, S), got shape {a.shape}")
    if int(sample_rate) != int(target_rate):
        from scipy.signal import resample_poly

        g = gcd(int(sample_rate), int(target_rate))
        a = resample_poly(a, int(target_rate) // g, int(sample_rate) // g, axis=-1)
    return a.astype(np.float32)
