"""CLIP text encoder: tokenizer files built from the shipped CLIP BPE, true-architecture model with
random weights."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mosaic.registry import FROZEN_ENCODERS, TEXT_ENCODERS
from mosaic.text.clip import build_clip_tokenizer_files, bytes_to_unicode, load_clip_tokenizer
from mosaic.text.encoders import create_text_encoder, load_text_encoder

CAT_IDS = [49406, 320, 1125, 539, 320, 2368, 49407]  # CLIP's tokens for "a photo of a cat"


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory) -> Path:
    """A Hugging Face-format directory: random CLIPTextModelWithProjection (ViT-B/32 text tower) +
    tokenizer."""
    from transformers import CLIPTextConfig, CLIPTextModelWithProjection

    d = tmp_path_factory.mktemp("clip-text")
    torch.manual_seed(0)
    CLIPTextModelWithProjection(CLIPTextConfig()).save_pretrained(d)
    build_clip_tokenizer_files(d)
    return d


@pytest.fixture(scope="module")
def encoder(clip_dir: Path):
    return create_text_encoder("clip-vit-b32", path=str(clip_dir))


def test_bytes_to_unicode() -> None:
    table = bytes_to_unicode()
    assert len(table) == 256 and len(set(table.values())) == 256
    assert table[ord("a")] == "a" and table[ord(" ")] == "Ġ"


def test_tokenizer_files(clip_dir: Path) -> None:
    vocab = json.loads((clip_dir / "vocab.json").read_text(encoding="utf-8"))
    assert len(vocab) == 49408
    assert vocab["<|startoftext|>"] == 49406 and vocab["<|endoftext|>"] == 49407
    assert vocab["a"] == 64 and vocab["a</w>"] == 320 and vocab["cat</w>"] == 2368
    merges = (clip_dir / "merges.txt").read_text(encoding="utf-8").splitlines()
    assert merges[0] == "#version: 0.2" and len(merges) == 1 + 48894
    assert merges[1] == "i n"


def test_known_token_ids(encoder) -> None:
    assert encoder.tokenizer("a photo of a cat")["input_ids"] == CAT_IDS
    tok = encoder.tokenize(["a photo of a cat", "A  PHOTO of a cat"])
    assert tok["input_ids"].tolist() == [CAT_IDS, CAT_IDS]  # lower-cased, whitespace collapsed
    long = encoder.tokenize(["word " * 200])
    assert long["input_ids"].shape == (1, 77) and int(long["input_ids"][0, -1]) == 49407


def test_registered_with_true_architecture(encoder) -> None:
    assert "clip-vit-b32" in TEXT_ENCODERS.names()
    cfg = encoder.model.config
    assert (cfg.vocab_size, cfg.hidden_size, cfg.num_hidden_layers, cfg.num_attention_heads,
            cfg.max_position_embeddings, cfg.projection_dim) == (49408, 512, 12, 8, 77, 512)
    assert encoder.dim == 512
    digest = hashlib.sha256(Path(encoder.model.name_or_path, "model.safetensors").read_bytes()).hexdigest()
    assert encoder.weights_hash == digest[:16] and encoder.id == f"clip-vit-b32:{digest[:12]}"


def test_encode(encoder) -> None:
    texts = ["a photo of a cat", "this object is heavy and made of metal", "soft squishy foam"]
    emb = encoder.encode(texts)
    assert emb.shape == (3, 512) and emb.dtype == np.float32
    assert np.allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    assert np.allclose(encoder.encode(texts), emb)  # deterministic
    alone = encoder.encode(["a photo of a cat"])  # padding in a batch does not change an embedding
    assert np.allclose(alone[0], emb[0], atol=1e-5)
    assert float(emb[0] @ emb[1]) < 0.999
    assert encoder.encode([]).shape == (0, 512)


def test_cached_wrapper(clip_dir: Path, tmp_path) -> None:
    cached = load_text_encoder("clip-vit-b32", cache_dir=tmp_path, path=str(clip_dir))
    first = cached.encode(["a heavy cup", "a light cup"])
    assert cached.encoded == 2
    assert np.allclose(cached.encode(["a light cup"]), first[1:])
    assert cached.encoded == 2


def test_tokenizer_fallback_when_directory_has_none(clip_dir: Path, tmp_path, monkeypatch) -> None:
    bare = tmp_path / "weights-only"
    bare.mkdir()
    for f in ("config.json", "model.safetensors"):
        (bare / f).symlink_to(clip_dir / f)
    monkeypatch.setenv("MOSAIC_CACHE", str(tmp_path / "cache"))
    tok = load_clip_tokenizer(bare)
    assert tok("a photo of a cat")["input_ids"] == CAT_IDS
    assert (tmp_path / "cache" / "clip-tokenizer" / "vocab.json").is_file()


def test_missing_directory(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("MOSAIC_CLIP_PATH", raising=False)
    with pytest.raises(FileNotFoundError, match="config.json"):
        create_text_encoder("clip-vit-b32", path=str(tmp_path))
    with pytest.raises(FileNotFoundError, match="not found locally"):
        create_text_encoder("clip-vit-b32", cache_dir=str(tmp_path / "hub"))


def test_full_clip_checkpoint_serves_both_towers(tmp_path) -> None:
    """A hub-style ``CLIPModel`` directory (both towers, as openai/clip-vit-base-patch32) loads for
    each."""
    from transformers import CLIPConfig, CLIPModel

    cfg = CLIPConfig(
        text_config={"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2, "num_attention_heads": 2},
        vision_config={"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2, "num_attention_heads": 2},
        projection_dim=16,
    )
    torch.manual_seed(0)
    full = CLIPModel(cfg).eval()
    full.save_pretrained(tmp_path)
    build_clip_tokenizer_files(tmp_path)
    text = create_text_encoder("clip-vit-b32", path=str(tmp_path))
    vision = FROZEN_ENCODERS.create("clip-vit-b32", path=tmp_path)
    assert text.dim == vision.dim == 16
    tok = text.tokenize(["a photo of a cat"])
    with torch.no_grad():
        want_t = full.get_text_features(**tok)
        want_t = getattr(want_t, "pooler_output", want_t)
    got_t = text.encode(["a photo of a cat"])
    assert np.allclose(got_t, (want_t / want_t.norm(dim=-1, keepdim=True)).numpy(), atol=1e-5)
    x = vision.preprocess(np.random.default_rng(0).integers(0, 255, (1, 64, 64, 3), dtype=np.uint8))
    with torch.no_grad():
        want_v = full.get_image_features(pixel_values=torch.from_numpy(x))
        want_v = getattr(want_v, "pooler_output", want_v)
    assert np.allclose(vision.encode(x), want_v.numpy(), atol=1e-5)


def test_weights_missing_the_projection_are_refused(tmp_path) -> None:
    """A text model without ``text_projection`` must not be loaded with a silently re-initialised
    projection."""
    from transformers import CLIPTextConfig, CLIPTextModel

    cfg = CLIPTextConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=1, num_attention_heads=2)
    CLIPTextModel(cfg).save_pretrained(tmp_path)
    build_clip_tokenizer_files(tmp_path)
    with pytest.raises(ValueError, match=r"missing or mismatched.*text_projection"):
        create_text_encoder("clip-vit-b32", path=str(tmp_path))


def test_the_bpe_vocabulary_ships_with_mosaic_with_its_licence() -> None:
    import hashlib

    from mosaic.text.clip import bundled_bpe_path

    p = bundled_bpe_path()
    assert "mosaic" in p.parts and p.is_file()
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    assert digest == "924691ac288e54409236115652ad4aa250f48203de50a9e4722a6ecd48d6804a"
    licence = (p.parent / "LICENSE-CLIP-BPE.txt").read_text()
    assert "Copyright (c) 2021 OpenAI" in licence and "Gabriel Ilharco" in licence and digest in licence
