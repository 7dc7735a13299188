"""One registration mechanism for everything pluggable: encoders, fusions, losses, layouts, CLI
commands, ...

A :class:`Registry` maps names to objects (a class, a factory function, a loss function). Built-in
entries are declared *lazily* below by module path (``"mosaic.models.fusion:AttentionFusion"``):
naming them costs no import, and an entry's module is imported the first time the entry is used. A
module that fails to import raises :class:`RegistryError` naming the entry, with the import error as
its cause; it is never swallowed.

This module imports nothing of mosaic, so every other module may import it without a cycle::

    from mosaic.registry import FUSIONS
    FUSIONS.register("gated", GatedFusion)        # from your own code; then ModelConfig(fusion="gated")
    FUSIONS.create("gated", n_tokens, dim)        # what the model does
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


class RegistryError(ValueError):
    """An unknown name, a duplicate registration, or an entry whose module cannot be imported."""


class Registry:
    """Named entries of one kind; ``get`` returns the entry, ``create`` calls it."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, Any] = {}
        self._lazy: dict[str, str] = {}
        self._loaded_from: dict[str, str] = {}  # lazy entries already loaded: their "module:attr"

    def register(self, name: str, obj: Any = None, *, lazy: str | None = None, replace: bool = False) -> Any:
        """Register ``obj`` (or ``lazy="pkg.module:attr"``) as ``name``; without either, a
        decorator."""
        if obj is None and lazy is None:
            return lambda o: self.register(name, o, replace=replace)
        if not replace and name in self:
            raise RegistryError(f"{self.kind} {name!r} is already registered (pass replace=True to override)")
        self._entries.pop(name, None)
        self._lazy.pop(name, None)
        self._loaded_from.pop(name, None)
        if lazy is not None:
            if ":" not in lazy:
                raise RegistryError(f"lazy {self.kind} {name!r}: expected 'module:attribute', got {lazy!r}")
            self._lazy[name] = lazy
        else:
            self._entries[name] = obj
        return obj

    def unregister(self, name: str) -> None:
        self._entries.pop(name, None)
        self._lazy.pop(name, None)
        self._loaded_from.pop(name, None)

    def __contains__(self, name: object) -> bool:
        return name in self._entries or name in self._lazy

    def names(self) -> list[str]:
        return sorted({*self._entries, *self._lazy})

    def get(self, name: str) -> Any:
        if name in self._entries:
            return self._entries[name]
        if name not in self._lazy:
            known = ", ".join(self.names()) or "none"
            raise RegistryError(f"unknown {self.kind} {name!r}; known: {known}")
        module, attr = self._lazy[name].split(":")
        try:
            obj = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:
            raise RegistryError(f"{self.kind} {name!r} cannot be loaded from {self._lazy[name]}: {e}") from e
        self._entries[name] = obj
        self._loaded_from[name] = self._lazy.pop(name)
        return obj

    def create(self, name: str, *args: Any, **kwargs: Any) -> Any:
        return self.get(name)(*args, **kwargs)


def _builtin(registry: Registry, entries: dict[str, str]) -> Registry:
    for name, path in entries.items():
        registry.register(name, lazy=path)
    return registry


#: trainable per-modality encoders: ``factory(input_shape, dim, **options) -> nn.Module`` ((B,
#: *shape) -> (B, dim))
MODALITY_ENCODERS: Registry = _builtin(Registry("modality encoder"), {
    "mlp": "mosaic.encoders.trainable.mlp:mlp_encoder",
    "linear": "mosaic.encoders.trainable.mlp:linear_encoder",
    "resnet18": "mosaic.encoders.trainable.resnet:resnet18_encoder",
})

#: frozen pretrained encoders: ``factory(**options) -> FrozenEncoder`` (see
#: ``mosaic.encoders.frozen.base``)
FROZEN_ENCODERS: Registry = _builtin(Registry("frozen encoder"), {
    "efficientnet-lite0": "mosaic.encoders.frozen.efficientnet:EfficientNetLite0Encoder",
    "aisfx": "mosaic.encoders.frozen.aisfx:AisfxEncoder",
    "clip-vit-b32": "mosaic.encoders.frozen.clip:ClipVisionEncoder",
    "wav2clip": "mosaic.encoders.frozen.wav2clip:Wav2ClipEncoder",
})

#: frozen text encoders: ``factory(**options) -> TextEncoder`` (see ``mosaic.text.encoders``)
TEXT_ENCODERS: Registry = _builtin(Registry("text encoder"), {
    "minilm": "mosaic.text.encoders:MiniLMEncoder",
    "clip-vit-b32": "mosaic.text.clip:ClipTextEncoder",
    "sentence-transformers": "mosaic.text.encoders:SentenceTransformerEncoder",  # any local folder: path=
})

