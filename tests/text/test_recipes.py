"""Description recipes: registered, deterministic, and (factored) naming only catalog values, never
behaviors."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mosaic.catalog import BEHAVIORS, behavior_display, load_catalog
from mosaic.registry import DESCRIPTION_RECIPES, RegistryError
from mosaic.text.descriptions import describe
from mosaic.text.recipes import PAIR_TEMPLATES, VALUE_TEMPLATES, get_recipe
from mosaic.training.text_targets import description_bank

CATALOG = load_catalog()
OBJECTS = CATALOG.names[::17]  # a few objects of different categories
FACTORED = ["factored", "factored-cat2", "factored-cat3", "factored-full"]


def test_the_paper_recipe_is_todays_describe() -> None:
    assert get_recipe("paper") is describe
    with pytest.raises(RegistryError, match="unknown description recipe 'nope'; known: factored"):
        get_recipe("nope")


@pytest.mark.parametrize("name", FACTORED + ["paper"])
def test_recipes_are_deterministic(name: str) -> None:
    r = DESCRIPTION_RECIPES.get(name)
    for o in OBJECTS:
        a = r(o, "tap", 20, 3, catalog=CATALOG)
        assert a == r(o, "tap", 20, 3, catalog=CATALOG) and 0 < len(a) <= 20
    if name != "paper":
        assert r(OBJECTS[0], "tap", 20, 0, catalog=CATALOG) != r(OBJECTS[0], "tap", 20, 1, catalog=CATALOG)
        assert len(r(OBJECTS[0], "tap", 20, 0, catalog=CATALOG)) == 20  # repeats allowed: always n


def _words(obj: str) -> set[str]:
    info = CATALOG.get(obj)
    out = set(CATALOG.category_words(info.category))
    return out | {w for t, vals in info.properties.items() for v in vals for w in CATALOG.synonyms_of(t, v)}


@pytest.mark.parametrize("name", FACTORED)
def test_factored_names_catalog_values_only_and_no_behavior(name: str) -> None:
    r = DESCRIPTION_RECIPES.get(name)
    behavior_words = {w for b in BEHAVIORS for w in re.split(r"[ _]", behavior_display(b, CATALOG)) if len(w) > 3}
    for o in OBJECTS:
        own = _words(o)
        for b in ("tap", "look", "lift_slow"):
            for text in r(o, b, 30, 0, catalog=CATALOG):
                assert not behavior_words & set(text.split()), text
                assert "action" not in text and "Performing" not in text
                # every text is a category unit, a value / pair unit or (full) the whole object: its
                # words all come from the object's own catalog entry
                body = re.sub(r"^(an object that is |an? )", "", text).removesuffix(" object")
                parts = re.split(r", | and | that is ", body)
                assert all(p in own for p in parts), (text, parts)


def test_category_weight_gives_the_category_more_units() -> None:
    o = CATALOG.names[0]
    phrase = CATALOG.category_phrase(CATALOG.get(o).category)
    cat = {f"a {phrase}", f"an {phrase}"}
    cat |= {f"a {c}" for c in CATALOG.category_synonyms.get(CATALOG.get(o).category, ())}
    n1 = sum(t in cat for t in DESCRIPTION_RECIPES.get("factored")(o, "tap", 200, 0, catalog=CATALOG))
    n2 = sum(t in cat for t in DESCRIPTION_RECIPES.get("factored-cat2")(o, "tap", 200, 0, catalog=CATALOG))
    assert n2 > 1.5 * n1 > 0
    assert VALUE_TEMPLATES and PAIR_TEMPLATES


class _Encoder:
    """Texts -> deterministic unit vectors (no model)."""

    dim = 8

    def encode(self, texts: list[str]) -> np.ndarray:
        v = np.array([np.random.default_rng(sum(map(ord, t))).normal(size=8) for t in texts], np.float32)
        return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_description_bank_uses_the_recipe() -> None:
    objects = CATALOG.names[:3]
    paper = description_bank(_Encoder(), objects, ["tap"], 4, 0, catalog=CATALOG, recipe="paper")["tap"]
    fac = description_bank(_Encoder(), objects, ["tap"], 4, 0, catalog=CATALOG, recipe="factored-cat2")["tap"]
    assert paper.shape == fac.shape == (3, 4, 8)
    expect = _Encoder().encode(DESCRIPTION_RECIPES.get("factored-cat2")(objects[1], "tap", 4, 0, catalog=CATALOG))
    np.testing.assert_allclose(fac[1], expect)
    assert not np.allclose(paper, fac)


@pytest.mark.parametrize("name", FACTORED + ["paper"])
def test_recipes_need_the_catalog(name: str) -> None:
    r = DESCRIPTION_RECIPES.get(name)
    with pytest.raises(TypeError):
        r(OBJECTS[0], "tap", 5, 0)
    with pytest.raises(TypeError):
        r(OBJECTS[0], "tap", 5, 0, CATALOG)  # keyword-only
    with pytest.raises(TypeError):
        description_bank(_Encoder(), OBJECTS[:1], ["tap"], 4, 0, CATALOG)
