"""Tiny randomly initialised transformers models of the true architectures (CLIP, CLAP, AST,
wav2vec2, BERT), saved with their processors as a Hub folder would hold them, and a folder laid out
as the Hub cache lays it out (``models--org--name/snapshots/<commit>/``, ``refs/main``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import torch

TOWER = {"hidden_size": 32, "intermediate_size": 37, "num_hidden_layers": 2, "num_attention_heads": 2}
VOCAB = 300
COMMIT = "0123456789abcdef0123456789abcdef01234567"
CORPUS = ["a heavy red ball", "a light soft object that is blue", "bring me the round plastic bottle",
          "the metal can is hard and cold", "an empty cup made of paper", "pick up the green toy"] * 4


def _seeded(build, seed: int = 0):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build()


def save_tokenizer(dest: Path, roberta: bool = False) -> None:
    """A byte-level BPE tokenizer (``tokenizers``) trained on a few sentences, saved for
    ``AutoTokenizer``."""
    from tokenizers import Tokenizer, models, pre_tokenizers, processors, trainers
    from transformers import PreTrainedTokenizerFast

    bos, eos, pad, unk = ("<s>", "</s>", "<pad>", "<unk>")
    tok = Tokenizer(models.BPE(unk_token=unk))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.train_from_iterator(CORPUS, trainers.BpeTrainer(vocab_size=VOCAB, special_tokens=[bos, pad, eos, unk],
                                                        initial_alphabet=pre_tokenizers.ByteLevel.alphabet()))
    tok.post_processor = processors.TemplateProcessing(single=f"{bos} $A {eos}",
                                                       special_tokens=[(bos, tok.token_to_id(bos)),
                                                                       (eos, tok.token_to_id(eos))])
    fast = PreTrainedTokenizerFast(tokenizer_object=tok, bos_token=bos, eos_token=eos, pad_token=pad,
                                   unk_token=unk, model_max_length=77 if not roberta else 512)
    fast.save_pretrained(str(dest))


def tiny_clip(dest: Path, seed: int = 0) -> Path:
    """A full ``CLIPModel`` (both towers) with its ``CLIPImageProcessor`` (32 px) and a tokenizer."""
    from transformers import CLIPConfig, CLIPImageProcessor, CLIPModel

    config = CLIPConfig(text_config={**TOWER, "vocab_size": VOCAB, "max_position_embeddings": 77,
                                     "bos_token_id": 0, "eos_token_id": 2, "pad_token_id": 1},
                        vision_config={**TOWER, "image_size": 32, "patch_size": 8}, projection_dim=16)
    _seeded(lambda: CLIPModel(config), seed).save_pretrained(str(dest))
    CLIPImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}).save_pretrained(str(dest))
    save_tokenizer(dest)
    return dest


def tiny_clap(dest: Path, seed: int = 0) -> Path:
    """A full ``ClapModel`` (HTS-AT audio tower, RoBERTa text tower) with its feature extractor (1 s
    clips at 48 kHz, ``rand_trunc`` as the unfused checkpoints') and a tokenizer."""
    from transformers import ClapConfig, ClapFeatureExtractor, ClapModel

    audio = {"window_size": 4, "num_mel_bins": 64, "spec_size": 128, "depths": [1, 1], "num_heads": [1, 1],
             "patch_embeds_hidden_size": 8, "hidden_size": 16, "num_hidden_layers": 2, "enable_fusion": False}
    config = ClapConfig(text_config={**TOWER, "vocab_size": VOCAB, "pad_token_id": 1, "bos_token_id": 0,
                                     "eos_token_id": 2}, audio_config=audio, projection_dim=16)
    _seeded(lambda: ClapModel(config), seed).save_pretrained(str(dest))
    ClapFeatureExtractor(max_length_s=1, truncation="rand_trunc").save_pretrained(str(dest))
    save_tokenizer(dest, roberta=True)
    return dest


def tiny_ast(dest: Path, seed: int = 0) -> Path:
    """An ``ASTModel`` (128 mel bins, 64 frames) with its ``ASTFeatureExtractor`` (16 kHz)."""
    from transformers import ASTConfig, ASTFeatureExtractor, ASTModel

    config = ASTConfig(**TOWER, num_mel_bins=128, max_length=64, patch_size=16, frequency_stride=16, time_stride=16)
    _seeded(lambda: ASTModel(config), seed).save_pretrained(str(dest))
    ASTFeatureExtractor(max_length=64).save_pretrained(str(dest))
    return dest


def tiny_wav2vec2(dest: Path, seed: int = 0) -> Path:
    """A ``Wav2Vec2Model`` (two convolution layers) with its feature extractor (16 kHz)."""
    from transformers import Wav2Vec2Config, Wav2Vec2FeatureExtractor, Wav2Vec2Model

    config = Wav2Vec2Config(**TOWER, conv_dim=(8, 8), conv_stride=(5, 4), conv_kernel=(10, 4),
                            num_feat_extract_layers=2, num_conv_pos_embeddings=16, num_conv_pos_embedding_groups=2)
    _seeded(lambda: Wav2Vec2Model(config), seed).save_pretrained(str(dest))
    Wav2Vec2FeatureExtractor().save_pretrained(str(dest))
    return dest


def tiny_vit(dest: Path, seed: int = 0) -> Path:
    """A ``ViTModel`` (any AutoModel image backbone with a pooled output) with its image processor."""
    from transformers import ViTConfig, ViTImageProcessor, ViTModel

    config = ViTConfig(**TOWER, image_size=32, patch_size=8)
    _seeded(lambda: ViTModel(config), seed).save_pretrained(str(dest))
    ViTImageProcessor(size={"height": 32, "width": 32}).save_pretrained(str(dest))
    return dest


def tiny_bert(dest: Path, seed: int = 0) -> Path:
    """A ``BertModel`` with a tokenizer: a sentence-style text encoder (mean pooling)."""
    from transformers import BertConfig, BertModel

    config = BertConfig(**TOWER, vocab_size=VOCAB, max_position_embeddings=64, pad_token_id=1)
    _seeded(lambda: BertModel(config), seed).save_pretrained(str(dest))
    save_tokenizer(dest)
    return dest


def hub_cache(cache: Path, repo: str, folder: Path, commit: str = COMMIT) -> Path:
    """Lay ``folder`` out in ``cache`` as the Hub cache holds ``repo`` at ``commit`` (blobs linked
    from the snapshot, ``refs/main``); the snapshot folder."""
    root = cache / f"models--{repo.replace('/', '--')}"
    snap = root / "snapshots" / commit
    (root / "blobs").mkdir(parents=True, exist_ok=True)
    snap.mkdir(parents=True, exist_ok=True)
    for f in folder.iterdir():
        blob = root / "blobs" / f"{commit[:8]}-{f.name}"
        shutil.copyfile(f, blob)
        (snap / f.name).symlink_to(Path("..", "..", "blobs", blob.name))
    (root / "refs").mkdir(exist_ok=True)
    (root / "refs" / "main").write_text(commit)
    return snap
