"""The one safe-name rule for every name that comes from data (behavior, object, modality, category,
method).

Such names become file and folder names (``<root>/<behavior>/<object>/trial_<k>.npz``,
``RUN/methods/<method>/fold<k>/<behavior>.npz``, a model folder's ``<behavior>/``), so a name is
safe when it is a non-empty string of at most :data:`MAX_LENGTH` characters, holds no path separator
(``/``, ``\\``) and no control character, is not ``.`` or ``..``, and has no leading or trailing
whitespace. This module imports nothing of mosaic: every reader may use it. """

from __future__ import annotations

import unicodedata

#: the longest name accepted (file systems allow 255 bytes per component; a name gets suffixes such
#: as ``.safetensors`` and may be UTF-8 of several bytes per character)
MAX_LENGTH = 100


class UnsafeNameError(ValueError):
    """A name from data that cannot be a file name; the message names where it was read, the kind
    and the name."""


def name_problem(name: object) -> str | None:
    """Why ``name`` is not a safe name, or None: the one rule (see the module's docstring)."""
    if not isinstance(name, str) or not name:
        return "a name must be a non-empty string"
    if len(name) > MAX_LENGTH:
        return f"longer than {MAX_LENGTH} characters ({len(name)})"
    if "/" in name or "\\" in name:
        return "holds a path separator (/ or \\)"
    if name in (".", ".."):
        return "is . or .."
    if any(unicodedata.category(c) == "Cc" for c in name):
        return "holds a control character"
    if name != name.strip():
        return "has leading or trailing whitespace"
    return None


def check_name(kind: str, name: object, where: str) -> str:
    """``name`` when it is safe; else an :class:`UnsafeNameError` naming ``where`` (a file and a
    field), the ``kind`` (behavior, object, ...) and the name."""
    why = name_problem(name)
    if why:
        raise UnsafeNameError(f"{where}: unsafe {kind} name {name!r:.120} ({why}); names become file names: no "
                              f"/ or \\, not . or .., no control characters or surrounding spaces, at most "
                              f"{MAX_LENGTH} characters")
    return name
