"""Fetch commands L1-L5: every rule checked over all 5 folds, and the original MOSAIC file
format."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest
import yaml

from mosaic.catalog import (
    Catalog,
    SplitError,
    get_fold,
    kfold_splits,
    load_catalog,
    load_catalog_from,
)
from mosaic.catalog import names as cy101_names
from mosaic.text.commands import (
    COMMANDS_PER_FOLD,
    VERBS,
    Command,
    CommandError,
    generate_command_set,
    generate_commands,
    level_name,
    load_commands,
    save_commands,
)
from mosaic.text.descriptions import article

CATALOG = load_catalog()
LEVEL_SPECS = [(1, None), (2, None), (3, None), (4, None), *[(5, t) for t in CATALOG.l5_types]]
_VERB = "(?P<verb>fetch|bring|get)"
_L1 = re.compile(rf"^{_VERB} (?P<art>an?) (?P<phrase>.+)$")
_ONE = re.compile(rf"^{_VERB} an object that is (?P<w1>[^,]+?)$")
_TWO = re.compile(rf"^{_VERB} an object that is (?P<w1>.+?) and (?P<w2>.+)$")


def _meanings(catalog: Catalog, obj: str, word: str, prop_type: str | None = None) -> set[str]:
    """The values of ``obj`` (of ``prop_type`` if given) that ``word`` names: the value or one of
    its synonyms."""
    info = catalog.get(obj)
    return {v for t, vals in info.properties.items() if prop_type in (None, t)
            for v in vals if word in catalog.synonyms_of(t, v)}


def _terms(catalog: Catalog, obj: str) -> set[str]:
    return {w for t, vals in catalog.get(obj).properties.items() for v in vals for w in catalog.synonyms_of(t, v)}


def check_command(cmd: Command, level: int, fold: int, prop_type: str | None, catalog: Catalog = CATALOG) -> None:
    """Assert every rule of ``level`` on one command (raises AssertionError naming the broken
    rule)."""
    test = set(get_fold(fold, catalog).test)
    where = f"L{level}/{prop_type} fold {fold}: {cmd}"
    assert cmd.target in test, f"target not a test object: {where}"
    assert all(d in test for d in cmd.distractors), f"distractor not a test object: {where}"
    n_expected = {1: 1, 2: 1, 3: 1, 4: 2, 5: 1}[level]
    assert len(cmd.distractors) == n_expected, where
    cats = [catalog.category_of(o) for o in cmd.candidates]
    assert len(set(cats)) == len(cats), f"categories repeat: {where}"
    assert cmd.sound_behavior is None
    assert len(cmd.distractor_queries) == len(cmd.distractors)
    target = catalog.get(cmd.target)

    if level == 1:
        m = _L1.match(cmd.query)
        assert m, where
        phrases = set(catalog.category_words(target.category))
        assert m["phrase"] in phrases, where
        assert m["art"] == article(m["phrase"]), where
        for d, q in zip(cmd.distractors, cmd.distractor_queries, strict=True):
            d_phrases = set(catalog.category_words(catalog.category_of(d)))
            assert m["phrase"] not in d_phrases, where
            phrase = catalog.category_phrase(catalog.category_of(d))
            assert q == f"{m['verb']} {article(phrase)} {phrase}", where
        return

    if level in (2, 5):
        m = _ONE.match(cmd.query)
        assert m and " and " not in m["w1"], where
        word = m["w1"]
        (d,) = cmd.distractors
        meant = _meanings(catalog, cmd.target, word, prop_type if level == 5 else None)
        assert meant, f"'{word}' names no value of the target: {where}"
        if level == 2:
            ok = [v for v in meant if not catalog.get(d).has(v)]
        else:
            assert catalog.get(d).properties.get(prop_type), f"distractor has no {prop_type}: {where}"
            ok = [v for v in meant if v not in catalog.get(d).properties[prop_type]]
        assert ok, f"the distractor has every value '{word}' names: {where}"
        # and it is not described by the word through another value either ("hard": heavy vs
        # Hardness hard)
        assert word not in _terms(catalog, d), f"the distractor answers '{word}' too: {where}"
    else:
        m = _TWO.match(cmd.query)
        assert m, where
        w1, w2 = m["w1"], m["w2"]
        assert w1 != w2, where
        m1, m2 = _meanings(catalog, cmd.target, w1), _meanings(catalog, cmd.target, w2)
        assert m1 and m2, f"a word names no value of the target: {where}"
        for d in cmd.distractors:
            has = catalog.get(d).has
            assert any(v1 != v2 and has(v1) + has(v2) <= 1 for v1 in m1 for v2 in m2), f"{d} has both: {where}"
            terms = _terms(catalog, d)
            assert not (w1 in terms and w2 in terms), f"{d} answers both words: {where}"
    for dq in cmd.distractor_queries:
        assert dq.startswith(f"{m['verb']} "), where


@pytest.fixture(scope="module")
def all_commands() -> dict[tuple[int, str | None], dict[int, list[Command]]]:
    return {(lv, t): generate_command_set(lv, seed=0, prop_type=t, catalog=CATALOG) for lv, t in LEVEL_SPECS}


def test_every_rule_on_every_fold_and_level(all_commands: dict) -> None:
    assert len(all_commands) == 4 + len(CATALOG.l5_types)
    for (level, prop_type), by_fold in all_commands.items():
        assert sorted(by_fold) == [0, 1, 2, 3, 4]
        for fold, cmds in by_fold.items():
            assert len(cmds) == COMMANDS_PER_FOLD == 20
            keys = [(c.target, c.query, tuple(c.distractors)) for c in cmds]
            assert len(set(keys)) == 20, f"{level_name(level, prop_type)} fold {fold} repeats a command"
            for c in cmds:
                check_command(c, level, fold, prop_type)


def test_rules_hold_for_other_seeds() -> None:
    for seed in (1,):
        for level, prop_type in LEVEL_SPECS:
            for fold in range(5):
                for c in generate_commands(level, fold, seed=seed, prop_type=prop_type, catalog=CATALOG):
                    check_command(c, level, fold, prop_type)


def test_l5_types_are_the_paper_list() -> None:
    assert CATALOG.l5_types == cy101_names.L5_TYPES
    assert "Reflection" not in CATALOG.l5_types and len(CATALOG.l5_types) == 10
    assert {"Weight", "Color", "Material", "Hardness", "Object_state"} <= set(CATALOG.l5_types)


def test_all_verbs_and_varied_targets(all_commands: dict) -> None:
    verbs = set()
    for (level, _), by_fold in all_commands.items():
        targets = set()
        for cmds in by_fold.values():
            for c in cmds:
                verbs.add(c.query.split(" ", 1)[0])
                targets.add(c.target)
        assert len(targets) >= 20, level  # commands spread over many objects
    assert verbs == set(VERBS)


def test_l1_uses_category_synonyms_sometimes(all_commands: dict) -> None:
    phrases = {c.query.split(" ", 2)[2] for cmds in all_commands[(1, None)].values() for c in cmds}
    syns = {s for v in CATALOG.category_synonyms.values() for s in v}
    assert CATALOG.category_synonyms == cy101_names.CATEGORY_SYNONYMS
    assert phrases & syns
    assert phrases - syns


def test_the_checker_catches_broken_commands() -> None:
    """The rule checker above is not vacuous: each of these commands breaks one rule and is
    refused."""
    test = list(get_fold(0, CATALOG).test)
    tgt = "ball_base"
    info = CATALOG.get(tgt)
    others = [o for o in test if CATALOG.category_of(o) != "ball"]
    round_other = next(o for o in others if CATALOG.get(o).has("round"))
    p1, p2, both = next((a, b, o) for a in sorted(info.values) for b in sorted(info.values) if a < b
                        for o in others if CATALOG.get(o).has(a) and CATALOG.get(o).has(b))
    lacks_color = next(o for o in others if not CATALOG.get(o).properties.get("Color"))
    lacks_green = next(o for o in others if not CATALOG.get(o).has("green") and CATALOG.get(o).properties.get("Color"))
    good = [
        (1, None, Command(tgt, "fetch a ball", ["cup_blue"], ["fetch a cup"])),
        (2, None, Command(tgt, "fetch an object that is green", [lacks_green], ["fetch an object that is x"])),
        (5, "Color", Command(tgt, "get an object that is green", [lacks_green], ["get an object that is x"])),
    ]
    for level, t, cmd in good:
        check_command(cmd, level, 0, t)
    bad = [
        (1, None, Command(tgt, "fetch a ball", ["ball_blue"], ["fetch a ball"])),  # not a test object
        (1, None, Command(tgt, "fetch a cup", ["cup_blue"], ["fetch a cup"])),  # not the target's category
        (1, None, Command(tgt, "fetch an ball", ["cup_blue"], ["fetch a cup"])),  # article
        (1, None, Command(tgt, "take a ball", ["cup_blue"], ["take a cup"])),  # verb
        (2, None, Command(tgt, "fetch an object that is heavy", [lacks_green], ["x"])),  # not the target's
        (2, None, Command(tgt, "fetch an object that is round", [round_other], ["x"])),  # the distractor has it
        (3, None, Command(tgt, f"get an object that is {p1} and {p2}", [both], ["get x"])),  # it has both
        (4, None, Command(tgt, f"get an object that is {p1} and {p2}", [lacks_green], ["get x"])),  # 1 of 2
        (5, "Color", Command(tgt, "get an object that is green", [lacks_color], ["get x"])),  # no Color at all
        (5, "Shape", Command(tgt, "get an object that is green", [lacks_green], ["get x"])),  # not a Shape
    ]
    for level, t, cmd in bad:
        with pytest.raises(AssertionError):
            check_command(cmd, level, 0, t)


def test_same_seed_same_file_other_seed_other_file(tmp_path: Path) -> None:
    for level, prop_type in [(2, None), (5, "Weight")]:
        a, b, c = (tmp_path / f"{level}{s}.yaml" for s in "abc")
        save_commands(a, generate_command_set(level, seed=5, prop_type=prop_type, catalog=CATALOG))
        save_commands(b, generate_command_set(level, seed=5, prop_type=prop_type, catalog=CATALOG))
        save_commands(c, generate_command_set(level, seed=6, prop_type=prop_type, catalog=CATALOG))
        assert a.read_bytes() == b.read_bytes()
        assert a.read_bytes() != c.read_bytes()


def test_property_type_only_matters_at_level_5() -> None:
    assert generate_commands(2, 1, prop_type="Weight", catalog=CATALOG) == generate_commands(2, 1, catalog=CATALOG)
    assert (generate_commands(5, 1, prop_type="Weight", catalog=CATALOG)
            != generate_commands(5, 1, prop_type="Color", catalog=CATALOG))


def test_generation_errors() -> None:
    with pytest.raises(CommandError, match="level must be one of"):
        generate_commands(6, 0, catalog=CATALOG)
    with pytest.raises(CommandError, match="level 5 needs a property type"):
        generate_commands(5, 0, catalog=CATALOG)
    with pytest.raises(CommandError, match="level 5 needs a property type"):
        generate_commands(5, 0, prop_type="Smell", catalog=CATALOG)
    with pytest.raises(CommandError, match=r"only \d+ distinct valid L1 commands exist for fold 0 \(asked for 5000\)"):
        generate_commands(1, 0, n=5000, catalog=CATALOG)
    with pytest.raises(ValueError, match="out of range"):
        generate_commands(1, 7, catalog=CATALOG)


def test_commands_need_the_catalog_and_its_folds(tmp_path: Path) -> None:
    with pytest.raises(TypeError):
        generate_commands(1, 0)  # the catalog is keyword-only and required
    with pytest.raises(TypeError):
        generate_command_set(1, 0)
    path = tmp_path / "c.yaml"
    save_commands(path, generate_command_set(1, 0, None, 2, folds=[0], catalog=CATALOG))
    with pytest.raises(TypeError):
        load_commands(path)
    no_splits = Catalog.from_json({"name": "toys", "objects": {
        f"{c}_{i}": {"category": c, "properties": {"Color": [c]}} for c in ("aa", "bb") for i in range(2)}})
    with pytest.raises(SplitError, match="the toys catalog has no folds"):
        generate_commands(1, 0, n=1, catalog=no_splits)
    with pytest.raises(CommandError, match="the toys dataset has no folds to read commands for"):
        load_commands(path, no_splits)


# ---- synonyms shared between values (custom catalogs make the cases certain)
# -----------------------------------


def _catalog(tmp_path: Path, per_category: dict[str, dict], synonyms: dict) -> Catalog:
    props = {f"{c}_{i}": {"category": c, "properties": p} for c, p in per_category.items() for i in range(5)}
    (tmp_path / "p.json").write_text(json.dumps(props))
    (tmp_path / "s.json").write_text(json.dumps(synonyms))
    cat = load_catalog_from(tmp_path / "p.json", tmp_path / "s.json")  # objects without folds
    return dataclasses.replace(cat, splits=kfold_splits(cat, 5))  # fold 0 tests <category>_0 of each category


def test_a_word_the_distractor_also_answers_is_never_the_query(tmp_path: Path) -> None:
    """'hard' names Weight/heavy and the Hardness value hard: never "an object that is hard" vs a
    hard object."""
    cat = _catalog(tmp_path, {"aa": {"Weight": ["heavy"]}, "bb": {"Hardness": ["hard"]}, "cc": {"Color": ["red"]}},
                   {"Weight": {"heavy": ["heavy", "hard"]}})
    cmds = generate_commands(2, 0, n=18, catalog=cat)
    got = {(c.target, c.query.split(" that is ")[1], c.distractors[0]) for c in cmds}
    assert got == {("aa_0", "heavy", "bb_0"), ("aa_0", "heavy", "cc_0"), ("aa_0", "hard", "cc_0"),
                   ("bb_0", "hard", "cc_0"), ("cc_0", "red", "aa_0"), ("cc_0", "red", "bb_0")}
    for c in cmds:
        check_command(c, 2, 0, None, cat)
    with pytest.raises(CommandError, match="only 18 distinct"):
        generate_commands(2, 0, n=19, catalog=cat)


def test_two_values_with_one_synonym_never_say_it_twice(tmp_path: Path) -> None:
    cat = _catalog(tmp_path, {"aa": {"Hardness": ["soft", "squishy"]}, "bb": {"Color": ["red"]},
                              "cc": {"Color": ["blue"]}},
                   {"Hardness": {"soft": ["cushy"], "squishy": ["cushy"]}})
    cmds = generate_commands(3, 0, n=36, catalog=cat)
    for c in cmds:
        check_command(c, 3, 0, None, cat)
        assert "cushy and cushy" not in c.query
    with pytest.raises(CommandError, match="only 36 distinct"):
        generate_commands(3, 0, n=37, catalog=cat)


# ---- the original file format
# -----------------------------------------------------------------------------


def test_round_trip_of_the_original_format(tmp_path: Path, all_commands: dict) -> None:
    for key in [(1, None), (4, None), (5, "Material")]:
        path = tmp_path / f"{level_name(*key).replace('/', '_')}.yaml"
        save_commands(path, all_commands[key])
        assert load_commands(path, CATALOG) == all_commands[key]
        doc = yaml.safe_load(path.read_text())
        assert list(doc) == [f"fold_{k}" for k in range(5)]
        for k, entries in doc.items():
            assert len(entries) == 20
            for e, c in zip(entries, all_commands[key][int(k[5:])], strict=True):
                assert list(e) == ["target_object_name", "target_query", "target_sound_behavior",
                                   "distractor_objects"]
                assert e["target_object_name"] == c.target and e["target_query"] == c.query
                assert e["target_sound_behavior"] is None
                assert [d["distractor_object"] for d in e["distractor_objects"]] == c.distractors
                assert all(set(d) == {"distractor_object", "distractor_object_query"}
                           for d in e["distractor_objects"])


HAND_WRITTEN = """\
fold_0:
- target_object_name: ball_base
  target_query: fetch an object that is green
  target_sound_behavior: null
  distractor_objects:
  - distractor_object: cup_blue
    distractor_object_query: fetch an object that is blue
