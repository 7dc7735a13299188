"""CLIP ViT-B/32 text tower (512-d, L2-normalised), the paper's text encoder, from local files only.

Weights are found as for the image tower (``mosaic.encoders.frozen.clip.resolve_clip_dir``:
``path=``, ``$MOSAIC_CLIP_PATH``, or the Hugging Face cache entry of
``openai/clip-vit-base-patch32``). The tokenizer is read from the same directory; when it has no
tokenizer files, ``build_clip_tokenizer_files`` makes them from the BPE vocabulary shipped inside
mosaic (``text/resources/bpe_simple_vocab_16e6.txt.gz``, OpenAI CLIP's file as redistributed by
open_clip_torch; MIT, notices in ``LICENSE-CLIP-BPE.txt`` beside it). """

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from mosaic.devices import to_host
from mosaic.encoders.frozen.clip import MODEL_ID, load_pretrained, resolve_clip_dir, weight_files
from mosaic.encoders.hub import snapshot_of
from mosaic.encoders.weights import weights_hash
from mosaic.paths import user_cache_dir
from mosaic.text.encoders import normalise

if TYPE_CHECKING:
    from transformers import CLIPTokenizer

BOS, EOS = "<|startoftext|>", "<|endoftext|>"
CONTEXT_LENGTH = 77
TOKENIZER_FILES = ("tokenizer.json", "vocab.json")


def bytes_to_unicode() -> dict[int, str]:
    """CLIP/GPT-2's reversible map from the 256 byte values to printable unicode characters."""
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, (chr(c) for c in cs), strict=True))


def bundled_bpe_path() -> Path:
    """CLIP's BPE vocabulary shipped with mosaic (1.3 MB; the only file mosaic needed from
    open_clip_torch)."""
    return Path(__file__).parent / "resources" / "bpe_simple_vocab_16e6.txt.gz"


def build_clip_tokenizer_files(dest: str | Path, bpe_path: str | Path | None = None) -> Path:
    """Write CLIP's ``vocab.json``/``merges.txt`` (+ tokenizer config) into ``dest``, as CLIP's
    SimpleTokenizer.

    Vocabulary: the 256 byte characters, the same with ``</w>``, the first 48,894 merges, then
    ``<|startoftext|>`` (49406) and ``<|endoftext|>`` (49407): 49,408 tokens.
    """
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    lines = gzip.open(bpe_path or bundled_bpe_path()).read().decode("utf-8").split("\n")
    merges = [tuple(m.split()) for m in lines[1:49152 - 256 - 2 + 1]]
    vocab = list(bytes_to_unicode().values())
    vocab += [v + "</w>" for v in vocab]
    vocab += ["".join(m) for m in merges]
    vocab += [BOS, EOS]
    (dest / "vocab.json").write_text(json.dumps({t: i for i, t in enumerate(vocab)}, ensure_ascii=False),
                                     encoding="utf-8")
    (dest / "merges.txt").write_text("#version: 0.2\n" + "\n".join(" ".join(m) for m in merges) + "\n",
                                     encoding="utf-8")
    special = {"bos_token": BOS, "eos_token": EOS, "unk_token": EOS, "pad_token": EOS}
    config = {"tokenizer_class": "CLIPTokenizer", "model_max_length": CONTEXT_LENGTH, **special}
    (dest / "tokenizer_config.json").write_text(json.dumps(config, indent=1), encoding="utf-8")
    (dest / "special_tokens_map.json").write_text(json.dumps(special, indent=1), encoding="utf-8")
    return dest


def load_clip_tokenizer(directory: str | Path) -> CLIPTokenizer:
    """CLIP's tokenizer from ``directory``, or built from the shipped BPE file when it has no
    tokenizer files."""
    from mosaic.encoders.hub import require

    CLIPTokenizer = require("transformers", "CLIPTokenizer")  # noqa: N806
    directory = Path(directory)
    if not any((directory / f).is_file() for f in TOKENIZER_FILES):
        directory = user_cache_dir() / "clip-tokenizer"
        if not (directory / "vocab.json").is_file():
            build_clip_tokenizer_files(directory)
    return CLIPTokenizer.from_pretrained(str(directory), local_files_only=True)


class ClipTextEncoder:
    """Frozen CLIP text tower: texts -> L2-normalised projected embeddings ``(N, 512)``."""

    def __init__(self, path: str | Path | None = None, model_id: str = MODEL_ID, cache_dir: str | Path | None = None,
                 batch_size: int = 256, device: str = "cpu") -> None:
        from mosaic.encoders.hub import require

        CLIPTextModelWithProjection = require("transformers", "CLIPTextModelWithProjection")  # noqa: N806
        from mosaic.devices import resolve_device

        directory = resolve_clip_dir(path, model_id, cache_dir)
        self.weights_hash = weights_hash(weight_files(directory))
        self.revision = snapshot_of(directory)[1]  # the commit, when read from the Hub cache
        self.model = load_pretrained(CLIPTextModelWithProjection, directory).eval().requires_grad_(False)
        self.tokenizer = load_clip_tokenizer(directory)
        self.dim = int(self.model.config.projection_dim)
        self.max_length = min(CONTEXT_LENGTH, int(self.model.config.max_position_embeddings))
        self.id = f"clip-vit-b32:{self.weights_hash[:12]}"
        self.batch_size = batch_size
        self.device = resolve_device(device)
        self.model.to(self.device)

    def tokenize(self, texts: list[str]) -> dict[str, torch.Tensor]:
        """``input_ids``/``attention_mask`` padded to the longest text, truncated to 77 tokens."""
        return self.tokenizer(list(texts), padding=True, truncation=True, max_length=self.max_length,
                              return_tensors="pt")

    def encode(self, texts: list[str]) -> np.ndarray:
        if not texts:
            return np.zeros((0, self.dim), np.float32)
        out = []
        with torch.inference_mode():
            for i in range(0, len(texts), self.batch_size):
                tok = self.tokenize(texts[i:i + self.batch_size])
                ids, mask = tok["input_ids"].to(self.device), tok["attention_mask"].to(self.device)
                out.append(to_host(self.model(input_ids=ids, attention_mask=mask).text_embeds.float()))
        return normalise(np.concatenate(out))
