"""The flags of the commands that make a run, generated from the config's fields, and the one path
from them to a ``RunConfig``.

Each flag, its help, default, choices and type come from the field it sets (``mosaic.config.opt``);
every other option is set with ``--set PATH=VALUE``. The order the settings apply in is
``mosaic.config``'s (defaults, ``--paper``, ``--config FILE``, flags, ``--set``); flags default to
``None`` so that only the ones given override. """

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from collections.abc import Callable
from typing import Any

from mosaic.config import (
    RunConfig,
    check_device,
    field_default,
    option_fields,
    option_type,
    with_file,
    with_overrides,
    with_preset,
)

#: the options of ``mosaic evaluate fetch``'s flags
#: active fetch's stopping rule's options
ACTIVE_OPTIONS = ("policy", "budget", "budget_share", "confidence", "min_gain")
FETCH_OPTIONS = ("fetch_centre", "command_seeds", "fetch_scorer", *ACTIVE_OPTIONS)


@dataclasses.dataclass(frozen=True)
class Flag:
    """One command line flag: the options it sets (``--seed``: three), and the field that defines
    it."""

    name: str
    paths: tuple[str, ...]
    field: dataclasses.Field
    hint: Any  # the type of its value
    help: str
    key: bool = False  # it sets a key of a mapping option (``--haptic-width``), not a whole option

    @property
    def dest(self) -> str:
        return self.name[2:].replace("-", "_")


def run_flags() -> dict[str, Flag]:
    """Every flag the config's fields name, in field order; a flag named by several fields sets them
    all."""
    out: dict[str, Flag] = {}
    for path, f, hint in option_fields(RunConfig):
        named = [(f.metadata["flag"], path, hint, f.metadata["help"], False)] if "flag" in f.metadata else []
        named += [(n, f"{path}.{k}", t, h, True) for n, (k, t, h) in f.metadata.get("keys", {}).items()]
        for name, p, t, text, key in named:
            first = out.get(name)
            out[name] = dataclasses.replace(first, paths=(*first.paths, p)) if first else Flag(
                name, (p,), f, t, text, key)
    return out


def add_flags(p: argparse.ArgumentParser, keep: Callable[[Flag], bool], defaults: dict | None = None,
              shown: str | None = None, aliases: dict[str, str] | None = None) -> None:
    """The flags ``keep`` selects; their help shows the dataclasses' defaults, the command's
    ``defaults`` (by option path) where it has its own, or ``shown`` for every flag (``"the
    run's"``: a command on a run). ``aliases``: a second name of a flag (``{"--commands-per-fold":
    "--commands"}``)."""
    for flag in run_flags().values():
        if keep(flag):
            names = [flag.name, *([aliases[flag.name]] if aliases and flag.name in aliases else [])]
            p.add_argument(*names, dest=flag.dest, **_argument(flag, defaults or {}, shown))


def _argument(flag: Flag, defaults: dict, shown: str | None) -> dict:
    meta = flag.field.metadata
    text = f"{flag.help} (default: {shown or shown_default(flag, defaults)})".replace("%", "%%")
    if _base(flag.hint) is bool:
        return {"action": argparse.BooleanOptionalAction, "default": None, "help": text}
    kw: dict[str, Any] = {"help": text, "type": _parser(flag), "metavar": meta.get("metavar")}
    if meta.get("repeat"):  # a list option given once per item (or comma-separated)
        kw["action"] = "append"
    if typing.get_origin(_base(flag.hint)) is not list and not flag.key:
        kw["choices"] = choices_of(meta)
    return kw


def shown_default(flag: Flag, defaults: dict | None = None) -> str:
    """How a flag's help shows its default: the field's (or the command's), as written on the
    command line."""
    if flag.key:
        return "not set"
    if "shown" in flag.field.metadata:
        return flag.field.metadata["shown"]
    value = (defaults or {}).get(flag.paths[0], field_default(flag.field))
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, list):
        return ",".join(map(str, value))
    return "none" if value is None else str(value)


def choices_of(meta: typing.Mapping) -> list | None:
    """A field's choices: its own, or its registry's names now (entries registered by then
    included)."""
    if "registry" in meta:
        import mosaic.registry

        return RegistryChoices(getattr(mosaic.registry, meta["registry"]))
    return list(meta["choices"]) if "choices" in meta else None


class RegistryChoices(list):
    """A registry's names, listed as ``names()`` then ``<family>:ID`` for each family; a name is in
    it when the registry resolves it (a family member such as ``hf:org/model`` included)."""

    def __init__(self, registry) -> None:
        super().__init__([*registry.names(), *(f"{p}:ID" for p in registry.families())])
        self.registry = registry

    def __contains__(self, name: object) -> bool:
        return name in self.registry


