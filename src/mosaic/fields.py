"""Config fields defined once: :func:`opt` gives a dataclass field its default and, in its metadata,
its help, range or choices and command line flag; :class:`Options` checks a config from that
metadata.

``mosaic.config`` defines the configs with it, ``mosaic.cli.options`` generates the flags from it.
This module imports nothing of mosaic. """

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from collections.abc import Iterator
from dataclasses import MISSING, field
from typing import Any


def opt(default: Any = MISSING, *, help: str, **meta: Any) -> Any:
    """A config field defined in one place: its default and, in its metadata, ``help`` and what
    applies of ``low``/``high`` (inclusive bounds), ``choices`` (a tuple), ``registry`` (the
    ``mosaic.registry`` name its values come from, resolved when used), ``flag`` (its command line
    flag), ``keys`` (flags that set a key of a mapping: ``{"--flag": (key path, type, help)}``),
    ``parse`` (a named flag parser), ``metavar``, ``shown`` (how help shows the default), ``must``
    (what a value of another type is told it must do), ``path`` (a file system path) and ``repeat``
    (a list option whose flag may be given once per item). A
    dataclass, list or dict default is copied for every instance."""
    meta = {"help": help, **meta}
    if isinstance(default, type):
        return field(default_factory=default, metadata=meta)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


class Options:
    """What every config class shares: ``validate`` from its fields' metadata."""

    def validate(self, where: str = ""):
        """``self`` if every option is of its type and in its range, else ConfigError naming the
        option."""
        _check_fields(self, where)
        return self


class ConfigError(ValueError):
    """An option of the wrong type or out of its range; the message names the option."""


def option_fields(cls: type, where: str = "") -> Iterator[tuple[str, dataclasses.Field, Any]]:
    """``(dotted path, field, type)`` of every option of ``cls``, nested configs' included, in field
    order."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            yield from option_fields(hints[f.name], _join(where, f.name))
        else:
            yield _join(where, f.name), f, hints[f.name]


def option_type(cls: type, path: str) -> Any:
    """The type of the option of ``cls`` at ``path`` (``Any`` inside a mapping option:
    ``train.model.encoders.x``)."""
    for p, _f, hint in option_fields(cls):
        if path == p:
            return hint
        if path.startswith(p + ".") and _mapping(hint):
            return Any
    raise ValueError(f"unknown option {path}")


def field_default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default is MISSING and f.default_factory is not MISSING else f.default


def _check_fields(obj: Any, where: str) -> None:
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):  # nested configs first: --seed sets train.seed, named before fetch_seed
        if dataclasses.is_dataclass(hints[f.name]):
            _check_fields(getattr(obj, f.name), _join(where, f.name))
    for f in dataclasses.fields(obj):
        if not dataclasses.is_dataclass(hints[f.name]):
            _check_option(_join(where, f.name), getattr(obj, f.name), hints[f.name], f.metadata)


def _check_option(name: str, value: Any, hint: Any, meta: typing.Mapping) -> None:
    if not _is(value, hint):
        raise ConfigError(f"{name} must {meta.get('must') or 'be ' + _kind(hint, meta)}, got {value!r:.40}")
    if meta.get("path") and isinstance(value, str) and "\0" in value:
        raise ConfigError(f"{name} contains a NUL character")
    low, high = meta.get("low"), meta.get("high")
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = f"at least {low}" if high is None else f"in {low}..{high}"
        raise ConfigError(f"{name} must be {bounds}, got {value}")
    if "choices" in meta:
        for v in value if isinstance(value, list) else [value]:
            if v not in meta["choices"]:
                raise ConfigError(f"{name}: {v!r:.40} is not one of {', '.join(meta['choices'])}")


def _is(value: Any, hint: Any) -> bool:
    """Whether ``value`` is of ``hint`` (int accepts no bool, float any finite real)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_is(value, a) for a in args)
    if hint is Any:
        return True
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if origin is list:
        return isinstance(value, list) and all(_is(v, args[0]) for v in value)
    if origin is dict:
        return isinstance(value, dict) and all(_is(k, args[0]) and _is(v, args[1]) for k, v in value.items())
    return isinstance(value, hint)


def _kind(hint: Any, meta: typing.Mapping) -> str:
    """How an error message names the type ``hint``."""
    words = {int: "an integer", float: "a finite number", bool: "true or false", str: "a string", Any: "a value",
             dict: "a mapping", type(None): "null"}
    if meta.get("path"):
        return "a path (a string)"
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_kind(a, {}) for a in args if a is not type(None) or len(args) == 1)
    if origin is list:
        return f"a list of {_kind(args[0], {}).split(' ', 1)[1]}s"
    if origin is dict:
        return f"a mapping of {_kind(args[0], {}).split(' ', 1)[1]}s to {_kind(args[1], {}).split(' ', 1)[1]}s"
    return words.get(hint, str(hint))


def _mapping(hint: Any) -> bool:
    return dict in (typing.get_origin(hint), hint) or any(_mapping(a) for a in typing.get_args(hint)
                                                          if typing.get_origin(hint) in (typing.Union, types.UnionType))



def from_dict(cls: type, d: Any, where: str) -> Any:
    """``cls`` from a dict, nested dataclasses included; unknown keys raise naming their path."""
    if not isinstance(d, dict):
        raise ValueError(f"{where or 'config'}: expected a mapping, got {type(d).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"unknown options {', '.join(_join(where, k) for k in unknown)} "
                         "(a config written by another mosaic version?)")
    kwargs = {}
    for k, v in d.items():
        t = hints[k]
        kwargs[k] = from_dict(t, v, _join(where, k)) if dataclasses.is_dataclass(t) else v
    try:
        return cls(**kwargs)
    except TypeError as e:  # a required field missing
        raise ValueError(f"{where or 'config'}: {e}") from e


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key
