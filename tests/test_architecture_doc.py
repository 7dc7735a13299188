"""Every example in docs/architecture.md runs, and leaves the registries as it found them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from mosaic import registry

DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
BLOCKS = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
REGISTRIES = [v for v in vars(registry).values() if isinstance(v, registry.Registry)]


def test_the_doc_has_an_example_per_extension_point() -> None:
    assert len(BLOCKS) == 7
    for name in ("FUSIONS", "FROZEN_ENCODERS", "LOSSES", "LAYOUTS", "TEXT_ENCODERS", "INPUT_TRANSFORMS"):
        assert any(f"{name}.register" in b for b in BLOCKS), name


@pytest.mark.parametrize("code", BLOCKS, ids=[f"example{i}" for i in range(len(BLOCKS))])
def test_example_runs(code: str) -> None:
    before = {id(r): set(r.names()) for r in REGISTRIES}
    try:
        exec(compile(code, str(DOC), "exec"), {"__name__": "architecture_example"})
    finally:
        for r in REGISTRIES:
            for name in set(r.names()) - before[id(r)]:
                r.unregister(name)
