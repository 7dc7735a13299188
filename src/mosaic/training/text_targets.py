"""Frozen text targets: description embeddings per (object, behavior), computed once through the
cache."""

from __future__ import annotations

import numpy as np

from mosaic.catalog import Catalog
from mosaic.text.encoders import CachedTextEncoder
from mosaic.text.recipes import get_recipe, object_texts


def description_bank(
    encoder: CachedTextEncoder, objects: list[str], behaviors: list[str], n: int, seed: int = 0, *,
    catalog: Catalog, recipe: str = "paper",
) -> dict[str, np.ndarray]:
    """``{behavior: (n_objects, n, dim)}`` embeddings of ``recipe``'s texts
    (``mosaic.registry.DESCRIPTION_RECIPES``), or of an object's own descriptions where the catalog
    has them (a dataset's ``text.txt``); objects with fewer unique texts repeat them."""
    describe = get_recipe(recipe)
    texts: dict[tuple[str, str], list[str]] = {}
    for b in behaviors:
        for o in objects:
            ts = object_texts(o, b, n, seed, catalog, describe)
            texts[(b, o)] = [ts[i % len(ts)] for i in range(n)]
    flat = [t for ts in texts.values() for t in ts]
    emb = encoder.encode(flat).reshape(len(behaviors), len(objects), n, -1)
    return {b: emb[i] for i, b in enumerate(behaviors)}
