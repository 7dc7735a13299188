"""Tiny transformers models of the true architectures for the ``hf:`` encoder tests, built once per
session."""

from __future__ import annotations

import pytest
from hf_models import COMMIT, hub_cache, tiny_ast, tiny_bert, tiny_clap, tiny_clip, tiny_wav2vec2


@pytest.fixture(scope="session")
def hf_dirs(tmp_path_factory) -> dict:
    """Tiny CLIP, CLAP, AST, wav2vec2 and BERT folders; CLAP and CLIP also in a Hub cache
    layout."""
    root = tmp_path_factory.mktemp("hf-models")
    builders = {"clip": tiny_clip, "clap": tiny_clap, "ast": tiny_ast, "wav2vec2": tiny_wav2vec2, "bert": tiny_bert}
    dirs = {name: build(root / name) for name, build in builders.items()}
    dirs["hub"] = root / "hf-home" / "hub"
    hub_cache(dirs["hub"], "org/tiny-clap", dirs["clap"], COMMIT)
    hub_cache(dirs["hub"], "org/tiny-clip", dirs["clip"], COMMIT)
    return dirs
