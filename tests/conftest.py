"""Shared fixtures: the real CY101 data beside the checkout, an isolated cache per test session, the
fake frozen encoders (registered for the tests that ask for them), and tiny synthetic raw
datasets."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fakes import FAKE_ENCODERS, TINY, TINY_BEHAVIORS, TINY_OBJECTS

from mosaic.data.synthetic.synthesize import synthesize
from mosaic.registry import FROZEN_ENCODERS

REPO = Path(__file__).resolve().parents[1]
REAL_DATA = Path(os.environ.get("MOSAIC_TEST_DATA", REPO.parent / "shared" / "data" / "cy101"))


def pytest_collection_modifyitems(items) -> None:
    """Every test that uses the real CY101 files (the ``real_data`` fixture) carries the
    ``real_data`` marker, so ``pytest -m "not real_data"`` runs the rest without them."""
    for item in items:
        if "real_data" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.real_data)


@pytest.fixture(scope="session")
def real_data() -> Path:
    if not (REAL_DATA / "features").is_dir():
        raise FileNotFoundError(f"the real CY101 data is expected at {REAL_DATA} (or set MOSAIC_TEST_DATA)")
    return REAL_DATA


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory) -> None:
    # MOSAIC_TEST_CACHE (set by .ci/run) shares one cache across the run; never the user's real
    # cache.
    os.environ["MOSAIC_CACHE"] = os.environ.get("MOSAIC_TEST_CACHE") or str(tmp_path_factory.mktemp("mosaic-cache"))


@pytest.fixture()
def register():
    """``register(registry, name, obj)``: an entry for one test, removed after (the registries stay
    as found)."""
    added = []

    def _register(registry, name, obj):
        registry.register(name, obj)
        added.append((registry, name))
        return obj

    yield _register
    for registry, name in added:
        registry.unregister(name)


@pytest.fixture()
def fake_encoders(register):
    """The fake frozen encoders in the registry for one test, removed after."""
    for name, cls in FAKE_ENCODERS.items():
        register(FROZEN_ENCODERS, name, cls)
    return FAKE_ENCODERS


@pytest.fixture(scope="session")
def tiny_binary(tmp_path_factory) -> Path:
    """A synthetic binary-layout set: one category (5 objects), look / lift_slow / shake, 32x24
    frames."""
    root = tmp_path_factory.mktemp("tiny-binary")
    synthesize(root, "binary", TINY_OBJECTS, TINY_BEHAVIORS, TINY, progress=False)
    return root


@pytest.fixture(scope="session")
def tiny_raw(tmp_path_factory) -> Path:
    """The same objects in the raw CY101 layout (JPEG, WAV, ttrq0.txt), look and lift_slow."""
    root = tmp_path_factory.mktemp("tiny-raw")
    synthesize(root, "raw", TINY_OBJECTS[:3], ["look", "lift_slow"], TINY, progress=False)
    return root


@pytest.fixture()
def copy_of(tmp_path):
    """``copy_of(root)``: a private copy of a session dataset a test may damage."""
    import shutil

    def _copy(root: Path) -> Path:
        dst = tmp_path / root.name
        shutil.copytree(root, dst)
        return dst
    return _copy
