"""The one registration mechanism: names, lazy entries, clear errors, and every built-in entry
loads."""

from __future__ import annotations

import pytest

from mosaic import registry as _registry
from mosaic.registry import (
    COMMANDS,
    DESCRIPTION_RECIPES,
    FROZEN_ENCODERS,
    FUSIONS,
    LAYOUTS,
    LOSSES,
    MODALITY_ENCODERS,
    TEXT_ENCODERS,
    TRACKERS,
    Registry,
    RegistryError,
)

#: every registry the module defines: a registry added later is checked too
ALL = [v for v in vars(_registry).values() if isinstance(v, Registry)]


def test_register_get_create_names_and_unregister() -> None:
    r = Registry("widget")
    r.register("b", lambda x: x * 2)

    @r.register("a")
    def _a(x):
        return x + 1

    assert r.names() == ["a", "b"] and "a" in r and "c" not in r
    assert r.create("a", 1) == 2 and r.create("b", 3) == 6 and r.get("a") is _a
    with pytest.raises(RegistryError, match="already registered"):
        r.register("a", len)
    r.register("a", len, replace=True)
    assert r.get("a") is len
    r.unregister("a")
    assert r.names() == ["b"]


def test_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(RegistryError, match=r"unknown fusion 'nope'; known: attention, concat"):
        FUSIONS.get("nope")
    assert issubclass(RegistryError, ValueError)  # the CLI reports it as a one-line error


def test_lazy_entry_imports_on_first_use_and_a_broken_module_is_never_swallowed() -> None:
    r = Registry("thing")
    r.register("json-dumps", lazy="json:dumps")
    r.register("broken", lazy="mosaic_no_such_module_xyz:thing")
    r.register("missing-attr", lazy="json:no_such_function")
    assert r.names() == ["broken", "json-dumps", "missing-attr"]
    assert r.create("json-dumps", [1]) == "[1]"
    with pytest.raises(RegistryError, match="cannot be loaded from mosaic_no_such_module_xyz:thing") as e:
        r.get("broken")
    assert isinstance(e.value.__cause__, ModuleNotFoundError)
    with pytest.raises(RegistryError, match="no_such_function"):
        r.get("missing-attr")
    with pytest.raises(RegistryError, match="module:attribute"):
        r.register("bad", lazy="json.dumps")


@pytest.mark.parametrize("registry", ALL, ids=lambda r: r.kind)
def test_every_builtin_entry_loads(registry: Registry) -> None:
    for name in registry.names():
        assert callable(registry.get(name)) or hasattr(registry.get(name), "load"), (registry.kind, name)


def test_the_builtin_names() -> None:
    assert MODALITY_ENCODERS.names() == ["linear", "mlp", "resnet18"]
    assert FROZEN_ENCODERS.names() == ["aisfx", "clip-vit-b32", "efficientnet-lite0", "wav2clip"]
    assert TEXT_ENCODERS.names() == ["clip-vit-b32", "minilm", "sentence-transformers"]
    assert DESCRIPTION_RECIPES.names() == ["factored", "factored-cat2", "factored-cat3", "factored-full", "paper"]
    assert LOSSES.names() == ["infonce", "multi-positive"]
    assert LAYOUTS.names() == ["binary", "features", "hdf5", "lerobot", "native", "raw", "rosbag"]
    assert set(COMMANDS.names()) == {"baseline", "commands", "data", "demo", "describe", "evaluate", "export", "fetch",
                                     "plot", "push", "report", "reproduce", "train"}
    assert TRACKERS.names() == ["mlflow", "tensorboard", "wandb"]


def test_cli_choices_come_from_the_registries(capsys) -> None:
    from mosaic.cli import build_parser

    FUSIONS.register("test-choice-fusion", object)
    try:
        build_parser().parse_args(["train", "--out", "x", "--fusion", "test-choice-fusion"])
    finally:
        FUSIONS.unregister("test-choice-fusion")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--out", "x", "--fusion", "test-choice-fusion"])
    assert "invalid choice" in capsys.readouterr().err


def test_snapshot_carries_plugins_to_a_fresh_registry(register) -> None:
    # what a spawned local worker restores: this process's plugins as objects, builtins as their
    # lazy paths
    import pickle

    from mosaic.models.fusion import ConcatFusion
    from mosaic.registry import FUSIONS, LAYOUTS, restore, snapshot

    register(FUSIONS, "test-snapshot-fusion", ConcatFusion)
    LAYOUTS.get("binary")  # a loaded builtin (a closure: it travels as "module:attr")
    snap = pickle.loads(pickle.dumps(snapshot()))
    assert snap["FUSIONS"]["entries"]["test-snapshot-fusion"] is ConcatFusion
    assert "binary" in snap["LAYOUTS"]["lazy"] and "binary" not in snap["LAYOUTS"]["entries"]
    FUSIONS.unregister("test-snapshot-fusion")
    restore(snap)
    assert FUSIONS.get("test-snapshot-fusion") is ConcatFusion
