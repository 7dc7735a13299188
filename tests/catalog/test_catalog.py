"""The shipped CY101 catalog, behavior/category names and the 5 object folds."""

from __future__ import annotations

import dataclasses
import json
from importlib import resources
from pathlib import Path

import pytest
import yaml

from mosaic.catalog import (
    BEHAVIORS,
    INTERACTIVE_BEHAVIORS,
    N_FOLDS,
    PROPERTY_TYPES,
    Catalog,
    SplitError,
    behavior_display,
    check_behavior,
    get_fold,
    kfold_splits,
    load_catalog,
    load_catalog_from,
    make_folds,
    n_folds,
    resolve_behaviors,
    resolve_folds,
)
from mosaic.catalog import names as cy101_names

SHIPPED = resources.files("mosaic.catalog") / "resources"


def _shipped_json(name: str) -> dict:
    return json.loads((SHIPPED / name).read_text())


# ---- catalog
# ------------------------------------------------------------------------------------------------


def test_catalog_has_100_objects_in_20_categories_of_5() -> None:
    cat = load_catalog()
    assert len(cat.names) == 100
    assert len(cat.categories) == 20
    for c in cat.categories:
        assert len(cat.objects_of(c)) == 5


def test_category_is_the_prefix_of_the_object_name() -> None:
    cat = load_catalog()
    for name in cat.names:
        info = cat.get(name)
        assert name.startswith(info.category + "_"), name
        assert cat.category_of(name) == info.category
    # the longest matching category wins: 'smallstuffedanimal' objects are not 'stuffed...' or
    # 'small...'
    assert cat.category_of("smallstuffedanimal_otter") == "smallstuffedanimal"
    assert cat.category_of("eggcoloringcup_blue") == "eggcoloringcup"
    assert cat.category_of("egg_cardboard") == "egg"
    assert cat.category_of("metal_flower_cylinder") == "metal"


