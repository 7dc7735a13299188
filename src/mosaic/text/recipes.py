"""Description recipes: the texts an object's training targets are made of
(``mosaic.registry.DESCRIPTION_RECIPES``).

A recipe is ``recipe(obj, behavior, n, seed, catalog=catalog) -> list[str]``: up to ``n`` texts for
one (object, behavior), the same for the same seed. Training pairs each sample with one of them at
random, so a model that fits perfectly outputs (about) the normalised mean of their embeddings: the
fetch *text reference* (``mosaic.tasks.fetch``). Recipes only ever use the catalog (category, property
values, their synonyms), never fetch commands.

* ``paper`` (``mosaic.text.descriptions.describe``): "Performing <behavior> action on a <category>
  with properties: v1, v2, ...". Behavior and category sit in every target, so targets that differ
  in one property are nearly the same vector, and a command that names only properties is far from
  all of them.
* ``factored``: one short text per *unit*, the category ("a ball") or one property value ("an object
  that is hard", value or a synonym), a quarter of the value units phrased as a pair of the object's
  values ("an object that is hard and round"). No behavior name. Units are drawn round-robin in
  shuffled cycles, so each weighs about the same in the object's mean target.
* ``factored-cat2`` / ``factored-cat3``: the category unit twice / three times per cycle (the
  default: ``factored-cat2``, the best fetch / category compromise measured).
* ``factored-full``: ``factored-cat2`` plus a whole-object unit "a ball that is green, hard, round"
  per cycle.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from functools import partial

from mosaic.catalog import Catalog
from mosaic.text.descriptions import article, stable_seed

Recipe = Callable[..., list[str]]  # (obj, behavior, n, seed, *, catalog) -> texts

#: How a single value / a pair of values / the category is put into words in a ``factored`` target.
VALUE_TEMPLATES = ("an object that is {w}", "{a} {w} object")
PAIR_TEMPLATES = ("an object that is {w1} and {w2}",)
CATEGORY_TEMPLATES = ("{a} {c}",)


def describe_factored(obj: str, behavior: str, n: int = 20, seed: int = 0, *, catalog: Catalog,
                      pair_prob: float = 0.25, synonym_prob: float = 0.5, category_weight: int = 1,
                      full_unit: bool = False) -> list[str]:
    """``n`` texts (repeats allowed), each naming one unit of ``obj``: its category or one property
    value.

    The behavior is not named (what a behavior perceives is the object's properties, and commands
    never name one); it only seeds the draw. With probability ``pair_prob`` a value unit is phrased
    together with a second value of the object, counting as the first value's unit. The category
    unit appears ``category_weight`` times per cycle; ``full_unit`` adds one unit naming the
    category with all values. """
    info = catalog.get(obj)
    rng = random.Random(stable_seed("factored", seed, obj, behavior))
    pairs = [(t, v) for t, vals in info.properties.items() for v in vals]

    def say(t: str, v: str) -> str:
        return rng.choice(catalog.synonyms_of(t, v)) if rng.random() < synonym_prob else v

    def category() -> str:
        c = rng.choice(catalog.category_words(info.category))
        return rng.choice(CATEGORY_TEMPLATES).format(a=article(c), c=c)

    def value(i: int) -> str:
        t, v = pairs[i]
        others = [p for j, p in enumerate(pairs) if j != i]
        if others and rng.random() < pair_prob:
            w1, w2 = say(t, v), say(*rng.choice(others))
            if w1 != w2:
                return rng.choice(PAIR_TEMPLATES).format(w1=w1, w2=w2)
        w = say(t, v)
        return rng.choice(VALUE_TEMPLATES).format(w=w, a=article(w))

    def full() -> str:
        c = catalog.category_phrase(info.category)
        words = list(dict.fromkeys(say(t, v) for t, v in rng.sample(pairs, len(pairs))))
        return f"{article(c)} {c} that is {', '.join(words)}" if words else f"{article(c)} {c}"

    units: list[Callable[[], str]] = [category] * category_weight + [partial(value, i) for i in range(len(pairs))]
    if full_unit:
        units.append(full)
    out: list[str] = []
    while len(out) < n:
        order = list(range(len(units)))
        rng.shuffle(order)
        out += [units[u]() for u in order]
    return out[:n]


describe_factored_cat2 = partial(describe_factored, category_weight=2)
describe_factored_cat3 = partial(describe_factored, category_weight=3)
describe_factored_full = partial(describe_factored, category_weight=2, full_unit=True)


def get_recipe(name: str) -> Recipe:
    """The registered recipe ``name`` (an unknown name is an error listing the known ones)."""
    from mosaic.registry import DESCRIPTION_RECIPES

    return DESCRIPTION_RECIPES.get(name)


def object_texts(obj: str, behavior: str, n: int, seed: int, catalog: Catalog, recipe: Recipe) -> list[str]:
    """An object's training texts under ``behavior``: its own descriptions where the catalog has them (a
    dataset's ``text.txt``), else ``recipe``'s (up to ``n``)."""
    return list(catalog.descriptions.get(obj, ())) or recipe(obj, behavior, n, seed, catalog=catalog)
