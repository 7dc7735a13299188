"""Fetch against the training targets: the ceiling, centring (means never from test objects),
command seeds, the ``all`` condition."""

from __future__ import annotations

import numpy as np
import pytest

from mosaic.catalog import INTERACTIVE_BEHAVIORS, Catalog, get_fold, load_catalog
from mosaic.tasks.fetch import (
    CONDITION_NAMES,
    FetchOutcome,
    TargetSide,
    ceiling_reps,
    centre,
    check_condition,
    conditions_of,
    fetch_row,
)


def test_ceiling_reps_are_the_normalised_mean_target() -> None:
    bank = np.array([[[1.0, 0], [0, 1]], [[2.0, 0], [2, 0]]])
    np.testing.assert_allclose(ceiling_reps(bank), [[np.sqrt(0.5), np.sqrt(0.5)], [1, 0]])


def test_centre_removes_the_mean_and_renormalises() -> None:
    x = np.array([[1.0, 1.0], [1.0, -1.0]])
    out = centre(x, np.array([1.0, 0.0]))
    np.testing.assert_allclose(out, [[0, 1], [0, -1]])
    assert centre(x, None) is x


def _side(reps: dict[str, np.ndarray], objects: list[str]) -> TargetSide:
    side = TargetSide.__new__(TargetSide)  # no encoder: the reps given
    side.objects, side.reps, side.command_mean = np.asarray(objects), reps, np.zeros(2)
    side.catalog, side.all_objects = load_catalog(), False
    return side


def test_centring_means_come_from_training_objects_only() -> None:
    names = load_catalog().names
    fold = get_fold(0, load_catalog())
    test = set(fold.test)
    reps = np.array([[1e6, 0.0] if o in test else [0.0, 1.0] for o in names])
    side = _side({"tap": reps}, names)
    np.testing.assert_allclose(side.train_mean(0, "tap"), [0, 1])  # the test objects' huge values never enter
    ceil = side.ceiling(["tap", "look"])
    assert list(ceil) == ["tap"] and ceil["tap"].objects.tolist() == names


def test_conditions_include_all_behaviors() -> None:
    conditions = conditions_of(load_catalog())
    assert list(conditions) == list(CONDITION_NAMES) == ["look", "interactive", "all"]
    assert conditions["all"] == ["look", *INTERACTIVE_BEHAVIORS]
    assert conditions["look"] == ["look"] and conditions["interactive"] == list(INTERACTIVE_BEHAVIORS)
    cy101 = load_catalog()
    assert check_condition(None, cy101) == ["look", "interactive", "all"]
    assert check_condition("both", cy101) == ["look", "interactive"]
    assert check_condition("all", cy101) == ["all"]
    with pytest.raises(ValueError, match="unknown condition 'smell'"):
        check_condition("smell", cy101)


def test_a_condition_of_no_behavior_of_the_dataset_is_an_error() -> None:
    robot = Catalog.from_json({"name": "robot", "objects": {}, "behaviors": {"squeeze": "squeeze", "heft": "heft"}})
    assert check_condition(None, robot) == ["interactive", "all"]  # every behavior touches the object
    with pytest.raises(ValueError, match=r"condition 'look' holds no behavior of the robot dataset \(its "
                                         r"conditions: interactive \(2 behaviors\), all \(2 behaviors\)\)"):
        check_condition("look", robot)


def test_conditions_of_a_dataset_of_its_own() -> None:
    def catalog(interactive):
        return Catalog.from_json({"objects": {}, "behaviors": {"watch": "watch", "squeeze": "squeeze",
                                                               "roll": "roll"}, "interactive": interactive})
    assert conditions_of(catalog(["squeeze", "roll"])) == {
        "look": ["watch"], "interactive": ["squeeze", "roll"], "all": ["watch", "squeeze", "roll"]}
    # interactive None: every behavior touches the object, none is a look
    assert conditions_of(catalog(None)) == {
        "look": [], "interactive": ["watch", "squeeze", "roll"], "all": ["watch", "squeeze", "roll"]}


def test_target_side_needs_the_catalog() -> None:
    with pytest.raises(TypeError):
        TargetSide(None, None, [], [])  # type: ignore[call-arg]


def test_fetch_row_over_folds_x_command_seeds() -> None:
    outs = [FetchOutcome(t, [1 - t], 4) for t in (0.5, 1.0, 0.75, 0.25)]
    row = fetch_row("ceiling", "all", "L2", outs, folds=[0, 1, 0, 1], wording="paraphrase").to_json()  # 2 x 2
    assert (row["method"], row["condition"], row["wording"]) == ("ceiling", "all", "paraphrase")
    assert row["target"] == 62.5 and row["samples"] == [50.0, 100.0, 75.0, 25.0]
    assert row["folds"] == [62.5, 62.5]  # "folds": the mean per fold, whatever the number of seeds
    assert row["interval95"] == pytest.approx(3.1824 * np.std([50, 100, 75, 25], ddof=1) / 2, abs=0.02)
    assert fetch_row("m", "look", "L1", outs[:1]).interval95 is None