#: description recipes (training targets): ``recipe(obj, behavior, n, seed, catalog) -> list[str]``
DESCRIPTION_RECIPES: Registry = _builtin(Registry("description recipe"), {
    "paper": "mosaic.text.descriptions:describe",
    "factored": "mosaic.text.recipes:describe_factored",
    "factored-cat2": "mosaic.text.recipes:describe_factored_cat2",
    "factored-cat3": "mosaic.text.recipes:describe_factored_cat3",
    "factored-full": "mosaic.text.recipes:describe_factored_full",
})

#: fusions of modality tokens: ``cls(n_tokens, dim, **fusion_options)`` with ``forward((B, M, D)) ->
#: (B, out_dim)``
FUSIONS: Registry = _builtin(Registry("fusion"), {
    "attention": "mosaic.models.fusion:AttentionFusion",
    "concat": "mosaic.models.fusion:ConcatFusion",
})

#: contrastive losses: ``loss(reps (B, d), targets (B, d), groups (B,), scale) -> scalar``
LOSSES: Registry = _builtin(Registry("loss"), {
    "infonce": "mosaic.models.losses:info_nce_loss",
    "multi-positive": "mosaic.models.losses:multi_positive_info_nce",
})

#: learning-rate schedules of the trainer: ``factor(progress in [0, 1)) -> multiple of
#: TrainConfig.lr``
LR_SCHEDULES: Registry = _builtin(Registry("lr schedule"), {
    "constant": "mosaic.training.schedules:constant",
    "cosine": "mosaic.training.schedules:cosine",
})

#: per-row input transforms, applied to a modality before training-fold standardisation (no
#: statistics): ``transform(x (n, *shape)) -> (x', n_repaired)``; ``n_repaired`` counts values it
#: had to repair
INPUT_TRANSFORMS: Registry = _builtin(Registry("input transform"), {
    "hellinger": "mosaic.data.transforms:hellinger",
    "colour-marginals": "mosaic.data.transforms:colour_marginals",
    "l1": "mosaic.data.transforms:l1_normalise",
    "log1p": "mosaic.data.transforms:log1p_counts",
})

#: dataset layouts: a :class:`mosaic.data.loading.Layout` (``load(config, behaviors, catalog)`` and
#: ``check``)
LAYOUTS: Registry = _builtin(Registry("dataset layout"), {
    "features": "mosaic.data.loading:FEATURES",
    "binary": "mosaic.data.loading:BINARY",
    "native": "mosaic.data.loading:NATIVE",
    "raw": "mosaic.data.loading:RAW",
    "lerobot": "mosaic.data.loading:LEROBOT",
})

#: CLI command groups: ``add_parser(subparsers)`` adds one top-level command (see ``mosaic.cli``)
COMMANDS: Registry = _builtin(Registry("command"), {
    "data": "mosaic.cli.data:add_parser",
    "describe": "mosaic.cli.describe:add_parser",
    "commands": "mosaic.cli.commands:add_parser",
    "train": "mosaic.cli.train:add_parser",
    "evaluate": "mosaic.cli.evaluate:add_parser",
    "reproduce": "mosaic.cli.reproduce:add_parser",
    "fetch": "mosaic.cli.fetch:add_parser",
    "export": "mosaic.cli.export:add_parser",
    "baseline": "mosaic.cli.baseline:add_parser",
    "demo": "mosaic.cli.demo:add_parser",
    "report": "mosaic.cli.report:add_parser",
    "plot": "mosaic.cli.report:add_plot_parser",
})

Factory = Callable[..., Any]


def snapshot() -> dict[str, dict[str, dict[str, Any]]]:
    """Every registry's entries (objects, and ``module:attr`` paths not loaded yet): what a spawned
    worker process restores (``restore``) so that plugins registered in this process (a fusion, an
    encoder) exist there too."""
    return {name: {"entries": {k: v for k, v in r._entries.items() if k not in r._loaded_from},
                   "lazy": {**r._lazy, **r._loaded_from}}  # a loaded lazy entry travels as its path
            for name, r in globals().items() if isinstance(r, Registry)}


def restore(snap: dict[str, dict[str, dict[str, Any]]]) -> None:
    """Register in this process what ``snapshot`` saw in another (entries there replace the ones
    here)."""
    for name, parts in snap.items():
        registry = globals().get(name)
        if not isinstance(registry, Registry):
            continue
        for key, path in parts["lazy"].items():
            if key not in registry:
                registry.register(key, lazy=path)
        for key, obj in parts["entries"].items():
            registry.register(key, obj, replace=True)
