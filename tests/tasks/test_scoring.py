"""The calibrated score model (mosaic.tasks.scoring / calibration) and active fetch
(mosaic.tasks.active) on a synthetic dataset whose colour only one behavior perceives."""

from __future__ import annotations

import numpy as np
import pytest

import mosaic.text.commands as commands_module
from mosaic.catalog import Catalog, get_fold
from mosaic.tasks.active import CONTENTION, StopRule, information_gain, run_episode, score_fold
from mosaic.tasks.calibration import command_log_ratios, encode_commands, fit_fold, fold_side
from mosaic.tasks.scoring import ANY, CATEGORY, asked_types, calibration_catalog
from mosaic.tasks.trials import ObjectReps, draw_trials
from mosaic.text.commands import generate_commands

COLOURS, MASSES = ("red", "blue"), ("heavy", "light")
CATEGORIES = [f"cat{i}" for i in range(8)]
WORDS = [*COLOURS, *MASSES, *CATEGORIES]
DIM = len(WORDS) + 4


def _catalog() -> Catalog:
    objects, train, test = {}, [], []
    for i, c in enumerate(CATEGORIES):
        for j in range(4):
            name = f"{c}_{j}"
            objects[name] = {"category": c, "properties": {"Colour": [COLOURS[(i + j) % 2]],
                                                           "Mass": [MASSES[(i // 2 + j) % 2]]}}
            (test if j == 3 else train).append(name)
    return Catalog.from_json({"name": "toy", "objects": objects, "behaviors": {"see": "see", "heft": "heft"},
                              "property_types": ["Colour", "Mass"], "splits": [{"train": train, "test": test}]})


def _encode(texts: list[str]) -> np.ndarray:
    out = np.zeros((len(texts), DIM))
    for i, t in enumerate(texts):
        for w in t.replace("?", " ").split():
            if w in WORDS:
                out[i, WORDS.index(w)] = 1.0
        out[i, -1] = 0.3  # what every command shares
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _reps(catalog: Catalog, seed: int = 0) -> dict[str, ObjectReps]:
    """``see`` perceives colour (and category), ``heft`` mass (and category); 3 trials each."""
    rng = np.random.default_rng(seed)
    reps = {}
    for b, sensed in (("see", "Colour"), ("heft", "Mass")):
        objs, rows = [], []
        for o in catalog.names:
            info = catalog.get(o)
            base = np.zeros(DIM)
            base[WORDS.index(info.properties[sensed][0])] = 1.0
            base[WORDS.index(info.category)] = 0.7
            for _ in range(3):
                objs.append(o)
                rows.append(base + rng.normal(0, 0.35, DIM))
        x = np.asarray(rows)
        reps[b] = ObjectReps(np.asarray(objs), x / np.linalg.norm(x, axis=1, keepdims=True))
    return reps


def _fit(catalog, reps, calib):
    train = list(get_fold(0, calib).train)
    side = fold_side(reps, train, lambda b: reps[b].reps[np.isin(reps[b].objects, train)].mean(0))
    return fit_fold(side, calib, 0, _encode, _encode(["fetch an object"])[0])


def test_asked_types_from_the_catalog_words() -> None:
    cat = _catalog()
    assert asked_types("fetch an object that is red and heavy", cat) == ("Colour", "Mass")
    assert asked_types("I need a cat3", cat) == (CATEGORY,)
    assert asked_types("bring it", cat) == ANY


def test_a_behavior_that_does_not_perceive_a_property_gets_no_weight_for_it() -> None:
    cat = _catalog()
    model = _fit(cat, _reps(cat), calibration_catalog(cat))
    see_colour, heft_colour = model.fit_for("see", ("Colour",)), model.fit_for("heft", ("Colour",))
    assert see_colour.separation > 1.0 and heft_colour.separation == 0.0
    heft_mass, see_mass = model.fit_for("heft", ("Mass",)), model.fit_for("see", ("Mass",))
    assert heft_mass.separation > 1.0 and see_mass.separation < 0.05 * heft_mass.separation
    assert heft_colour.weight < 0.01 * see_colour.weight  # only a tie-break


def test_the_score_model_never_sees_test_objects_nor_a_command_file(monkeypatch) -> None:
    cat = _catalog()
    calib = calibration_catalog(cat)
    outer_train, outer_test = set(get_fold(0, cat).train), set(get_fold(0, cat).test)
    assert set(get_fold(0, calib).test) <= outer_train and set(get_fold(0, calib).train) <= outer_train
    reps = _reps(cat)
    seen: list[list[str]] = []
    draw = commands_module._draw

    def spy(level, test, *a, **kw):
        seen.append(list(test))
        return draw(level, test, *a, **kw)

    def no_file(*a, **kw):
        raise AssertionError("a command file was read")

    monkeypatch.setattr(commands_module, "_draw", spy)
    monkeypatch.setattr(commands_module, "load_commands", no_file)
    clean = _fit(cat, reps, calib)
    assert seen and all(set(t) <= set(get_fold(0, calib).test) for t in seen)
    poisoned = {b: ObjectReps(r.objects, np.where(np.isin(r.objects, list(outer_test))[:, None], np.nan, r.reps))
                for b, r in reps.items()}
    assert _fit(cat, poisoned, calib).to_json() == clean.to_json()
    assert model_is_finite(clean)


def model_is_finite(model) -> bool:
    return all(np.isfinite([f.centre, f.separation, f.spread]).all() for fits in model.fits.values()
               for f in fits.values())


def test_fetch_by_colour_with_both_behaviors_is_as_good_as_with_the_camera_alone() -> None:
    cat = _catalog()
    calib = calibration_catalog(cat)
    reps = _reps(cat, seed=1)
    model = _fit(cat, _reps(cat), calib)
    train = list(get_fold(0, cat).train)
    side = fold_side(reps, train, lambda b: reps[b].reps[np.isin(reps[b].objects, train)].mean(0))
    cmds = generate_commands(5, 0, 8, 3, "Colour", catalog=cat)
    q_raw, q_centred = encode_commands(_encode, cmds, _encode(["fetch an object"])[0])

    def accuracy(behaviors):
        plan = draw_trials(cmds, {b: side.raw[b] for b in behaviors}, np.random.default_rng(0))
        llr, sep, spread = command_log_ratios(model, side, plan, cmds, q_raw, q_centred, cat)
        res = score_fold(llr, plan.has, plan.lengths, sep, spread, 1.0)
        return (res.won == 0).mean()

    assert accuracy(["see", "heft"]) >= accuracy(["see"]) >= 0.75


def test_information_gain_prefers_an_informative_interaction() -> None:
    logits = np.zeros(3)
    gain = information_gain(logits, np.array([0, 1, 2]), np.array([4.0, 0.5, 0.0]), np.ones(3))
    assert gain[0] > gain[1] > 0 and gain[2] == 0
    assert gain[0] <= np.log(3)


def test_an_episode_stops_at_the_confidence_or_the_budget() -> None:
    truth = {(0, 0): 3.0, (1, 0): -3.0, (0, 1): 0.0, (1, 1): 0.0}
    sep, spread = np.array([6.0, 0.0]), np.array([1.0, 1.0])
    every = StopRule(budget_share=1.0, confidence=0.9)
    ep = run_episode(lambda i, b: truth[(i, b)], 2, sep, spread, "active", every)
    # one sweep: the separating behavior on both candidates, the rule checked after it
    assert ep.pick == 0 and ep.stopped == 2 and ep.actions == [(0, 0), (1, 0)]
    greedy = run_episode(lambda i, b: truth[(i, b)], 2, sep, spread, "greedy", every)
    assert greedy.pick == 0 and greedy.stopped == 1 and greedy.actions[0][1] == 0
    assert run_episode(lambda i, b: truth[(i, b)], 2, sep, spread, "random", StopRule(budget=1, confidence=1.0),
                       np.random.default_rng(0)).stopped == 1
    with pytest.raises(ValueError, match="unknown policy"):
        score_fold(np.zeros((1, 2, 1)), np.ones((1, 1, 2), bool), [2], np.ones((1, 1)), np.ones((1, 1)), 1.0, "greedy")
    with pytest.raises(ValueError, match="unknown order"):
        run_episode(lambda i, b: 0.0, 2, sep, spread, "best")


def test_the_budget_share_caps_an_episode_at_a_share_of_every_interaction() -> None:
    assert [StopRule().cap(n) for n in (18, 27, 17, 2)] == [6, 9, 5, 1]
    assert StopRule(budget=4).cap(27) == 4 and StopRule(budget=12, budget_share=1.0).cap(27) == 12
    assert StopRule(budget_share=1.0).cap(27) == 27
    for bad in ({"budget_share": 0.0}, {"budget_share": 1.5}, {"confidence": 1.2}, {"budget": 0}):
        with pytest.raises(ValueError):
            StopRule(**bad)
    seen = []
    ep = run_episode(lambda i, b: seen.append((i, b)) or 0.1, 3, np.ones(9), np.ones(9), "active",
                     StopRule(confidence=1.0, min_gain=0.0), stop=True)
    assert len(seen) == len(ep.actions) == 9


def test_a_sweep_performs_one_behavior_on_every_candidate_in_contention() -> None:
    sep, spread = np.array([3.0, 2.0, 0.5]), np.ones(3)
    order: list[tuple[int, int]] = []

    def observe(i: int, b: int) -> float:
        order.append((i, b))
        return {0: 0.5, 1: -0.5, 2: -8.0}[i] if b == 0 else 0.0  # candidate 2 is ruled out by behavior 0

    run_episode(observe, 3, sep, spread, "active", StopRule(budget_share=1.0, confidence=1.0, min_gain=0.0))
    assert sorted(order[:3]) == [(0, 0), (1, 0), (2, 0)]  # the best behavior on all three first
    second = order[3:5]
    assert {b for _, b in second} == {1} and {i for i, _ in second} == {0, 1}  # 2 is out of contention
    assert np.exp(-8.0) / (1 + np.exp(-8.0)) < CONTENTION


def test_a_policy_cannot_learn_the_target_from_the_candidate_order() -> None:
    # every interaction says the same of every candidate: the target is found at chance, not by
    # coming first (the llr's candidate 0)
    n_cmd, n, n_b = 600, 3, 2
    llr = np.full((n_cmd, n, n_b), 0.5)
    llr += np.random.default_rng(0).normal(0, 1e-3, llr.shape)  # no ties
    has = np.ones((n_cmd, n_b, n), bool)
    sep, spread = np.ones((n_cmd, n_b)), np.ones((n_cmd, n_b))
    res = score_fold(llr, has, [n] * n_cmd, sep, spread, 1.0, "active", StopRule(budget=1), curves=("active",))
    assert 0.25 < (res.won == 0).mean() < 0.42
    assert 0.25 < res.curves["active"][:, 1].mean() < 0.42
