"""Object-property descriptions: unique, seeded, and made only of the object's own values and
synonyms."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from mosaic.catalog import BEHAVIORS, Catalog, behavior_display, load_catalog, load_catalog_from
from mosaic.text.descriptions import article, describe, stable_seed, type_phrase

CATALOG = load_catalog()

_HEAD = re.compile(r"^Performing (?P<behavior>.+) action on (?P<art>an?) (?P<cat>.+?) with properties: (?P<words>.+)$")


def _readings(catalog: Catalog, obj: str, word: str) -> set[tuple[str, str]]:
    """The object's (type, value) pairs ``word`` can stand for: a value, a synonym, or either
    type-prefixed."""
    out = set()
    for t, vals in catalog.get(obj).properties.items():
        for v in vals:
            for s in catalog.synonyms_of(t, v):
                if word in (s, f"{type_phrase(t)} {s}"):
                    out.add((t, v))
    return out


def _assignable(options: list[set[tuple[str, str]]]) -> bool:
    """Whether every word can stand for a different (type, value) pair (a small bipartite
    matching)."""
    def place(i: int, used: frozenset) -> bool:
        return i == len(options) or any(place(i + 1, used | {p}) for p in options[i] - used)
    return place(0, frozenset())


def _check(catalog: Catalog, obj: str, behavior: str, text: str) -> list[str]:
    m = _HEAD.match(text)
    assert m, text
    cat = catalog.category_phrase(catalog.category_of(obj))
    assert m["behavior"] == behavior_display(behavior, catalog)
    assert m["cat"] == cat and m["art"] == article(cat)
    words = m["words"].split(", ")
    assert words and all(words), text
    assert len(set(words)) == len(words), f"a word twice: {text}"
    options = [_readings(catalog, obj, w) for w in words]
    assert all(options), f"{text}: {[w for w, o in zip(words, options, strict=True) if not o]} not of {obj}"
    assert _assignable(options), text
    assert len(words) <= len(catalog.get(obj).values)
    return words


def test_the_paper_example() -> None:
    catalog = load_catalog()
    texts = describe("ball_yellow_purple", "tap", n=200, seed=0, catalog=CATALOG)
    for t in texts:
        assert t.startswith("Performing tap action on a ball with properties: ")
        _check(catalog, "ball_yellow_purple", "tap", t)
    info = catalog.get("ball_yellow_purple")
    example = "Performing tap action on a ball with properties: " + ", ".join(sorted(info.values)[:4])
    _check(catalog, "ball_yellow_purple", "tap", example)  # the checker accepts a well-formed text


def test_every_object_gives_n_unique_valid_texts() -> None:
    catalog = load_catalog()
    for i, obj in enumerate(catalog.names):
        b = BEHAVIORS[i % len(BEHAVIORS)]  # every behavior, over the objects
        texts = describe(obj, b, n=100, seed=3, catalog=CATALOG)
        assert len(texts) == 100, (obj, b)
        assert len(set(texts)) == 100
        for t in texts:
            _check(catalog, obj, b, t)


def test_behavior_changes_only_the_head_and_the_draw() -> None:
    catalog = load_catalog()
    for b in BEHAVIORS:
        texts = describe("weight_3", b, n=20, seed=0, catalog=CATALOG)
        assert len(texts) == 20
        for t in texts:
            _check(catalog, "weight_3", b, t)
            shown = behavior_display(b, catalog)
            assert t.startswith(f"Performing {shown} action on a weight container with properties: ")


def test_category_phrase_and_display_name_in_the_text() -> None:
    assert describe("bigstuffedanimal_bear", "crush", n=1, catalog=CATALOG)[0].startswith(
        "Performing press action on a big stuffed animal with properties: ")
    assert describe("eggcoloringcup_blue", "lift_slow", n=1, catalog=CATALOG)[0].startswith(
        "Performing lift action on an egg coloring cup with properties: ")
    assert describe("timber_square", "low_drop", n=1, catalog=CATALOG)[0].startswith(
        "Performing drop action on a wooden block with properties: ")
    assert describe("cannedfood_chili", "press", n=1, catalog=CATALOG)[0].startswith(
        "Performing press action on a canned food with properties: ")


def test_same_seed_same_texts_other_seed_other_texts() -> None:
    a = describe("cup_blue", "shake", n=50, seed=7, catalog=CATALOG)
    assert a == describe("cup_blue", "shake", n=50, seed=7, catalog=CATALOG)
    b = describe("cup_blue", "shake", n=50, seed=8, catalog=CATALOG)
    assert a != b and set(a) != set(b)
    # the seed also covers the object and the behavior
    tap = describe("cup_blue", "tap", n=50, seed=7, catalog=CATALOG)
    assert [t.split(": ")[1] for t in tap] != [t.split(": ")[1] for t in a]


def test_seed_is_stable_across_processes() -> None:
    import subprocess
    import sys

    code = ("from mosaic.catalog import load_catalog; from mosaic.text.descriptions import describe; "
            "print(describe('pvc_1', 'poke', n=5, seed=2, catalog=load_catalog()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONHASHSEED": "123", "PATH": ""}).stdout
    assert out.strip() == str(describe("pvc_1", "poke", n=5, seed=2, catalog=CATALOG))
    assert stable_seed("a", 1) == stable_seed("a", 1) != stable_seed("a", 2)


def test_synonyms_and_type_prefixes_are_used() -> None:
    catalog = load_catalog()
    texts = describe("ball_base", "tap", n=100, seed=0, catalog=CATALOG)
    words = [w for t in texts for w in _check(catalog, "ball_base", "tap", t)]
    values = catalog.get("ball_base").values
    assert any(w not in values and " " not in w for w in words)  # a plain synonym
    assert any(w.startswith("hardness ") or w.startswith("shape ") for w in words)  # a type prefix
    assert any(w in values for w in words)  # a plain value
    n_values = {len(t.split(": ")[1].split(", ")) for t in texts}
    assert min(n_values) == 1 and max(n_values) >= 5  # subsets of every size


def test_object_state_prefix_is_words() -> None:
    catalog = load_catalog()
    obj = next(o for o in catalog.names if "Object_state" in catalog.get(o).properties)
    words = [w for t in describe(obj, "look", n=300, seed=1, catalog=CATALOG) for w in t.split(": ")[1].split(", ")]
    assert any(w.startswith("object state ") for w in words)
    assert type_phrase("Object_state") == "object state"


def test_no_word_twice_when_two_values_share_a_synonym(tmp_path: Path) -> None:
    props = {"toy_a": {"category": "toy", "properties": {"Hardness": ["soft", "squishy"]}}}
    syns = {"Hardness": {"soft": ["cushy"], "squishy": ["cushy"]}}
    (tmp_path / "p.json").write_text(json.dumps(props))
    (tmp_path / "s.json").write_text(json.dumps(syns))
    cat = load_catalog_from(tmp_path / "p.json", tmp_path / "s.json")
    texts = describe("toy_a", "tap", n=100, seed=0, catalog=cat, type_prefix_prob=0.0)
    assert texts
    for t in texts:
        words = t.split(": ")[1].split(", ")
        assert len(set(words)) == len(words), t
    # only these exist: 3 single words, and the pairs without "cushy, cushy" in either order
    assert len(texts) == 3 + 6


def test_fewer_than_n_when_the_object_has_few_values(tmp_path: Path) -> None:
    props = {"toy_a": {"category": "toy", "properties": {"Color": ["red"]}}}
    (tmp_path / "p.json").write_text(json.dumps(props))
    (tmp_path / "s.json").write_text("{}")
    cat = load_catalog_from(tmp_path / "p.json", tmp_path / "s.json")
    texts = describe("toy_a", "tap", n=10, catalog=cat)
    assert sorted(texts) == ["Performing tap action on a toy with properties: color red",
                             "Performing tap action on a toy with properties: red"]


def test_article() -> None:
    assert article("egg coloring cup") == "an"
    assert article("ball") == "a"
    assert article("Apple") == "an"


def test_unknown_object_or_behavior_is_an_error() -> None:
    with pytest.raises(KeyError, match="unknown object 'ball_nope'"):
        describe("ball_nope", "tap", catalog=CATALOG)
    with pytest.raises(ValueError, match="unknown behavior 'squeeze'"):
        describe("ball_base", "squeeze", catalog=CATALOG)


def test_describe_needs_the_catalog() -> None:
    with pytest.raises(TypeError):
        describe("ball_base", "tap", 5, 0)  # the catalog is keyword-only and required
    with pytest.raises(TypeError):
        describe("ball_base", "tap", 5, 0, CATALOG)


def test_the_words_come_from_the_catalog() -> None:
    """A dataset of its own: its behavior phrases and category phrases, nothing of CY101's."""
    cat = Catalog.from_json({"name": "toys", "behaviors": {"squeeze": "squeeze", "crush": "crumple"},
                             "category_phrases": {"plush": "plush toy"},
                             "objects": {"plush_a": {"category": "plush", "properties": {"Color": ["red"]}}}})
    texts = describe("plush_a", "crush", n=10, seed=0, catalog=cat)
    assert sorted(texts) == ["Performing crumple action on a plush toy with properties: color red",
                             "Performing crumple action on a plush toy with properties: red"]
    assert describe("plush_a", "crumple", n=10, seed=0, catalog=cat) == texts  # its display name is accepted
    with pytest.raises(ValueError, match="unknown behavior 'tap'; the toys dataset has: squeeze, crush"):
        describe("plush_a", "tap", catalog=cat)
