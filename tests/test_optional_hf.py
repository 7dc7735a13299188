"""transformers, sentence-transformers and huggingface_hub are the ``[hf]`` extra: the default
train and fetch path (MiniLM read by ``mosaic.text.bert``, the default frozen encoders) imports none
of them and changes no environment variable; an encoder that needs them says which extra to
install."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mosaic.encoders import hub

TESTS = Path(__file__).resolve().parent
HF = ("transformers", "sentence_transformers", "huggingface_hub")

SCRIPT = """
import json, os, sys
sys.path.insert(0, {tests!r})
import torch
torch.optim.SGD([torch.zeros(1, requires_grad=True)])  # torch's own: its first optimizer imports torch._dynamo,
before = dict(os.environ)                              # which sets TORCHINDUCTOR_CACHE_DIR; mosaic sets nothing
from fakes import FAKE_ENCODERS, FAKES, TINY
from mosaic.config import DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.synthesize import choose_objects, synthesize
from mosaic.pipeline import train_run
from mosaic.registry import FROZEN_ENCODERS
from mosaic.tasks.fetch import evaluate_fetch
for name, cls in FAKE_ENCODERS.items():
    FROZEN_ENCODERS.register(name, cls)
tmp = {tmp!r}
synthesize(tmp + "/data", "binary", choose_objects(10), ["look"], TINY, progress=False)
cfg = RunConfig(out=tmp + "/run", dataset=DatasetConfig(layout="binary", root=tmp + "/data", cache_dir=tmp + "/f",
                **FAKES), fusions=["attention"], folds=[0], behaviors=["look"], text_cache=tmp + "/text",
                train=TrainConfig(epochs=1, n_descriptions=2, model=ModelConfig(dim=16)), commands_per_fold=2,
                command_seeds=1)
train_run(cfg, progress=False)
rows = evaluate_fetch(cfg.out)
FROZEN_ENCODERS.create("efficientnet-lite0"), FROZEN_ENCODERS.create("aisfx")  # the default raw encoders
print(json.dumps({{"rows": len(rows), "env_changed": sorted(set(os.environ.items()) ^ set(before.items())),
                  "hf": sorted({{m.split(".")[0] for m in sys.modules}} & set({hf!r}))}}))
"""


def test_the_default_train_and_fetch_path_imports_no_hf_library_and_sets_no_variable(tmp_path) -> None:
    code = SCRIPT.format(tests=str(TESTS), tmp=str(tmp_path), hf=HF)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["rows"] > 0 and out["hf"] == [] and out["env_changed"] == []


def test_an_encoder_that_needs_the_extra_names_it(monkeypatch) -> None:
    import importlib

    real = importlib.import_module

    def missing(name, *a, **k):
        if name.split(".")[0] in HF:
            raise ModuleNotFoundError(f"No module named {name!r}")
        return real(name, *a, **k)

    monkeypatch.setattr(importlib, "import_module", missing)
    with pytest.raises(ImportError, match=r"transformers is not installed.*pip install 'mosaic-multisensory\[hf\]'"):
        hub.require("transformers", "AutoModel")