fold_3:
- target_object_name: weight_4
  target_query: bring an object that is heavy and metal
  target_sound_behavior: shake
  distractor_objects:
  - distractor_object: ball_yellow_purple
    distractor_object_query: bring an object that is yellow
  - distractor_object: noodle_4
"""


def test_read_a_hand_written_original_file(tmp_path: Path) -> None:
    path = tmp_path / "hand.yaml"
    path.write_text(HAND_WRITTEN)
    got = load_commands(path, CATALOG)
    assert sorted(got) == [0, 3]
    (c,) = got[0]
    assert c == Command("ball_base", "fetch an object that is green", ["cup_blue"],
                        ["fetch an object that is blue"], None)
    (c3,) = got[3]
    assert c3.sound_behavior == "shake"
    assert c3.distractors == ["ball_yellow_purple", "noodle_4"]
    assert c3.distractor_queries == ["bring an object that is yellow", ""]
    assert c3.candidates == ["weight_4", "ball_yellow_purple", "noodle_4"]
    # written back, it reads the same again
    save_commands(tmp_path / "again.yaml", got)
    assert load_commands(tmp_path / "again.yaml", CATALOG) == got


@pytest.mark.parametrize(("text", "match"), [
    ("- just a list\n", "expected a mapping"),
    ("", "expected a mapping"),
    ("folds_0: []\n", "unexpected key 'folds_0'"),
    ("fold_x: []\n", "unexpected key 'fold_x'"),
    ("fold_0:\n- target_object_name: ball_base\n", r"fold_0\[0\]: target_query must be a non-empty string"),
    ("fold_0:\n- just a string\n", r"fold_0\[0\]: expected a mapping"),
    ("fold_0:\n- target_object_name: ball_base\n  target_query: q\n  distractor_objects: [cup_blue]\n",
     r"distractor_objects\[0\] must map distractor_object"),
    ("fold_0: [\n", "cannot read command file"),
    ("fold_0:\n- target_object_name: ball_nope\n  target_query: q\n  distractor_objects:\n"
     "  - distractor_object: cup_blue\n", "unknown object 'ball_nope'"),
    ("fold_0:\n- target_object_name: ball_base\n  target_query: q\n  distractor_objects:\n"
     "  - distractor_object: no_object\n", "unknown object 'no_object'"),
])
def test_malformed_files_are_command_errors(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CommandError, match=match):
        load_commands(path, CATALOG)


def test_missing_file_is_a_command_error(tmp_path: Path) -> None:
    with pytest.raises(CommandError, match="cannot read command file"):
        load_commands(tmp_path / "none.yaml", CATALOG)


def _bomb(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"a{i}: &a{i} [{','.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels)]
    return "\n".join(lines) + (f"\nfold_0:\n- target_object_name: ball_base\n  target_query: *a{levels - 1}\n"
                               "  distractor_objects: [{distractor_object: cup_blue}]\n")


def test_alias_bomb_command_file_is_refused_at_once(tmp_path: Path) -> None:
    import time

    path = tmp_path / "bomb.yaml"
    path.write_text(_bomb())
    assert path.stat().st_size < 1000
    t0 = time.perf_counter()
    with pytest.raises(CommandError, match="more than 1000000 YAML nodes once its aliases are expanded"):
        load_commands(path, CATALOG)
    assert time.perf_counter() - t0 < 5


def test_command_file_over_the_size_limit_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mosaic.text.commands as commands

    monkeypatch.setattr(commands, "MAX_COMMAND_FILE_BYTES", 100)
    path = tmp_path / "big.yaml"
    path.write_text("fold_0: []\n" + "#" * 200)
    with pytest.raises(CommandError, match="refused: 211 bytes"):
        load_commands(path, CATALOG)


_OK = "  distractor_objects:\n  - distractor_object: cup_blue\n"


@pytest.mark.parametrize(("text", "match"), [
    ("fold_0:\n- target_object_name: ball_base\n  target_query: [a, b]\n" + _OK,
     r"fold_0\[0\]: target_query must be a non-empty string, got list"),
    ("fold_0:\n- target_object_name: {a: 1}\n  target_query: q\n" + _OK, "target_object_name must be a non-empty"),
    ("fold_0:\n- target_object_name: ball_base\n  target_query: q\n  distractor_objects:\n"
     "  - distractor_object: ball_base\n", "the target 'ball_base' is listed as its own distractor"),
    ("fold_0:\n- target_object_name: ball_base\n  target_query: q\n  distractor_objects: []\n",
     "distractor_objects must be a non-empty list"),
    ("fold_0:\n- target_object_name: ball_base\n  target_query: q\n", "distractor_objects must be a non-empty list"),
    ("fold_7:\n- target_object_name: ball_base\n  target_query: q\n" + _OK, "fold_7: there are only folds 0..4"),
    ("fold_0: []\nfold_0:\n- target_object_name: ball_base\n  target_query: q\n" + _OK,
     "key 'fold_0' appears twice"),
])
def test_command_file_outside_the_schema_is_refused(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CommandError, match=match):
        load_commands(path, CATALOG)
