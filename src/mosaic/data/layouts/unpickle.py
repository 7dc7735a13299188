"""A restricted unpickler for the MOSAIC binary layout: numpy arrays and plain containers only, no
code.

``pickle.load`` runs whatever a file names; here every global a pickle asks for is checked against
an allow-list (numpy array / dtype / scalar reconstruction, and ``_codecs.encode`` for latin-1 bytes
of protocol-2 files) and anything else is refused before it is imported or called. """

from __future__ import annotations

import _compat_pickle
import builtins
import codecs
import collections
import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

try:  # numpy >= 2
    from numpy._core import multiarray as _multiarray
    from numpy._core import numeric as _numeric
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core import multiarray as _multiarray  # type: ignore[no-redef]
    from numpy.core import numeric as _numeric  # type: ignore[no-redef]


class UnsafePickleError(pickle.UnpicklingError):
    """A pickle asked for a global outside the allow-list; nothing from it was run."""

    def __init__(self, path: str, refused: str) -> None:
        super().__init__(f"{path}: refused unsafe pickle global {refused!r} (only numpy arrays and plain "
                         "containers are admitted; nothing from the file was run)")
        self.path = path
        self.refused = refused


#: objects a pickle may hold once every shared reference is followed: a dataset's metadata holds
#: ~10^4 (behaviors x objects x trials), an array is one; a pickle of a few hundred bytes can share
#: one list 10^9 ways
MAX_PICKLE_OBJECTS = 1_000_000
#: the most a pickled constructor call may allocate beyond the file's own bytes (``bytearray(n)``,
#: ``numpy.ndarray(shape)``): arrays' data are in the file, so legitimate pickles allocate nothing
#: here
MAX_CONSTRUCTED_BYTES = 1 << 20


class PickleBombError(UnsafePickleError):
    """A pickle that would expand past :data:`MAX_PICKLE_OBJECTS` or allocate past
    :data:`MAX_CONSTRUCTED_BYTES`; refused (nothing from it was used)."""

    def __init__(self, path: str, what: str) -> None:
        pickle.UnpicklingError.__init__(self, f"{path}: refused: {what} (a memory bomb, not a dataset file)")
        self.path = path
        self.refused = what


class CorruptPickleError(pickle.UnpicklingError):
    """A pickle that cannot be read (truncated, not a pickle, ...)."""


