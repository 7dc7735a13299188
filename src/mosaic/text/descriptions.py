"""Object-property descriptions for contrastive training (the paper's recipe)."""

from __future__ import annotations

import random
import zlib

from mosaic.catalog import Catalog


def article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def type_phrase(prop_type: str) -> str:
    """``Object_state`` -> ``object state``."""
    return prop_type.replace("_", " ").lower()


def stable_seed(*parts: object) -> int:
    """A seed from names and numbers that is the same in every process (unlike ``hash``)."""
    return zlib.crc32("\x1f".join(map(str, parts)).encode())


def describe(
    obj: str,
    behavior: str,
    n: int = 100,
    seed: int = 0,
    *,
    catalog: Catalog,
    synonym_prob: float = 0.5,
    type_prefix_prob: float = 0.25,
    max_tries: int = 50,
) -> list[str]:
    """Up to ``n`` unique descriptions of ``obj`` under ``behavior``, the same for the same seed.

    Each is "Performing <behavior> action on a <category> with properties: v1, v2, ..." with a
    random non-empty subset of the object's values, each possibly replaced by a synonym and
    sometimes prefixed by its property type ("material plastic"). Objects with few values give fewer
    than ``n`` unique texts. """
    info = catalog.get(obj)
    behavior = catalog.check_behavior(behavior)
    pairs = [(t, v) for t, vals in info.properties.items() for v in vals]
    cat = catalog.category_phrase(info.category)
    head = f"Performing {catalog.behavior_display(behavior)} action on {article(cat)} {cat}"
    if not pairs:
        return [head]
    rng = random.Random(stable_seed(seed, obj, behavior))
    out: dict[str, None] = {}
    misses = 0
    while len(out) < n and misses < max_tries * n:
        k = rng.randint(1, len(pairs))
        chosen = rng.sample(pairs, k)
        words = []
        for t, v in chosen:
            w = rng.choice(catalog.synonyms_of(t, v)) if rng.random() < synonym_prob else v
            if rng.random() < type_prefix_prob:
                w = f"{type_phrase(t)} {w}"
            words.append(w)
        text = f"{head} with properties: {', '.join(words)}"
        # two values may share a synonym (soft/squishy -> "cushy"): a word is never listed twice
        if text in out or len(set(words)) < len(words):
            misses += 1
        else:
            out[text] = None
    return list(out)
