"""``hf:`` encoders (image, audio, text) on tiny randomly initialised models of the true
architectures: the same values as transformers' own forward passes, the folder's own preprocessing,
identity (portable id, revision, weights hash), and nothing downloaded unless allowed."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch
from hf_models import COMMIT

from mosaic.cli.options import choices_of
from mosaic.config import DatasetConfig
from mosaic.encoders import hub as hub_module
from mosaic.encoders import weights
from mosaic.encoders.frozen.base import load_frozen_encoder
from mosaic.registry import FROZEN_ENCODERS, TEXT_ENCODERS, Registry, RegistryError
from mosaic.text.encoders import create_text_encoder


def sha16(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def test_a_family_resolves_every_member_and_the_cli_choices_accept_them() -> None:
    r = Registry("thing")
    r.register("plain", dict)
    r.register_family("fam", lambda rest, scale=1: (rest, scale))
    assert r.create("fam:org/name", scale=3) == ("org/name", 3) and "fam:x" in r and "plain" in r
    assert "other:x" not in r and "fam:" not in r and r.names() == ["plain"] and r.families() == ["fam"]
    with pytest.raises(RegistryError, match=r"known: plain, fam:\.\.\."):
        r.get("nope")
    with pytest.raises(RegistryError, match="already registered"):
        r.register_family("fam", dict)
    assert "hf:org/model" in FROZEN_ENCODERS and "hf:org/model" in TEXT_ENCODERS
    choices = choices_of(DatasetConfig.__dataclass_fields__["vision_encoder"].metadata)
    assert "hf:/any/folder" in choices and "hf:ID" in list(choices) and "nope" not in choices


def test_clip_image_tower_gives_transformers_values_with_its_own_processor(hf_dirs) -> None:
    from transformers import CLIPImageProcessor, CLIPModel

    enc = load_frozen_encoder(f"hf:{hf_dirs['clip']}", "vision")
    frames = np.random.default_rng(0).integers(0, 256, (3, 24, 40, 3), dtype=np.uint8)
    x = enc.preprocess(frames)
    expected_x = CLIPImageProcessor.from_pretrained(str(hf_dirs["clip"]))(images=list(frames),
                                                                          return_tensors="np")["pixel_values"]
    np.testing.assert_array_equal(x, expected_x)
    model = CLIPModel.from_pretrained(str(hf_dirs["clip"])).eval()
    with torch.inference_mode():
        out = model.get_image_features(pixel_values=torch.from_numpy(x))
    expected = getattr(out, "pooler_output", out)
    np.testing.assert_allclose(enc.encode(x), expected.numpy(), atol=1e-5)
    assert (enc.id, enc.modality, enc.dim, enc.revision) == ("hf:clip", "vision", 16, None)
    assert enc.weights_hash == sha16(hf_dirs["clip"] / "model.safetensors")
    with pytest.raises(ValueError, match="encodes vision, not audio"):
        load_frozen_encoder(f"hf:{hf_dirs['clip']}", "audio")


def test_any_image_backbone_gives_its_pooled_output(tmp_path) -> None:
    from hf_models import tiny_vit
    from transformers import ViTImageProcessor, ViTModel

    folder = tiny_vit(tmp_path / "vit")
    enc = load_frozen_encoder(f"hf:{folder}", "vision")
    frames = np.random.default_rng(2).integers(0, 256, (2, 20, 30, 3), dtype=np.uint8)
    x = enc.preprocess(frames)
    want_x = ViTImageProcessor.from_pretrained(str(folder))(images=list(frames), return_tensors="np")["pixel_values"]
    np.testing.assert_array_equal(x, want_x)
    with torch.inference_mode():
        want = ViTModel.from_pretrained(str(folder)).eval()(pixel_values=torch.from_numpy(x)).pooler_output
    np.testing.assert_allclose(enc.encode(x), want.numpy(), atol=1e-5)
    assert (enc.id, enc.dim) == ("hf:vit", 32)


def test_audio_models_run_at_their_extractors_rate_with_transformers_values(hf_dirs) -> None:
    from transformers import ASTModel, ClapModel, Wav2Vec2Model

    wave = np.random.default_rng(1).normal(0, 0.1, (2, 4000))  # 0.5 s at 8 kHz
    clap = load_frozen_encoder("hf:org/tiny-clap", "audio", hub={"cache_dir": str(hf_dirs["hub"])})
    assert (clap.id, clap.revision, clap.sample_rate) == ("hf:org/tiny-clap", COMMIT, 48000)
    assert clap.weights_hash == sha16(hf_dirs["clap"] / "model.safetensors")
    ast = load_frozen_encoder(f"hf:{hf_dirs['ast']}", "audio")
    w2v = load_frozen_encoder(f"hf:{hf_dirs['wav2vec2']}", "audio")
    assert ast.sample_rate == w2v.sample_rate == 16000
    x = {e: e.preprocess(wave, sample_rate=8000) for e in (clap, ast, w2v)}
    assert x[w2v].shape == (2, 8000) and x[ast].shape == (2, 64, 128) and x[clap].shape[:2] == (2, 1)
    with torch.inference_mode():
        expected = {
            clap: ClapModel.from_pretrained(str(hf_dirs["clap"])).eval().get_audio_features(
                input_features=torch.from_numpy(x[clap])),
            ast: ASTModel.from_pretrained(str(hf_dirs["ast"])).eval()(
                input_values=torch.from_numpy(x[ast])).pooler_output,
            w2v: Wav2Vec2Model.from_pretrained(str(hf_dirs["wav2vec2"])).eval()(
                input_values=torch.from_numpy(x[w2v])).last_hidden_state.mean(1)}
    for e, want in expected.items():
        got, want = e.encode(x[e]), getattr(want, "pooler_output", want).numpy()
        if e is clap:  # get_audio_features normalises the projected embedding
            got = got / np.linalg.norm(got, axis=1, keepdims=True)
        np.testing.assert_allclose(got, want, atol=1e-5, err_msg=e.id)
    again = clap.preprocess(wave, sample_rate=8000)  # no random crop or fusion flag: a function of the clip
    np.testing.assert_array_equal(again, x[clap])


def test_text_towers_and_mean_pooling_match_transformers_and_sentence_transformers(hf_dirs) -> None:
    from sentence_transformers import SentenceTransformer
    from sentence_transformers.sentence_transformer.modules import Normalize, Pooling, Transformer
    from transformers import AutoTokenizer, CLIPModel

    texts = ["a heavy red ball", "bring me something soft and blue", "cup"]
    clip = create_text_encoder(f"hf:{hf_dirs['clip']}")
    tok = AutoTokenizer.from_pretrained(str(hf_dirs["clip"]))(texts, padding=True, return_tensors="pt")
    with torch.inference_mode():
        out = CLIPModel.from_pretrained(str(hf_dirs["clip"])).eval().get_text_features(**tok)
    want = getattr(out, "pooler_output", out).numpy()
    np.testing.assert_allclose(clip.encode(texts), want / np.linalg.norm(want, axis=1, keepdims=True), atol=1e-6)
    bert = create_text_encoder(f"hf:{hf_dirs['bert']}")
    st = SentenceTransformer(modules=[Transformer(str(hf_dirs["bert"])), Pooling(32, "mean"), Normalize()],
                             device="cpu")
    np.testing.assert_allclose(bert.encode(texts), st.encode(texts, convert_to_numpy=True), atol=1e-6)
    clap = create_text_encoder("hf:org/tiny-clap", hub={"cache_dir": str(hf_dirs["hub"])})
    assert clap.encode(texts).shape == (3, 16) and clap.revision == COMMIT and bert.dim == 32


def test_nothing_is_downloaded_unless_allowed(hf_dirs, monkeypatch) -> None:
    with pytest.raises(FileNotFoundError, match="not in the Hugging Face cache.*--allow-download"):
        load_frozen_encoder("hf:org/absent", "audio", hub={"cache_dir": str(hf_dirs["hub"])})
    calls = []

    def snapshot_download(repo, revision=None, cache_dir=None, local_files_only=False):
        calls.append(local_files_only)
        if local_files_only:
            raise FileNotFoundError("not cached")
        return str(hf_dirs["ast"])  # what a download would have fetched

    monkeypatch.setattr(hub_module, "require", lambda module, attr=None: snapshot_download)
    got = hub_module.resolve_model("org/absent", cache_dir=hf_dirs["hub"], allow_download=True)
    assert calls == [True, False] and got.portable_id == "hf:org/absent" and got.directory == hf_dirs["ast"]


def test_the_weights_hash_is_computed_once_per_file_content(tmp_path, monkeypatch) -> None:
    f = tmp_path / "model.safetensors"
    f.write_bytes(b"weights v1")
    store = tmp_path / "hashes.json"
    first = weights.weights_hash([f], store)
    assert first == hashlib.sha256(b"weights v1").hexdigest()[:16] and store.is_file()
    weights._HASHED.clear()  # a new process: the store remembers it
    monkeypatch.setattr(weights, "sha256_of_files", lambda paths: pytest.fail("hashed again"))
    assert weights.weights_hash([f], store) == first
    monkeypatch.undo()
    f.write_bytes(b"weights v2, longer")  # another content: another size and time, hashed anew
    assert weights.weights_hash([f], store) == hashlib.sha256(b"weights v2, longer").hexdigest()[:16]