def _latin1_encode(obj: str, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it for bytes, limited to the latin-1 codec."""
    if encoding.lower().replace("_", "-") not in ("latin1", "latin-1", "iso-8859-1"):
        raise pickle.UnpicklingError(f"refused _codecs.encode with codec {encoding!r}")
    return codecs.encode(obj, "latin1", errors)


def _capped(n: int, what: str) -> None:
    if n > MAX_CONSTRUCTED_BYTES:
        raise PickleBombError("<pickle>", f"{what} would allocate {n} bytes (at most {MAX_CONSTRUCTED_BYTES})")


def _bytearray(*args: Any) -> bytearray:
    if args and isinstance(args[0], int):
        _capped(args[0], "bytearray(n)")
    return bytearray(*args)


def _nbytes(shape: Any, dtype: Any) -> int:
    dims = (shape,) if isinstance(shape, int) else tuple(shape)
    return int(np.prod([int(d) for d in dims], dtype=object)) * np.dtype(dtype).itemsize


def _ndarray(shape: Any, dtype: Any = float, buffer: Any = None, *args: Any) -> np.ndarray:
    if buffer is None:
        _capped(_nbytes(shape, dtype), "numpy.ndarray(shape)")
    return np.ndarray(shape, dtype, buffer, *args)


def _reconstruct(subtype: Any, shape: Any, dtype: Any) -> np.ndarray:
    _capped(_nbytes(shape, dtype if isinstance(dtype, np.dtype) else "u1"), "numpy _reconstruct")
    return _multiarray._reconstruct(np.ndarray if subtype is _ndarray else subtype, shape, dtype)


_ALLOWED: dict[tuple[str, str], Any] = {}
for _mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
    _ALLOWED[(_mod, "_reconstruct")] = _reconstruct
    _ALLOWED[(_mod, "scalar")] = _multiarray.scalar
for _mod in ("numpy.core.numeric", "numpy._core.numeric"):
    _ALLOWED[(_mod, "_frombuffer")] = _numeric._frombuffer
_ALLOWED[("numpy", "ndarray")] = _ndarray
_ALLOWED[("numpy", "dtype")] = np.dtype
_ALLOWED[("_codecs", "encode")] = _latin1_encode
_ALLOWED[("codecs", "encode")] = _latin1_encode
for _name in ("dict", "list", "tuple", "set", "frozenset", "complex"):
    _ALLOWED[("builtins", _name)] = getattr(builtins, _name)
_ALLOWED[("builtins", "bytearray")] = _bytearray
_ALLOWED[("collections", "OrderedDict")] = collections.OrderedDict

ALLOWED_GLOBALS: frozenset[str] = frozenset(f"{m}.{n}" for m, n in _ALLOWED)


class RestrictedUnpickler(pickle.Unpickler):
    """``pickle.Unpickler`` whose ``find_class`` admits only :data:`ALLOWED_GLOBALS`."""

    def __init__(self, file: io.BufferedIOBase, name: str = "<pickle>") -> None:
        super().__init__(file)
        self.name = name

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 names (protocol <= 2), mapped as pickle's own find_class does
        module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise UnsafePickleError(self.name, f"{module}.{name}") from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(self.name, f"persistent id {pid!r}")


def safe_loads(data: bytes, name: str = "<bytes>") -> Any:
    """Unpickle ``data`` with the allow-list; ``name`` is used in error messages."""
    try:
        obj = RestrictedUnpickler(io.BytesIO(data), name).load()
    except PickleBombError as e:
        raise PickleBombError(name, e.refused) from None
    except UnsafePickleError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError,
            MemoryError, OverflowError) as e:
        raise CorruptPickleError(f"{name}: not a readable pickle ({type(e).__name__}: {e})") from e
    _check_expansion(obj, name)
    return obj


def _children(obj: Any) -> list:
    if isinstance(obj, dict):
        return [c for kv in obj.items() for c in kv]
    if isinstance(obj, (list, tuple, set, frozenset)):
        return list(obj)
    if isinstance(obj, np.ndarray) and obj.dtype.hasobject:
        return list(obj.flat)
    return []


def _check_expansion(root: Any, name: str) -> None:
    """Refuse an object graph of more than :data:`MAX_PICKLE_OBJECTS` once every shared reference is
    followed (each use of a shared object counts its whole size; an object inside itself is
    unbounded), before any caller walks, formats or copies it."""
    cap = MAX_PICKLE_OBJECTS
    sizes: dict[int, int] = {}
    stack = [(root, False)]
    while stack:  # iterative post-order, memoised by identity: linear in the distinct objects
        obj, done = stack.pop()
        if done:
            sizes[id(obj)] = min(cap + 1, 1 + sum(sizes[id(c)] for c in _children(obj)))
        elif id(obj) not in sizes:
            sizes[id(obj)] = cap + 1  # in progress: met again before it is done, it contains itself
            stack.append((obj, True))
            stack.extend((c, False) for c in _children(obj))
    if sizes[id(root)] > cap:
        raise PickleBombError(name, f"more than {cap} objects once its shared references are followed")


def safe_load(path: str | Path) -> Any:
    """Unpickle the file at ``path`` with the allow-list (never ``pickle.load``)."""
    path = Path(path)
    return safe_loads(path.read_bytes(), str(path))


def safe_load_array(path: str | Path) -> np.ndarray:
    """A numeric numpy array from a pickle file; object arrays and other values are refused."""
    obj = safe_load(path)
    if not isinstance(obj, np.ndarray):
        raise CorruptPickleError(f"{path}: holds a {type(obj).__name__}, expected a numpy array")
    if obj.dtype.kind not in "biuf":
        raise CorruptPickleError(f"{path}: array of dtype {obj.dtype}, expected a numeric array")
    return obj
