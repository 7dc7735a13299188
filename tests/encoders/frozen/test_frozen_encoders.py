"""Frozen encoders: real EfficientNet-Lite0 / aiSFX weights, true-shape CLIP / Wav2CLIP with random
weights."""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import mosaic.encoders.weights  # noqa: F401 - registers the built-in frozen encoders
from mosaic.encoders.batching import resize_center_crop
from mosaic.encoders.frozen.aisfx import (
    BLOCK_FRAMES,
    load_aisfx_checkpoint,
    mel_filterbank,
    packaged_checkpoint_path,
)
from mosaic.encoders.frozen.clip import CLIP_MEAN, CLIP_STD, MODEL_ID
from mosaic.encoders.frozen.efficientnet import IMAGENET_MEAN, IMAGENET_STD, packaged_weights_path
from mosaic.encoders.frozen.wav2clip import WEIGHTS_ENV
from mosaic.encoders.weights import WeightsFileError
from mosaic.registry import FROZEN_ENCODERS

SAMPLE_DATA = Path(__import__("matplotlib").get_data_path()) / "sample_data"
MILITARY_UNIFORM = 652  # ImageNet class of matplotlib's grace_hopper.jpg


def sha16(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


@pytest.fixture(scope="module")
def hopper() -> np.ndarray:
    return np.asarray(Image.open(SAMPLE_DATA / "grace_hopper.jpg").convert("RGB"))


@pytest.fixture(scope="module")
def blue_pack() -> np.ndarray:
    return np.asarray(Image.open(SAMPLE_DATA / "Minduka_Present_Blue_Pack.png").convert("RGB"))


def test_registry_lists_builtin_encoders() -> None:
    assert {"efficientnet-lite0", "aisfx", "clip-vit-b32", "wav2clip"} <= set(FROZEN_ENCODERS.names())


def test_resize_center_crop_shapes() -> None:
    x = torch.rand(2, 3, 300, 500)
    out = resize_center_crop(x, 224, "bicubic")
    assert out.shape == (2, 3, 224, 224)
    assert float(out.min()) >= 0.0 and float(out.max()) <= 1.0
    flat = torch.full((1, 3, 100, 60), 0.25)
    assert torch.allclose(resize_center_crop(flat, 224, "bilinear"), torch.full((1, 3, 224, 224), 0.25), atol=1e-6)


# ---------------------------------------------------------------- efficientnet-lite0 (real ImageNet
# weights)

@pytest.fixture(scope="module")
def effnet():
    return FROZEN_ENCODERS.create("efficientnet-lite0")


def test_efficientnet_identity(effnet) -> None:
    assert (effnet.id, effnet.modality, effnet.dim) == ("efficientnet-lite0", "vision", 1280)
    assert effnet.weights_hash == sha16(packaged_weights_path())


def test_efficientnet_preprocess(effnet, hopper: np.ndarray) -> None:
    assert hopper.shape == (600, 512, 3)
    x = effnet.preprocess(hopper)
    assert x.shape == (1, 3, 224, 224) and x.dtype == np.float32
    gray = effnet.preprocess(np.full((2, 50, 80, 3), 0.5, np.float32))
    want = (128 / 255 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD)  # floats read as 8-bit, as PIL reads them
    assert gray.shape == (2, 3, 224, 224)
    assert np.allclose(gray[:, :, 100, 100], want, atol=1e-5)
    assert np.allclose(effnet.preprocess(np.full((40, 40, 3), 128, np.uint8))[0, :, 0, 0],
                       (128 / 255 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD), atol=1e-5)


def torchvision_imagenet_pipeline(img: np.ndarray, size: int = 224) -> np.ndarray:
    """efficientnet-lite-pytorch's documented preprocessing (``Resize(224)``, ``CenterCrop(224)``,
    ``ToTensor``, ImageNet ``Normalize``) as torchvision runs it on a PIL image: ``Resize`` is PIL's
    bilinear resize of the shorter side (the longer floored), ``CenterCrop`` cuts at
    ``int(round((h - size) / 2))``; written out here since torchvision cannot be installed beside
    CPU torch 2.13."""
    im = Image.fromarray(img)
    w, h = im.size
    nw, nh = (size, int(size * h / w)) if w <= h else (int(size * w / h), size)
    im = im.resize((nw, nh), Image.Resampling.BILINEAR)
    top, left = int(round((nh - size) / 2.0)), int(round((nw - size) / 2.0))
    a = np.asarray(im.crop((left, top, left + size, top + size)), np.float32) / 255.0
    return ((a - np.array(IMAGENET_MEAN, np.float32)) / np.array(IMAGENET_STD, np.float32)).transpose(2, 0, 1)


def test_efficientnet_preprocess_is_the_packages_documented_pipeline(effnet, hopper: np.ndarray) -> None:
    for img in (hopper, hopper[:300], hopper[:, :201], hopper[:299], hopper[:299, :457]):
        img = np.ascontiguousarray(img)
        np.testing.assert_allclose(effnet.preprocess(img)[0], torchvision_imagenet_pipeline(img), atol=1e-6,
                                   err_msg=str(img.shape))


def test_efficientnet_real_weights_classify(effnet, hopper: np.ndarray, blue_pack: np.ndarray) -> None:
    emb = effnet.encode(np.concatenate([effnet.preprocess(hopper), effnet.preprocess(blue_pack)]))
    assert emb.shape == (2, 1280) and emb.dtype == np.float32 and np.isfinite(emb).all()
    assert (emb >= 0).all()  # pooled ReLU6 features
    logits = effnet.model._fc(torch.from_numpy(emb))
    assert int(logits[0].argmax()) == MILITARY_UNIFORM
    assert cosine(emb[0], emb[1]) < 0.9


def test_efficientnet_batching_is_consistent(hopper: np.ndarray, blue_pack: np.ndarray) -> None:
    enc = FROZEN_ENCODERS.create("efficientnet-lite0", batch_size=1)
    x = np.concatenate([enc.preprocess(hopper), enc.preprocess(blue_pack)])
    together = FROZEN_ENCODERS.create("efficientnet-lite0", batch_size=8).encode(x)
    assert np.allclose(enc.encode(x), together, atol=1e-4)
    # the CPU's default chunk (4) is a speed choice only: the features are those of one large batch,
    # bit for bit
    x = np.concatenate([x] * 5)
    np.testing.assert_array_equal(FROZEN_ENCODERS.create("efficientnet-lite0").encode(x),
                                  FROZEN_ENCODERS.create("efficientnet-lite0", batch_size=64).encode(x))


def test_efficientnet_bad_weights_file(tmp_path) -> None:
    cut = tmp_path / "lite0-cut.pth"
    cut.write_bytes(packaged_weights_path().read_bytes()[:50_000])
    with pytest.raises(WeightsFileError, match=r"lite0-cut\.pth"):
        FROZEN_ENCODERS.create("efficientnet-lite0", weights=cut)
    with pytest.raises(FileNotFoundError, match="missing.pth"):
        FROZEN_ENCODERS.create("efficientnet-lite0", weights=tmp_path / "missing.pth")


# ---------------------------------------------------------------- aisfx (real weights)

def tone(freq: float, seconds: float, sr: int) -> np.ndarray:
    return np.sin(2 * np.pi * freq * np.arange(int(seconds * sr)) / sr).astype(np.float32)


@pytest.fixture(scope="module")
def aisfx():
    return FROZEN_ENCODERS.create("aisfx")


def test_aisfx_identity(aisfx) -> None:
    assert (aisfx.id, aisfx.modality, aisfx.dim) == ("aisfx", "audio", 512)
    assert aisfx.weights_hash == sha16(packaged_checkpoint_path())


def test_aisfx_checkpoint_loads_with_weights_only(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = []
    real_load = torch.load

    def spy(*args, **kwargs):
        seen.append(kwargs.get("weights_only"))
        return real_load(*args, **kwargs)

    monkeypatch.setattr(torch, "load", spy)
    state = load_aisfx_checkpoint(packaged_checkpoint_path())
    assert seen == [True]
    assert state["conv_block1.conv1.weight"].shape == (64, 1, 3, 3)
    assert state["conv_block4.conv2.weight"].shape == (512, 512, 3, 3)
    assert not any(k.startswith(("embedding_net.", "fc.")) for k in state)


def test_mel_filterbank() -> None:
    fb = mel_filterbank()
    assert fb.shape == (96, 1025)
    assert np.allclose(fb.sum(axis=1), 1.0)
    freqs = np.linspace(0, 22050, 1025)
    peaks = freqs[fb.argmax(axis=1)]
    assert np.all(np.diff(peaks) > 0)
    centre_mel = np.linspace(0, 2595 * np.log10(1 + 22050 / 700), 98)[1:-1]
    assert np.allclose(peaks, 700 * (10 ** (centre_mel / 2595) - 1), atol=22050 / 1024)


def test_aisfx_preprocess_layout(aisfx) -> None:
    sr = 44100
    spec = aisfx.preprocess(tone(1000.0, 3.0, sr), sample_rate=sr)
    assert spec.shape == (1, 1 + 3 * sr // 1024, 96) and spec.dtype == np.float32  # time-major (frames, mels)
    band = int(np.argmax(spec[0, 10:-10].mean(axis=0)))
    centres = 700 * (10 ** (np.linspace(0, 2595 * np.log10(1 + 22050 / 700), 98)[1:-1] / 2595) - 1)
    assert abs(centres[band] - 1000.0) < 150.0
    assert 0.0 <= spec.min() and spec.max() <= 1.0
    short = aisfx.preprocess(tone(1000.0, 0.5, sr), sample_rate=sr)
    assert short.shape == (1, BLOCK_FRAMES, 96) and np.all(short[0, 30:] == 0)  # padded to one aisfx block
    resampled = aisfx.preprocess(tone(1000.0, 3.0, 16000), sample_rate=16000)
    assert resampled.shape == spec.shape
    assert int(np.argmax(resampled[0, 10:-10].mean(axis=0))) == band


def test_aisfx_real_weights(aisfx) -> None:
    sr = 44100
    noise = np.random.default_rng(0).standard_normal(3 * sr).astype(np.float32)
    batch = np.concatenate([aisfx.preprocess(tone(440.0, 3.0, sr), sample_rate=sr),
                            aisfx.preprocess(noise, sample_rate=sr),
                            aisfx.preprocess(tone(450.0, 3.0, sr), sample_rate=sr)])
    emb = aisfx.encode(batch)
    assert emb.shape == (3, 512) and emb.dtype == np.float32 and np.isfinite(emb).all()
    assert cosine(emb[0], emb[1]) < cosine(emb[0], emb[2])  # a tone is nearer a close tone than noise
    assert cosine(emb[0], emb[1]) < 0.95
    assert np.allclose(aisfx.encode(batch[:1]), emb[:1], atol=1e-4)  # batch-independent, deterministic


def test_aisfx_bad_weights_file(tmp_path) -> None:
    cut = tmp_path / "aisfx-cut.pth"
    cut.write_bytes(packaged_checkpoint_path().read_bytes()[:100_000])
    with pytest.raises(WeightsFileError, match=r"aisfx-cut\.pth"):
        FROZEN_ENCODERS.create("aisfx", weights=cut)


# ---------------------------------------------------------------- wav2clip (true architecture,
# random weights)

WAV2CLIP_SHAPES = {  # a few entries of the released Wav2CLIP.pt (audio_* part)
    "audio_encoder.spectrogram.window": (512,),
    "audio_encoder.conv1.weight": (64, 1, 7, 7),
    "audio_encoder.layer2.0.downsample.0.weight": (128, 64, 1, 1),
    "audio_encoder.layer4.1.conv2.weight": (512, 512, 3, 3),
    "audio_transform.sequential.0.weight": (512, 512),
    "audio_transform.sequential.3.bias": (512,),
}


@pytest.fixture(scope="module")
def wav2clip():
    return FROZEN_ENCODERS.create("wav2clip", random_init=True)


def test_wav2clip_architecture(wav2clip) -> None:
    sd = wav2clip.model.state_dict()
    for k, shape in WAV2CLIP_SHAPES.items():
        assert tuple(sd[k].shape) == shape, k
    assert not any(k.startswith("audio_encoder.fc") for k in sd)
    params = sum(p.numel() for p in wav2clip.model.parameters())
    assert params == 11_689_512 - 1000 * 512 - 1000 - 2 * 64 * 7 * 7 + 2 * (512 * 512 + 512)
    assert (wav2clip.id, wav2clip.modality, wav2clip.dim) == ("wav2clip", "audio", 512)


def test_wav2clip_front_end(wav2clip) -> None:
    x = wav2clip.preprocess(tone(440.0, 2.0, 44100), sample_rate=44100)
    assert x.shape == (1, 32000) and x.dtype == np.float32
    spec = wav2clip.model.audio_encoder.spectrogram(torch.from_numpy(x))
    assert spec.shape == (1, 1, 257, 1 + 32000 // 353)
    assert int(spec[0, 0].mean(dim=1).argmax()) == round(440 * 512 / 16000)
    assert wav2clip.preprocess(np.zeros(100), sample_rate=16000).shape == (1, 512)


def test_wav2clip_encode(wav2clip) -> None:
    sr = 16000
    a = wav2clip.preprocess(tone(300.0, 1.5, sr), sample_rate=sr)
    b = wav2clip.preprocess(np.random.default_rng(1).standard_normal(int(1.5 * sr)) * 0.1, sample_rate=sr)
    emb = wav2clip.encode(np.concatenate([a, b]))
    assert emb.shape == (2, 512) and emb.dtype == np.float32 and np.isfinite(emb).all()
    assert not np.allclose(emb[0], emb[1])
    assert np.allclose(wav2clip.encode(a)[0], emb[0], atol=1e-4)  # per-clip standardisation: batch-independent
    again = FROZEN_ENCODERS.create("wav2clip", random_init=True)
    assert again.weights_hash == wav2clip.weights_hash
    assert np.allclose(again.encode(a), emb[:1], atol=1e-5)


def test_wav2clip_loads_checkpoint(wav2clip, tmp_path) -> None:
    state = {k: v.clone() for k, v in wav2clip.model.state_dict().items()}
    state["image_transform.sequential.0.weight"] = torch.zeros(512, 512)  # other entries are ignored
    path = tmp_path / "Wav2CLIP.pt"
    torch.save(state, path)
    enc = FROZEN_ENCODERS.create("wav2clip", path=path)
    assert enc.weights_hash == sha16(path)
    x = wav2clip.preprocess(tone(500.0, 1.0, 16000), sample_rate=16000)
    assert np.allclose(enc.encode(x), wav2clip.encode(x), atol=1e-5)
    untransformed = FROZEN_ENCODERS.create("wav2clip", path=path, transform=False)
    assert untransformed.encode(x).shape == (1, 512)
    assert not np.allclose(untransformed.encode(x), enc.encode(x))


def test_wav2clip_env_default_path(wav2clip, tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "w.safetensors"
    from safetensors.torch import save_file

    save_file({k: v.contiguous() for k, v in wav2clip.model.state_dict().items()}, str(path))
    monkeypatch.setenv(WEIGHTS_ENV, str(path))
    assert FROZEN_ENCODERS.create("wav2clip").weights_hash == sha16(path)


def test_wav2clip_missing_and_bad_files(wav2clip, tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(WEIGHTS_ENV, raising=False)
    monkeypatch.setenv("MOSAIC_CACHE", str(tmp_path / "cache"))
    with pytest.raises(FileNotFoundError, match=r"Wav2CLIP\.pt.*path="):
        FROZEN_ENCODERS.create("wav2clip")
    good = tmp_path / "good.pt"
    torch.save(wav2clip.model.state_dict(), good)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:200_000])
    with pytest.raises(WeightsFileError, match=r"cut\.pt"):
        FROZEN_ENCODERS.create("wav2clip", path=cut)
    wrong = tmp_path / "wrong.pt"
    torch.save({"audio_encoder.conv1.weight": torch.zeros(64, 1, 7, 7)}, wrong)
    with pytest.raises(ValueError, match=r"wrong\.pt: not a Wav2CLIP checkpoint"):
        FROZEN_ENCODERS.create("wav2clip", path=wrong)


# ---------------------------------------------------------------- clip-vit-b32 image tower (true
# ViT-B/32, random)

@pytest.fixture(scope="module")
def clip_vision():
    return FROZEN_ENCODERS.create("clip-vit-b32", random_init=True)


@pytest.fixture(scope="module")
def clip_vision_dir(clip_vision, tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("clip-vision")
    clip_vision.model.save_pretrained(d)
    return d


def test_clip_vision_architecture(clip_vision) -> None:
    cfg = clip_vision.model.config
    assert (cfg.image_size, cfg.patch_size, cfg.hidden_size, cfg.num_hidden_layers, cfg.projection_dim) == (
        224, 32, 768, 12, 512)
    sd = clip_vision.model.state_dict()
    assert sd["vision_model.embeddings.patch_embedding.weight"].shape == (768, 3, 32, 32)
    assert sd["vision_model.embeddings.position_embedding.weight"].shape == (50, 768)
    assert sd["visual_projection.weight"].shape == (512, 768)
    assert (clip_vision.id, clip_vision.modality, clip_vision.dim) == ("clip-vit-b32", "vision", 512)


def test_clip_vision_preprocess(clip_vision, hopper: np.ndarray) -> None:
    x = clip_vision.preprocess(hopper)
    assert x.shape == (1, 3, 224, 224) and x.dtype == np.float32
    gray = clip_vision.preprocess(np.full((30, 90, 3), 200, np.uint8))
    assert np.allclose(gray[0, :, 5, 5], (200 / 255 - np.array(CLIP_MEAN)) / np.array(CLIP_STD), atol=1e-5)
    with pytest.raises(ValueError, match="RGB"):
        clip_vision.preprocess(np.zeros((4, 32, 32)))


def test_clip_vision_preprocess_matches_transformers(clip_vision, hopper: np.ndarray) -> None:
    """Same pixels as CLIP's own image processor (transformers' PIL backend,
    openai/clip-vit-base-patch32 defaults)."""
    from transformers import CLIPImageProcessorPil

    proc = CLIPImageProcessorPil()
    assert proc.size == {"shortest_edge": 224} and tuple(proc.image_mean) == CLIP_MEAN
    frames = [hopper, np.ascontiguousarray(hopper[:300]), np.ascontiguousarray(hopper[:, :200])]
    ref = proc(images=frames, return_tensors="np")["pixel_values"]
    mine = np.concatenate([clip_vision.preprocess(f) for f in frames])
    assert mine.shape == ref.shape == (3, 3, 224, 224)
    np.testing.assert_allclose(mine, ref, atol=1e-6)  # pixel for pixel: PIL bicubic, floored crop offsets
    odd = np.ascontiguousarray(hopper[:299, :457])  # margins of odd size: the crop offsets' rounding shows
    np.testing.assert_allclose(clip_vision.preprocess(odd), proc(images=[odd], return_tensors="np")["pixel_values"],
                               atol=1e-6)


def test_clip_vision_encode(clip_vision, hopper: np.ndarray, blue_pack: np.ndarray) -> None:
    x = np.concatenate([clip_vision.preprocess(hopper), clip_vision.preprocess(blue_pack)])
    emb = clip_vision.encode(x)
    assert emb.shape == (2, 512) and emb.dtype == np.float32 and np.isfinite(emb).all()
    assert not np.allclose(emb[0], emb[1])


def test_clip_vision_from_directory(clip_vision, clip_vision_dir: Path, hopper: np.ndarray) -> None:
    enc = FROZEN_ENCODERS.create("clip-vit-b32", path=clip_vision_dir)
    assert enc.weights_hash == sha16(clip_vision_dir / "model.safetensors")
    x = clip_vision.preprocess(hopper)
    assert np.allclose(enc.encode(x), clip_vision.encode(x), atol=1e-5)


def test_clip_vision_from_hf_cache(clip_vision_dir: Path, tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MOSAIC_CLIP_PATH", raising=False)
    repo = tmp_path / "hub" / ("models--" + MODEL_ID.replace("/", "--"))
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text("0123abcd")
    shutil.copytree(clip_vision_dir, repo / "snapshots" / "0123abcd")
    enc = FROZEN_ENCODERS.create("clip-vit-b32", cache_dir=tmp_path / "hub")
    assert enc.weights_path == repo / "snapshots" / "0123abcd"
    assert enc.dim == 512


def test_clip_vision_missing_weights(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MOSAIC_CLIP_PATH", raising=False)
    with pytest.raises(FileNotFoundError, match=r"openai/clip-vit-base-patch32.*MOSAIC_CLIP_PATH"):
        FROZEN_ENCODERS.create("clip-vit-b32", cache_dir=tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match=r"config\.json"):
        FROZEN_ENCODERS.create("clip-vit-b32", path=tmp_path)


def test_clip_vision_corrupt_weights(clip_vision_dir: Path, tmp_path) -> None:
    bad = tmp_path / "bad-clip"
    bad.mkdir()
    shutil.copy(clip_vision_dir / "config.json", bad / "config.json")
    with open(clip_vision_dir / "model.safetensors", "rb") as f:
        (bad / "model.safetensors").write_bytes(f.read(1_000_000))
    with pytest.raises(ValueError, match="bad-clip"):
        FROZEN_ENCODERS.create("clip-vit-b32", path=bad)
    os.remove(bad / "model.safetensors")
    with pytest.raises(FileNotFoundError, match="model.safetensors"):
        FROZEN_ENCODERS.create("clip-vit-b32", path=bad)


def test_mosaic_aisfx_network_equals_aisfx_own(aisfx) -> None:
    """mosaic's EmbeddingNet gives aisfx's own network's embeddings exactly (aisfx's code is never
    imported by mosaic; the test imports it to compare)."""
    from aisfx.models.cnn2d import EmbeddingNet

    theirs = EmbeddingNet("max", 3, 1, 64)
    theirs.load_state_dict(load_aisfx_checkpoint(packaged_checkpoint_path()))
    theirs.eval()
    x = torch.from_numpy(aisfx.preprocess(tone(440.0, 2.5, 44100), sample_rate=44100))
    with torch.inference_mode():
        assert torch.equal(aisfx.model(x), theirs(x))


def test_aisfx_weights_from_the_environment(monkeypatch) -> None:
    from mosaic.encoders.frozen.aisfx import default_checkpoint_path

    monkeypatch.setenv("MOSAIC_AISFX_WEIGHTS", "/somewhere/checkpoint.pth")
    assert str(default_checkpoint_path()) == "/somewhere/checkpoint.pth"
