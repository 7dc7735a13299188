"""The published numbers of the MOSAIC paper's Table I (category recognition) and Table II (fetch
object task).

The numbers live once, as data, in ``published.json`` beside this module; these accessors read them.
Behaviors are keyed by their file names (``crush``, ``lift_slow``, ``low_drop``) plus ``all``; fetch
levels by ``L1``..``L4`` and ``L5/<PropertyType>``. A value the paper does not report is ``None``.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

#: Methods of Table I, by key.
CATEGORY_METHODS: tuple[str, ...] = ("sinapov2014", "tatiya2019", "mosaic-w/o-sa", "mosaic")
#: Property types of Table II's level 5 rows.
FETCH_L5_TYPES: tuple[str, ...] = (
    "Color", "Deformability", "Hardness", "Material", "Object_state", "Shape", "Size", "Transparency", "Usage",
    "Weight",
)
#: Levels of Table II, in table order.
FETCH_LEVELS: tuple[str, ...] = ("L1", "L2", "L3", "L4") + tuple(f"L5/{t}" for t in FETCH_L5_TYPES)

#: Property types the report colours the paper's dataset's latent maps by (beside the category).
LATENT_MAP_TYPES: tuple[str, ...] = ("Material", "Deformability", "Hardness")
#: The behavior the report maps the paper's dataset's latent space of, where a run trained it.
LATENT_MAP_BEHAVIOR = "push"

MeanStd = tuple[float, float | None]


@lru_cache(maxsize=1)
def _document() -> dict[str, Any]:
    return json.loads(resources.files("mosaic.baselines").joinpath("published.json").read_text())


def published_source() -> str:
    """The citation the numbers are taken from."""
    return str(_document()["source"])


def published_category() -> dict[str, dict[str, MeanStd | None]]:
    """Table I: ``{method: {behavior: (mean, std or None)}}``; ``None`` for a cell the paper leaves
    empty."""
    out: dict[str, dict[str, MeanStd | None]] = {}
    for method, cells in _document()["category"]["values"].items():
        out[method] = {
            b: None if c["mean"] is None else (float(c["mean"]), None if c["std"] is None else float(c["std"]))
            for b, c in cells.items()
        }
    return out


def published_behaviors() -> list[str]:
    """Table I's behavior rows in the paper's order (without ``all``)."""
    return [b for b in _document()["category"]["values"]["mosaic"] if b != "all"]


def published_category_mean(method: str, behavior: str) -> float | None:
    """One Table I mean (``None`` when not published); unknown method or behavior raises
    KeyError."""
    table = published_category()
    if method not in table:
        raise KeyError(f"unknown method {method!r}; published: {', '.join(table)}")
    if behavior not in table[method]:
        raise KeyError(f"no published {method} entry for behavior {behavior!r}")
    cell = table[method][behavior]
    return None if cell is None else cell[0]


def published_fetch() -> dict[tuple[str, str], dict[str, float | None]]:
    """Table II: ``{(condition, method): {level: percent}}`` with condition ``look`` or
    ``interactive``."""
    out: dict[tuple[str, str], dict[str, float | None]] = {}
    for condition, methods in _document()["fetch"]["values"].items():
        for method, levels in methods.items():
            out[(condition, method)] = {lvl: None if v is None else float(v) for lvl, v in levels.items()}
    return out
