"""One registration mechanism for everything pluggable: encoders, fusions, losses, layouts, CLI
commands, ...

A :class:`Registry` maps names to objects (a class, a factory function, a loss function). Built-in
entries are declared *lazily* below by module path (``"mosaic.models.fusion:AttentionFusion"``):
naming them costs no import, and an entry's module is imported the first time the entry is used. A
module that fails to import raises :class:`RegistryError` naming the entry, with the import error as
its cause; it is never swallowed.

Plugins from outside the package: each registry has an entry-point group (``mosaic.layouts``,
``mosaic.fusions``, ...: :data:`GROUPS`); an installed distribution's entry points in it are
registered lazily the first time the registry is consulted (``get``, ``names``, ``in``), so a lab's
package declaring ``[project.entry-points."mosaic.layouts"] lab = "lab_pkg.layout:LAYOUT"`` adds
``--dataset lab``. An entry point that fails to load raises :class:`RegistryError` naming the
distribution and the entry point.

This module imports nothing of mosaic, so every other module may import it without a cycle::

    from mosaic.registry import FUSIONS
    FUSIONS.register("gated", GatedFusion)        # from your own code; then ModelConfig(fusion="gated")
    FUSIONS.create("gated", n_tokens, dim)        # what the model does
"""

from __future__ import annotations

import functools
import importlib
import warnings
from collections.abc import Callable
from importlib import metadata
from typing import Any


class RegistryError(ValueError):
    """An unknown name, a duplicate registration, or an entry whose module cannot be imported."""


class Registry:
    """Named entries of one kind; ``get`` returns the entry, ``create`` calls it."""

    def __init__(self, kind: str, group: str | None = None) -> None:
        """``group``: the entry-point group whose entry points are this registry's plugins (None:
        none)."""
        self.kind = kind
        self.group = group
        self._entries: dict[str, Any] = {}
        self._lazy: dict[str, str] = {}
        self._loaded_from: dict[str, str] = {}  # lazy entries already loaded: their "module:attr"
        self._origin: dict[str, str] = {}  # plugins: "entry point NAME = VALUE of distribution D"
        self._plugins_found = group is None
        self._families: dict[str, Any] = {}  # prefix -> factory(rest, **options), or its "module:attr"

    def _find_plugins(self) -> None:
        """Register, lazily, the entry points of this registry's group (once). A plugin naming an
        entry that exists already is left out with a warning naming its distribution."""
        if self._plugins_found:
            return
        self._plugins_found = True
        for ep in metadata.entry_points(group=self.group):
            dist = getattr(ep.dist, "name", None) or "an unknown distribution"
            origin = f"entry point {ep.name!r} = {ep.value!r} (group {self.group}) of distribution {dist!r}"
            path = f"{ep.module}:{ep.attr}" if ep.attr else None
            if path is None:
                warnings.warn(f"{origin}: not 'module:attribute'; left out", stacklevel=3)
            elif ep.name in self:
                if self._lazy.get(ep.name, self._loaded_from.get(ep.name)) != path:
                    warnings.warn(f"{origin}: a {self.kind} {ep.name!r} exists already; the plugin is left out",
                                  stacklevel=3)
            else:
                self._lazy[ep.name] = path
                self._origin[ep.name] = origin

    def register(self, name: str, obj: Any = None, *, lazy: str | None = None, replace: bool = False) -> Any:
        """Register ``obj`` (or ``lazy="pkg.module:attr"``) as ``name``; without either, a
        decorator."""
        if obj is None and lazy is None:
            return lambda o: self.register(name, o, replace=replace)
        self._find_plugins()
        if not replace and name in self:
            raise RegistryError(f"{self.kind} {name!r} is already registered (pass replace=True to override)")
        self._entries.pop(name, None)
        self._lazy.pop(name, None)
        self._loaded_from.pop(name, None)
        self._origin.pop(name, None)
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
        self._origin.pop(name, None)

    def register_family(self, prefix: str, factory: Any = None, *, lazy: str | None = None,
                        replace: bool = False) -> None:
        """Register a family of names: every ``"<prefix>:<rest>"`` not registered itself resolves to
        ``factory(rest, **options)`` (``lazy="pkg.module:attr"``: imported on first use), e.g.
        ``hf:openai/clip-vit-base-patch32``.

        Args:
            prefix: the family's name, without the colon. factory / lazy: what builds an entry from
                the rest of its name. replace: allow replacing a family of the same prefix."""
        if not prefix or ":" in prefix:
            raise RegistryError(f"{self.kind} family {prefix!r}: a prefix is a non-empty name without ':'")
        if (factory is None) == (lazy is None):
            raise RegistryError(f"{self.kind} family {prefix!r}: give a factory or lazy='module:attribute'")
        if not replace and prefix in self._families:
            raise RegistryError(f"{self.kind} family {prefix!r} is already registered (pass replace=True)")
        if lazy is not None and ":" not in lazy:
            raise RegistryError(f"lazy {self.kind} family {prefix!r}: expected 'module:attribute', got {lazy!r}")
        self._families[prefix] = lazy if lazy is not None else factory

    def families(self) -> list[str]:
        """The registered family prefixes (``hf``, ...)."""
        return sorted(self._families)

    def family_of(self, name: str) -> tuple[str, str] | None:
        """``(prefix, rest)`` when ``name`` is a member of a registered family (and not an entry of
        its own), else None."""
        if not isinstance(name, str) or name in self._entries or name in self._lazy or ":" not in name:
            return None
        prefix, rest = name.split(":", 1)
        return (prefix, rest) if prefix in self._families and rest else None

    def _family_factory(self, prefix: str) -> Any:
        factory = self._families[prefix]
        if isinstance(factory, str):
            module, attr = factory.split(":")
            try:
                factory = getattr(importlib.import_module(module), attr)
            except (ImportError, AttributeError) as e:
                raise RegistryError(f"{self.kind} family {prefix!r} cannot be loaded from {factory}: {e}") from e
        return factory

    def __contains__(self, name: object) -> bool:
        self._find_plugins()
        return name in self._entries or name in self._lazy or self.family_of(name) is not None  # type: ignore[arg-type]

    def names(self) -> list[str]:
        self._find_plugins()
        return sorted({*self._entries, *self._lazy})

    def origin(self, name: str) -> str:
        """Where an entry comes from: ``mosaic`` (built in or registered in code) or the plugin's
        entry point and distribution."""
        self._find_plugins()
        return self._origin.get(name, "mosaic")

    def get(self, name: str) -> Any:
        self._find_plugins()
        if name in self._entries:
            return self._entries[name]
        family = self.family_of(name)
        if family is not None:  # a callable taking the entry's options, as a registered class does
            return functools.partial(self._family_factory(family[0]), family[1])
        if name not in self._lazy:
            known = ", ".join(self.names() + [f"{p}:..." for p in self.families()]) or "none"
            raise RegistryError(f"unknown {self.kind} {name!r}; known: {known}")
        module, attr = self._lazy[name].split(":")
        try:
            obj = functools.reduce(getattr, attr.split("."), importlib.import_module(module))
        except Exception as e:  # a plugin's module may raise anything while importing
            where = self._origin.get(name, self._lazy[name])
            raise RegistryError(f"{self.kind} {name!r} cannot be loaded from {where}: {type(e).__name__}: {e}") from e
        self._entries[name] = obj
        self._loaded_from[name] = self._lazy.pop(name)
        return obj

    def create(self, name: str, *args: Any, **kwargs: Any) -> Any:
        return self.get(name)(*args, **kwargs)


