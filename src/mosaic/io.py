"""Atomic file writes: results and caches are never left half-written."""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` in one step."""
    path = Path(path)
    if path.is_dir():  # named now: os.replace would fail only after the work, naming the temporary file
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp creates the file 0600; the result gets the mode an ordinary write would give it
        os.chmod(tmp, _file_mode(path))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _file_mode(path: Path) -> int:
    """The mode of the existing ``path``, else 0666 less the process umask."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json(path: str | os.PathLike, obj: Any) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_default) + "\n")


#: the largest YAML/JSON document mosaic reads (configs, splits, dataset specs, run and model JSON
#: are kB to a few MB; a run's ``inputs.json`` for a large dataset tens of MB)
MAX_DOCUMENT_BYTES = 256 << 20
#: the largest YAML document: configs, splits and command files are kB
MAX_YAML_BYTES = 8 << 20
#: YAML nodes of a document with every alias expanded (an alias bomb is a few hundred bytes
#: expanding to billions)
MAX_YAML_NODES = 1_000_000


class DocumentError(ValueError):
    """A YAML/JSON file mosaic cannot take: unreadable, malformed, too large, an alias bomb, nested
    too deeply. ``path``: the file; ``reason``: why (the message is one line and names the file)."""

    def __init__(self, path: str | os.PathLike, reason: str, message: str | None = None) -> None:
        super().__init__(message or f"{path}: {reason}")
        self.path, self.reason = Path(path), reason


class InvalidJSONError(DocumentError):
    """A file that should hold JSON does not (truncated, overwritten, another format, too large or
    too deeply nested); json's own error names no file, this one does. ``reason``: what the parser
    said."""

    def __init__(self, path: str | os.PathLike, reason: str) -> None:
        super().__init__(path, reason, f"{path} is not valid JSON ({reason})")


def read_bounded_text(path: str | os.PathLike, max_bytes: int, error: type[DocumentError] = DocumentError) -> str:
    """The UTF-8 text of ``path``, refused (``error``) when it is larger than ``max_bytes`` (never
    more is read, whatever the file claims: a pipe or a device has no size)."""
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1) if size <= max_bytes else b""
    if size > max_bytes or len(data) > max_bytes:
        raise error(path, f"refused: {max(size, len(data))} bytes (at most {max_bytes})")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(path, str(e)) from e


def read_json(path: str | os.PathLike, max_bytes: int | None = None, object_pairs_hook=None) -> Any:
    """The JSON document of ``path``; larger than ``max_bytes`` (default
    :data:`MAX_DOCUMENT_BYTES`), malformed or too deeply nested is an :class:`InvalidJSONError`."""
    text = read_bounded_text(path, max_bytes or MAX_DOCUMENT_BYTES, InvalidJSONError)
    try:
        return json.loads(text, object_pairs_hook=object_pairs_hook)
    except json.JSONDecodeError as e:
        raise InvalidJSONError(path, str(e)) from e
    except RecursionError as e:
        raise InvalidJSONError(path, "nested too deeply") from e


def read_yaml(path: str | os.PathLike, max_bytes: int | None = None, max_nodes: int | None = None) -> Any:
    """The YAML document of ``path`` (safe tags only), refused as a :class:`DocumentError` before
    any value is constructed when it is larger than ``max_bytes`` (default :data:`MAX_YAML_BYTES`),
    its node graph with every alias expanded exceeds ``max_nodes`` (default :data:`MAX_YAML_NODES`;
    an alias inside itself is unbounded), it nests too deeply, or a mapping repeats a key."""
    import yaml

    text = read_bounded_text(path, max_bytes or MAX_YAML_BYTES)
    max_nodes = max_nodes or MAX_YAML_NODES
    try:
        root = yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
        if root is None:
            return None
        _check_yaml_nodes(path, root, max_nodes)
        # bounded now: built from the nodes already composed (aliases share their constructed
        # objects)
        return yaml.constructor.SafeConstructor().construct_document(root)
    except DocumentError:
        raise
    except (yaml.YAMLError, ValueError) as e:  # ValueError: e.g. a timestamp of month 13
        raise DocumentError(path, f"not valid YAML ({' '.join(str(e).split())[:300]})") from e
    except RecursionError as e:
        raise DocumentError(path, "nested too deeply") from e


def _check_yaml_nodes(path, root, max_nodes: int) -> None:
    """Refuse a node graph larger than ``max_nodes`` once aliases are expanded (a shared node counts
    once per use; a node that contains itself is unbounded), and a mapping whose scalar keys
    repeat."""
    import yaml

    sizes: dict[int, int] = {}
    stack = [(root, False)]
    while stack:  # iterative post-order: no recursion limit on deep documents
        node, done = stack.pop()
        kids = [c for kv in node.value for c in kv] if isinstance(node, yaml.MappingNode) else (
            node.value if isinstance(node, yaml.SequenceNode) else [])
        if done:
            sizes[id(node)] = min(max_nodes + 1, 1 + sum(sizes[id(c)] for c in kids))
        elif id(node) not in sizes:  # in progress (max_nodes + 1) until done: met again before, it is a cycle
            sizes[id(node)] = max_nodes + 1
            _unique_keys(path, node)
            stack.append((node, True))
            stack.extend((c, False) for c in kids)
    if sizes[id(root)] > max_nodes:
        raise DocumentError(path, f"refused: more than {max_nodes} YAML nodes once its aliases are expanded")


def _unique_keys(path, node) -> None:
    import yaml

    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for k, _ in node.value:
            if isinstance(k, yaml.ScalarNode) and k.value != "<<":
                if k.value in seen:
                    raise DocumentError(path, f"key {k.value[:40]!r} appears twice")
                seen.add(k.value)


def read_document(path: str | os.PathLike) -> Any:
    """A YAML (``.yaml``/``.yml``) or JSON (anything else) file through the bounded readers
    above."""
    return read_yaml(path) if Path(path).suffix in (".yaml", ".yml") else read_json(path)


def _default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