def test_catalog_works_without_a_data_directory(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("MOSAIC_DATA", str(tmp_path / "nowhere"))
    monkeypatch.setenv("MOSAIC_CACHE", str(tmp_path / "cache"))
    load_catalog.cache_clear()
    try:
        cat = load_catalog()
        assert len(cat.names) == 100
    finally:
        load_catalog.cache_clear()


def test_catalog_matches_the_object_list_of_the_real_data(real_data: Path) -> None:
    listed = [ln.strip() for ln in (real_data / "objects.txt").read_text().splitlines() if ln.strip()]
    assert sorted(set(listed) - {"no_object"}) == load_catalog().names


def test_properties_and_synonyms_come_from_the_shipped_json() -> None:
    props = _shipped_json("properties.json")
    syns = _shipped_json("synonyms.json")
    cat = load_catalog()
    assert sorted(props) == cat.names
    for name, entry in props.items():
        info = cat.get(name)
        assert info.category == entry["category"]
        expected = {t: tuple(v) for t, v in entry["properties"].items() if v}
        assert info.properties == expected
        assert info.values == frozenset(v for vs in expected.values() for v in vs)
    for t, by_value in syns.items():
        assert t in PROPERTY_TYPES
        for value, words in by_value.items():
            got = cat.synonyms_of(t, value)
            assert got[0] == value
            assert set(got) == set(words) | {value}
            assert len(got) == len(set(got))


def test_shipped_json_equals_the_copy_beside_the_data(real_data: Path) -> None:
    for name in ("properties.json", "synonyms.json"):
        assert _shipped_json(name) == json.loads((real_data / name).read_text())


def test_some_known_object_properties() -> None:
    cat = load_catalog()
    ball = cat.get("ball_base")
    assert ball.category == "ball"
    assert ball.properties["Color"] == ("green",)
    assert ball.has("round") and not ball.has("heavy")
    assert cat.type_of("round") == "Shape"
    assert cat.type_of("heavy") == "Weight"
    assert "varicoloured" in cat.synonyms_of("Color", "multicolored")
    # a value without curated synonyms is its own only word
    assert cat.synonyms_of("Color", "no-such-colour") == ("no-such-colour",)
    # "hard" is a Hardness value and also a synonym of Weight/heavy
    assert "hard" in cat.synonyms_of("Weight", "heavy")
    assert cat.type_of("hard") == "Hardness"


def test_property_values_belong_to_one_type_only() -> None:
    cat = load_catalog()
    seen: dict[str, str] = {}
    for t in PROPERTY_TYPES:
        for v in cat.all_values(t):
            assert seen.setdefault(v, t) == t, f"{v} is both {seen[v]} and {t}"
    assert sorted(seen) == cat.all_values()


def test_category_index_is_the_alphabetical_position() -> None:
    cat = load_catalog()
    assert cat.categories == sorted(cat.categories)
    for name in cat.names:
        assert cat.categories[cat.category_index(name)] == cat.category_of(name)


def test_unknown_object_is_a_clear_error() -> None:
    cat = load_catalog()
    with pytest.raises(KeyError, match="unknown object 'ball_nope'"):
        cat.get("ball_nope")
    with pytest.raises(KeyError, match="unknown object"):
        cat.category_of("no_object")
    with pytest.raises(KeyError, match="unknown property value 'sparkly'"):
        cat.type_of("sparkly")


def _write_catalog(tmp_path: Path, properties: dict, synonyms: dict | None = None) -> tuple[Path, Path]:
    p, s = tmp_path / "properties.json", tmp_path / "synonyms.json"
    p.write_text(json.dumps(properties))
    s.write_text(json.dumps(synonyms or {}))
    return p, s


def test_load_catalog_from_own_files(tmp_path: Path) -> None:
    props = {
        "zeta_b": {"category": "zeta", "properties": {"Color": ["red"], "Size": []}},
        "alpha_a": {"category": "alpha", "properties": {"Shape": ["round"]}},
    }
    cat = load_catalog_from(*_write_catalog(tmp_path, props, {"Color": {"red": ["crimson"]}}))
    assert cat.names == ["alpha_a", "zeta_b"]
    assert cat.categories == ["alpha", "zeta"]
    assert cat.get("zeta_b").properties == {"Color": ("red",)}  # empty types are left out
    assert cat.synonyms_of("Color", "red") == ("red", "crimson")
    # CY101-shaped: its behaviors and phrases; objects to embed come without folds
    assert cat.behavior_names == list(BEHAVIORS) and cat.category_phrase("timber") == "wooden block"
    assert cat.splits == () and n_folds(cat) == 0
    with pytest.raises(SplitError, match="the cy101 catalog has no folds"):
        make_folds(cat)


def test_load_catalog_from_rejects_unknown_property_types(tmp_path: Path) -> None:
    props = {"alpha_a": {"category": "alpha", "properties": {"Smell": ["sweet"]}}}
    with pytest.raises(ValueError, match="unknown property types.*Smell"):
        load_catalog_from(*_write_catalog(tmp_path, props))


# ---- names
# --------------------------------------------------------------------------------------------------


def test_ten_behaviors_and_nine_interactive() -> None:
    assert len(BEHAVIORS) == 10 and len(set(BEHAVIORS)) == 10
    assert set(BEHAVIORS) == {"look", "crush", "grasp", "hold", "lift_slow", "low_drop", "poke", "push",
                              "shake", "tap"}
    assert INTERACTIVE_BEHAVIORS == tuple(b for b in BEHAVIORS if b != "look")


@pytest.mark.parametrize(("category", "phrase"), [
    ("bigstuffedanimal", "big stuffed animal"),
    ("smallstuffedanimal", "small stuffed animal"),
    ("cannedfood", "canned food"),
    ("eggcoloringcup", "egg coloring cup"),
    ("timber", "wooden block"),
    ("pvc", "pvc pipe"),
    ("weight", "weight container"),
])
def test_category_phrases(category: str, phrase: str) -> None:
    assert load_catalog().category_phrase(category) == phrase
    assert cy101_names.CATEGORY_PHRASES[category] == phrase


def test_other_categories_are_their_own_phrase() -> None:
    special = {"bigstuffedanimal", "smallstuffedanimal", "cannedfood", "eggcoloringcup", "timber", "pvc", "weight"}
    cat = load_catalog()
    others = [c for c in cat.categories if c not in special]
    assert len(others) == 13
    for c in others:
        assert cat.category_phrase(c) == c


def test_category_words_are_the_phrase_then_the_synonyms() -> None:
    cat = load_catalog()
    assert cat.category_synonyms == cy101_names.CATEGORY_SYNONYMS
    assert cat.category_words("timber") == ("wooden block", "wooden block", "block of wood")
    assert cat.category_words("cup") == ("cup", "mug")
    assert cat.category_words("cannedfood") == ("canned food",)


def test_cy101_catalog_carries_its_names() -> None:
    cat = load_catalog()
    assert cat.name == "cy101"
    assert cat.behavior_names == list(BEHAVIORS)
    assert cat.interactive_behaviors == list(INTERACTIVE_BEHAVIORS)
    assert cat.property_types == PROPERTY_TYPES
    assert cat.l5_types == cy101_names.L5_TYPES == tuple(t for t in PROPERTY_TYPES if t != "Reflection")
    assert n_folds(cat) == N_FOLDS == 5


def test_a_catalog_of_its_own_names_nothing_of_cy101s() -> None:
    cat = Catalog.from_json({"name": "toys", "objects": {
        "toy_a": {"category": "toy", "properties": {"Smell": ["sweet"]}}}, "behaviors": {"squeeze": "squeeze"}})
    assert cat.property_types == ("Smell",)  # the types its objects name
    assert cat.behavior_names == ["squeeze"]
    assert cat.interactive_behaviors == ["squeeze"]  # interactive=None: every behavior
    assert cat.category_phrase("toy") == "toy" and cat.category_words("toy") == ("toy",)
    assert cat.l5_types == ("Smell",)
    with pytest.raises(ValueError, match="unknown behavior 'look'; the toys dataset has: squeeze"):
        cat.check_behavior("look")


def test_behavior_display_names() -> None:
    cat = load_catalog()
    shown = {b: behavior_display(b, cat) for b in BEHAVIORS}
    assert shown == {b: cat.behavior_display(b) for b in BEHAVIORS} == cat.behaviors
    assert shown["crush"] == "press"
    assert shown["lift_slow"] == "lift"
    assert shown["low_drop"] == "drop"
    for b in ("look", "grasp", "hold", "poke", "push", "shake", "tap"):
        assert shown[b] == b
    assert len(set(shown.values())) == 10


def test_check_behavior_accepts_file_and_display_names() -> None:
    cat = load_catalog()
    assert check_behavior("tap", cat) == "tap"
    assert check_behavior("press", cat) == "crush"
    assert check_behavior("lift", cat) == "lift_slow"
    assert cat.check_behavior("drop") == "low_drop"


@pytest.mark.parametrize("bad", ["squeeze", "Tap", "", "lift_fast"])
def test_unknown_behavior_is_a_clear_error(bad: str) -> None:
    cat = load_catalog()
    with pytest.raises(ValueError, match=r"unknown behavior .*the cy101 dataset has: look, crush"):
        check_behavior(bad, cat)
    with pytest.raises(ValueError, match="unknown behavior"):
        behavior_display(bad, cat)


def test_names_need_the_catalog() -> None:
    for f in (check_behavior, behavior_display, resolve_behaviors, resolve_folds, get_fold):
        with pytest.raises(TypeError):
            f("tap" if f is not get_fold else 0)
    with pytest.raises(TypeError):
        make_folds()


def test_resolve_behaviors() -> None:
    cat = load_catalog()
    assert resolve_behaviors(None, cat) == list(BEHAVIORS)
    assert resolve_behaviors("all", cat) == list(BEHAVIORS)
    assert resolve_behaviors("interactive", cat) == list(INTERACTIVE_BEHAVIORS)
    assert resolve_behaviors("tap, push", cat) == ["tap", "push"]
    assert resolve_behaviors(["press", "drop"], cat) == ["crush", "low_drop"]
    with pytest.raises(ValueError, match="unknown behavior 'jump'"):
        resolve_behaviors("tap,jump", cat)


def test_resolve_behaviors_against_the_catalog() -> None:
    cy101 = load_catalog()
    assert resolve_behaviors(None, cy101) == list(BEHAVIORS)
    assert resolve_behaviors("all", cy101) == list(BEHAVIORS)
    assert resolve_behaviors("interactive", cy101) == list(INTERACTIVE_BEHAVIORS)
    assert resolve_behaviors("tap, push", cy101) == ["tap", "push"]
    assert resolve_behaviors(["press", "drop"], cy101) == ["crush", "low_drop"]
    with pytest.raises(ValueError, match="unknown behavior 'jump'"):
        resolve_behaviors("tap,jump", cy101)
    other = dataclasses.replace(cy101, behaviors={"squeeze": "squeeze", "look": "look"}, interactive=("squeeze",),
                                name="robot")
    assert resolve_behaviors(None, other) == ["squeeze", "look"]
    assert resolve_behaviors("interactive", other) == ["squeeze"]
    with pytest.raises(ValueError, match="unknown behavior 'tap'; the robot dataset has: squeeze, look"):
        resolve_behaviors("tap", other)


# ---- folds
# --------------------------------------------------------------------------------------------------


def test_make_folds_equals_the_published_splits(real_data: Path) -> None:
    published = yaml.safe_load((real_data / "objects_splits.yaml").read_text())
    folds = make_folds(load_catalog())
    assert len(folds) == N_FOLDS == len(published) == 5
    for fold in folds:
        ref = published[f"fold_{fold.index}"]
        assert sorted(fold.test) == sorted(ref["test"])
        assert sorted(fold.train) == sorted(ref["train"])
        assert list(fold.test) == sorted(fold.test) and list(fold.train) == sorted(fold.train)


def test_fold_rule_kth_object_of_each_category_is_tested() -> None:
    cat = load_catalog()
    folds = make_folds(cat)
    for k, fold in enumerate(folds):
        assert fold.index == k
        assert set(fold.test) == {cat.objects_of(c)[k] for c in cat.categories}
        assert len(fold.test) == 20 and len(fold.train) == 80
        assert not set(fold.test) & set(fold.train)
        assert set(fold.test) | set(fold.train) == set(cat.names)
        assert sorted(cat.category_of(o) for o in fold.test) == cat.categories
    # every object is tested in exactly one fold
    tested = [o for f in folds for o in f.test]
    assert sorted(tested) == cat.names


def test_get_fold_and_out_of_range() -> None:
    cat = load_catalog()
    assert get_fold(3, cat) == make_folds(cat)[3]
    for bad in (-1, 5):
        with pytest.raises(ValueError, match="out of range 0..4"):
            get_fold(bad, cat)


def test_kfold_needs_k_objects_per_category() -> None:
    props = {f"alpha_{i}": {"category": "alpha", "properties": {"Color": ["red"]}} for i in range(4)}
    cat = Catalog.from_json({"objects": props})
    with pytest.raises(SplitError, match=r"5 folds by object within category need 5 objects per category; "
                                         r"too few: alpha \(4\)"):
        kfold_splits(cat, 5)
    folds = make_folds(dataclasses.replace(cat, splits=kfold_splits(cat, 4)))
    assert [f.test for f in folds] == [(f"alpha_{i}",) for i in range(4)]
    assert kfold_splits(cat) == kfold_splits(cat, 4)  # k defaults to the smallest category's count


def test_a_catalog_without_splits_has_no_folds() -> None:
    props = {f"alpha_{i}": {"category": "alpha", "properties": {"Color": ["red"]}} for i in range(5)}
    cat = Catalog.from_json({"name": "toys", "objects": props})
    assert n_folds(cat) == 0
    with pytest.raises(SplitError, match="the toys catalog has no folds"):
        make_folds(cat)
    with pytest.raises(SplitError, match="the toys catalog has no folds"):
        get_fold(0, cat)
    assert resolve_folds(None, cat) == []


def test_resolve_folds() -> None:
    cat = load_catalog()
    assert resolve_folds(None, cat) == [0, 1, 2, 3, 4]
    assert resolve_folds("all", cat) == [0, 1, 2, 3, 4]
    assert resolve_folds("0,2", cat) == [0, 2]
    assert resolve_folds([4], cat) == [4]
    with pytest.raises(ValueError, match=r"fold 5 out of range 0..4 \(the cy101 dataset has 5 folds\)"):
        resolve_folds("1,5", cat)


def test_resolve_folds_against_the_catalog() -> None:
    cy101 = load_catalog()
    assert resolve_folds(None, cy101) == [0, 1, 2, 3, 4]
    assert resolve_folds("all", cy101) == [0, 1, 2, 3, 4]
    assert resolve_folds("0,2", cy101) == [0, 2]
    assert resolve_folds([4], cy101) == [4]
    with pytest.raises(ValueError, match="fold 5 out of range"):
        resolve_folds("1,5", cy101)
    three = dataclasses.replace(cy101, splits=kfold_splits(cy101, 3))
    assert resolve_folds(None, three) == [0, 1, 2]
    with pytest.raises(ValueError, match="fold 3 out of range 0..2"):
        resolve_folds([3], three)