def _base(hint: Any) -> Any:
    """``hint`` without ``None``: ``str | None`` -> ``str``; a union of several stays."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(args) == 1 else hint


def _parser(flag: Flag) -> Callable[[str], Any]:
    """The flag's value from its text: the field's named parser, a comma list, or its scalar type (a
    union such as ``--behaviors``' keeps the text, resolved against the dataset later)."""
    hint = _base(flag.hint)
    if "parse" in flag.field.metadata and not flag.key:
        return PARSERS[flag.field.metadata["parse"]]
    if typing.get_origin(hint) is list:
        return _comma_list(typing.get_args(hint)[0], choices_of(flag.field.metadata))
    return hint if hint in (int, float) else str


def _comma_list(item: type, choices: list | None) -> Callable[[str], list]:
    def parse(text: str) -> list:
        items = [item(x.strip()) for x in text.split(",") if x.strip()]
        bad = [x for x in items if choices is not None and x not in choices]
        if bad:
            raise argparse.ArgumentTypeError(f"invalid choice: {bad[0]!r} (choose from {', '.join(choices)})")
        return items

    return parse


def parse_transforms(spec: str) -> dict[str, str]:
    """``"color=hellinger,surf=l1"`` -> ``{"color": "hellinger", "surf": "l1"}``; ``"none"`` ->
    ``{}``."""
    from mosaic.registry import INPUT_TRANSFORMS

    if spec.strip() == "none":
        return {}
    out = {}
    for item in filter(None, (x.strip() for x in spec.split(","))):
        modality, sep, name = item.partition("=")
        if not sep or not modality.strip() or name.strip() not in INPUT_TRANSFORMS:
            raise argparse.ArgumentTypeError(
                f"{item!r}: expected MODALITY=TRANSFORM with a transform in {', '.join(INPUT_TRANSFORMS.names())}")
        out[modality.strip()] = name.strip()
    return out


def parse_setting(text: str) -> tuple[str, Any]:
    """``"train.model.modality_dropout=0.3"`` -> ``("train.model.modality_dropout", 0.3)``: the
    value as YAML (a scalar, ``[a, b]``, ``{k: v}``), a number given to a text option kept as text;
    checked by validation."""
    import yaml

    path, sep, raw = text.partition("=")
    if not sep or not path.strip():
        raise argparse.ArgumentTypeError(f"{text!r}: expected PATH=VALUE, e.g. train.epochs=5")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as e:
        raise argparse.ArgumentTypeError(f"{text!r}: the value is not YAML ({e})") from e
    return path.strip(), _coerced(path.strip(), value, raw)


def _coerced(path: str, value: Any, raw: str) -> Any:
    try:
        hint = option_type(RunConfig, path)
    except ValueError:
        return value  # an unknown option: named when it is applied
    kinds = typing.get_args(hint) or (hint,)
    if float in kinds and isinstance(value, (int, str)) and not isinstance(value, bool):
        try:
            return float(value)
        except ValueError:
            return value
    if str in kinds and not isinstance(value, (str, list, dict)) and not (value is None and type(None) in kinds):
        return raw.strip()
    return value


#: the parsers a field's ``parse`` metadata names
PARSERS: dict[str, Callable[[str], Any]] = {"transforms": parse_transforms, "device": check_device}


def add_dataset_args(p: argparse.ArgumentParser) -> None:
    """The flags of ``dataset.*``."""
    add_flags(p, lambda f: f.paths[0].startswith("dataset."))


def add_train_args(p: argparse.ArgumentParser, fusion: bool, defaults: dict | None = None) -> None:
    """``--config``, ``--paper``, ``--set`` and the flags of every option but ``dataset.*``
    (``--fusion`` where ``fusion``); help shows the command's ``defaults`` where it has its own."""
    p.add_argument("--config", help="a run config (YAML or JSON, e.g. RUN/config.json); flags override it")
    p.add_argument("--paper", action="store_true", help="the paper's settings (the preset mosaic/presets/paper.yaml: "
                   "Adam 1e-4, batch 10, 50 epochs, D=512, InfoNCE, paper descriptions, fetch without centring); "
                   "--config and flags override it")
    add_flags(p, lambda f: not f.paths[0].startswith("dataset.") and (fusion or f.name != "--fusion"), defaults)
    p.add_argument("--set", type=parse_setting, action="append", metavar="PATH=VALUE",
                   help="set any option by its path, e.g. train.model.modality_dropout=0.3 (the value as YAML; "
                        "repeatable; applied after the other flags)")


def add_probe_args(p: argparse.ArgumentParser, shown: str | None = None) -> None:
    """The flags of ``probe.*``: ``--combine``, ``--probe-features``."""
    add_flags(p, lambda f: f.paths[0].startswith("probe."), shown=shown)


def add_compute_args(p: argparse.ArgumentParser, shown: str | None = None) -> None:
    """The flags of ``compute.*``: where the work runs."""
    add_flags(p, lambda f: f.paths[0].startswith("compute."), shown=shown)


def add_fetch_args(p: argparse.ArgumentParser, shown: str | None = None) -> None:
    """How fetch is scored: ``--centre``, ``--command-seeds``."""
    add_flags(p, lambda f: f.paths[0] in FETCH_OPTIONS, shown=shown)


def flag_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The options the flags given set, by path, ``--set``'s last, and ``--out``."""
    out: dict[str, Any] = {}
    for flag in run_flags().values():
        value = getattr(args, flag.dest, None)
        if value is not None and flag.field.metadata.get("repeat"):
            value = [item for given in value for item in given]
        if value is not None:
            out.update({path: value for path in flag.paths})
    out.update(dict(getattr(args, "set", None) or []))
    if getattr(args, "out", None):
        out["out"] = str(args.out)
    return out


def with_tensorboard(cfg: RunConfig, logdir: str | None) -> RunConfig:
    """``--tensorboard DIR``: ``cfg`` with ``tensorboard:DIR`` added to its ``log`` (None: ``cfg``)."""
    return cfg if not logdir else dataclasses.replace(cfg, log=[*cfg.log, f"tensorboard:{logdir}"])


def run_config_from_args(args: argparse.Namespace, base: RunConfig) -> RunConfig:
    """``base`` (the dataclasses' and the command's defaults), then ``--paper``, ``--config FILE``,
    the flags and ``--set``, each over the one before."""
    cfg = with_preset(base, "paper") if getattr(args, "paper", False) else base
    if getattr(args, "config", None):
        cfg = with_file(cfg, args.config)
    return with_overrides(cfg, flag_overrides(args))
