"""Paraphrased command wordings and the fixed generic commands (the command side's centring
mean)."""

from __future__ import annotations

import pytest

from mosaic.catalog import load_catalog
from mosaic.text.commands import (
    PARAPHRASE_CATEGORY,
    PARAPHRASE_OBJECT,
    CommandError,
    generate_command_set,
    generic_commands,
    paraphrase,
    reword,
)


def test_paraphrase_keeps_target_and_distractors_and_the_property_words() -> None:
    sets = {lv: generate_command_set(lv, 0, None, 5, folds=[0], catalog=load_catalog()) for lv in (1, 2, 4)}
    for lv, by_fold in sets.items():
        para = reword(by_fold, "paraphrase", 0)
        for c, p in zip(by_fold[0], para[0], strict=True):
            assert (p.target, p.distractors) == (c.target, c.distractors)
            assert p.query != c.query and not p.query.startswith(("fetch ", "bring ", "get "))
            if lv == 1:
                assert c.query.split(" ", 2)[2] in p.query
            else:
                assert c.query.split(" an object that is ", 1)[1] in p.query
        assert reword(by_fold, "paraphrase", 0)[0] == para[0]  # deterministic
    assert reword(sets[1], "original") is sets[1]
    with pytest.raises(CommandError, match="unknown wording"):
        reword(sets[1], "shouted")


def test_a_query_of_another_form_is_kept() -> None:
    cmd = generate_command_set(2, 0, None, 1, folds=[0], catalog=load_catalog())[0][0]
    cmd.query = "the heavy one please"
    assert paraphrase(cmd).query == "the heavy one please"


def test_generic_commands_name_nothing_of_any_object() -> None:
    cat = load_catalog()
    words = {w for o in cat.names for t, vals in cat.get(o).properties.items() for v in vals
             for w in cat.synonyms_of(t, v)} | {cat.get(o).category for o in cat.names}
    gen = generic_commands()
    assert len(gen) == 9 + len(PARAPHRASE_OBJECT) + len(PARAPHRASE_CATEGORY)
    for g in gen:
        assert not set(g.replace("?", "").split()) & words, g