def _builtin(registry: Registry, entries: dict[str, str]) -> Registry:
    registry._plugins_found, found = True, registry._plugins_found  # built-ins first, plugins on first use
    for name, path in entries.items():
        registry.register(name, lazy=path)
    registry._plugins_found = found
    return registry


#: trainable per-modality encoders: ``factory(input_shape, dim, **options) -> nn.Module`` ((B,
#: *shape) -> (B, dim))
MODALITY_ENCODERS: Registry = _builtin(Registry("modality encoder", "mosaic.modality_encoders"), {
    "mlp": "mosaic.encoders.trainable.mlp:mlp_encoder",
    "linear": "mosaic.encoders.trainable.mlp:linear_encoder",
    "resnet18": "mosaic.encoders.trainable.resnet:resnet18_encoder",
})

#: frozen pretrained encoders: ``factory(**options) -> FrozenEncoder`` (see
#: ``mosaic.encoders.frozen.base``)
FROZEN_ENCODERS: Registry = _builtin(Registry("frozen encoder", "mosaic.frozen_encoders"), {
    "efficientnet-lite0": "mosaic.encoders.frozen.efficientnet:EfficientNetLite0Encoder",
    "aisfx": "mosaic.encoders.frozen.aisfx:AisfxEncoder",
    "clip-vit-b32": "mosaic.encoders.frozen.clip:ClipVisionEncoder",
    "wav2clip": "mosaic.encoders.frozen.wav2clip:Wav2ClipEncoder",
})
#: ``hf:<repo id or folder>``: a transformers image or audio model (CLIP, CLAP, AST, wav2vec2, ...)
FROZEN_ENCODERS.register_family("hf", lazy="mosaic.encoders.frozen.hf:hf_frozen_encoder")

#: frozen text encoders: ``factory(**options) -> TextEncoder`` (see ``mosaic.text.encoders``)
TEXT_ENCODERS: Registry = _builtin(Registry("text encoder", "mosaic.text_encoders"), {
    "minilm": "mosaic.text.encoders:MiniLMEncoder",
    "clip-vit-b32": "mosaic.text.clip:ClipTextEncoder",
    "sentence-transformers": "mosaic.text.encoders:SentenceTransformerEncoder",  # any local folder: path=
})
#: ``hf:<repo id or folder>``: a transformers text tower (CLIP, CLAP) or a BERT-style model, mean-pooled
TEXT_ENCODERS.register_family("hf", lazy="mosaic.text.hf:hf_text_encoder")

#: description recipes (training targets): ``recipe(obj, behavior, n, seed, catalog) -> list[str]``
DESCRIPTION_RECIPES: Registry = _builtin(Registry("description recipe", "mosaic.recipes"), {
    "paper": "mosaic.text.descriptions:describe",
    "factored": "mosaic.text.recipes:describe_factored",
    "factored-cat2": "mosaic.text.recipes:describe_factored_cat2",
    "factored-cat3": "mosaic.text.recipes:describe_factored_cat3",
    "factored-full": "mosaic.text.recipes:describe_factored_full",
})

#: fusions of modality tokens: ``cls(n_tokens, dim, **fusion_options)`` with ``forward((B, M, D)) ->
#: (B, out_dim)``
FUSIONS: Registry = _builtin(Registry("fusion", "mosaic.fusions"), {
    "attention": "mosaic.models.fusion:AttentionFusion",
    "concat": "mosaic.models.fusion:ConcatFusion",
})

#: contrastive losses: ``loss(reps (B, d), targets (B, d), groups (B,), scale) -> scalar``
LOSSES: Registry = _builtin(Registry("loss", "mosaic.losses"), {
    "infonce": "mosaic.models.losses:info_nce_loss",
    "multi-positive": "mosaic.models.losses:multi_positive_info_nce",
})

#: learning-rate schedules of the trainer: ``factor(progress in [0, 1)) -> multiple of
#: TrainConfig.lr``
LR_SCHEDULES: Registry = _builtin(Registry("lr schedule", "mosaic.lr_schedules"), {
    "constant": "mosaic.training.schedules:constant",
    "cosine": "mosaic.training.schedules:cosine",
})

#: per-row input transforms, applied to a modality before training-fold standardisation (no
#: statistics): ``transform(x (n, *shape)) -> (x', n_repaired)``; ``n_repaired`` counts values it
#: had to repair
INPUT_TRANSFORMS: Registry = _builtin(Registry("input transform", "mosaic.input_transforms"), {
    "hellinger": "mosaic.data.transforms:hellinger",
    "colour-marginals": "mosaic.data.transforms:colour_marginals",
    "l1": "mosaic.data.transforms:l1_normalise",
    "log1p": "mosaic.data.transforms:log1p_counts",
})

#: dataset layouts: a :class:`mosaic.data.loading.Layout` (``load(config, behaviors, catalog)`` and
#: ``check``)
LAYOUTS: Registry = _builtin(Registry("dataset layout", "mosaic.layouts"), {
    "features": "mosaic.data.loading:FEATURES",
    "binary": "mosaic.data.loading:BINARY",
    "native": "mosaic.data.loading:NATIVE",
    "raw": "mosaic.data.loading:RAW",
    "hdf5": "mosaic.data.loading:HDF5",
    "rosbag": "mosaic.data.loading:ROSBAG",
    "lerobot": "mosaic.data.loading:LEROBOT",
})

#: live trackers of a run (``RunConfig.log``, ``--log KIND[:WHERE]``): ``cls(where, run)`` with
#: ``log_epoch``, ``log_results``, ``flush``, ``close`` (see ``mosaic.tracking.writers``)
TRACKERS: Registry = _builtin(Registry("tracker"), {
    "tensorboard": "mosaic.tracking.writers:TensorBoardTracker",
    "wandb": "mosaic.tracking.writers:WandbTracker",
    "mlflow": "mosaic.tracking.writers:MlflowTracker",
})

#: CLI command groups: ``add_parser(subparsers)`` adds one top-level command (see ``mosaic.cli``)
COMMANDS: Registry = _builtin(Registry("command", "mosaic.commands"), {
    "data": "mosaic.cli.data:add_parser",
    "describe": "mosaic.cli.describe:add_parser",
    "commands": "mosaic.cli.commands:add_parser",
    "train": "mosaic.cli.train:add_parser",
    "evaluate": "mosaic.cli.evaluate:add_parser",
    "reproduce": "mosaic.cli.reproduce:add_parser",
    "fetch": "mosaic.cli.fetch:add_parser",
    "export": "mosaic.cli.export:add_parser",
    "push": "mosaic.cli.push:add_parser",
    "baseline": "mosaic.cli.baseline:add_parser",
    "demo": "mosaic.cli.demo:add_parser",
    "report": "mosaic.cli.report:add_parser",
    "plot": "mosaic.cli.report:add_plot_parser",
})

Factory = Callable[..., Any]

#: each registry's entry-point group: where an installed distribution declares its plugins
GROUPS: dict[str, str] = {name: r.group for name, r in globals().items() if isinstance(r, Registry) and r.group}


def snapshot() -> dict[str, dict[str, dict[str, Any]]]:
    """Every registry's entries (objects, and ``module:attr`` paths not loaded yet): what a spawned
    worker process restores (``restore``) so that plugins registered in this process (a fusion, an
    encoder) exist there too."""
    return {name: {"entries": {k: v for k, v in r._entries.items() if k not in r._loaded_from},
                   "lazy": {**r._lazy, **r._loaded_from},  # a loaded lazy entry travels as its path
                   "families": dict(r._families)}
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
        for prefix, factory in parts.get("families", {}).items():
            registry._families[prefix] = factory
