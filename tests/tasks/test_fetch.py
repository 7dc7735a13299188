"""Zero-shot fetch: scoring candidates, ties, selection rates."""

from __future__ import annotations

import numpy as np
import pytest

from mosaic.tasks.fetch import (
    FetchOutcome,
    ObjectReps,
    evaluate_fold,
    fetch_row,
    pick,
    score_candidates,
    score_commands,
)
from mosaic.text.commands import Command

S = np.sqrt(0.5)


def _reps(pairs: dict[str, list[list[float]]]) -> ObjectReps:
    objects = np.array([o for o, rows in pairs.items() for _ in rows])
    reps = np.array([r for rows in pairs.values() for r in rows], float)
    return ObjectReps(objects, reps)


def _behaviors() -> dict[str, ObjectReps]:
    # unit vectors; one trial per object, so no randomness
    return {
        "tap": _reps({"a": [[1, 0, 0]], "b": [[0, 1, 0]], "c": [[S, S, 0]]}),
        "push": _reps({"a": [[0, 0, 1]], "b": [[1, 0, 0]], "c": [[0, S, S]]}),
    }


def test_object_reps_of() -> None:
    r = _reps({"a": [[1, 0], [0, 1]], "b": [[1, 1]]})
    np.testing.assert_array_equal(r.of("a"), [[1, 0], [0, 1]])
    with pytest.raises(KeyError, match="no representation of z"):
        r.of("z")


def test_score_sums_cosine_similarities_over_behaviors() -> None:
    q = np.array([2.0, 0, 0])  # not normalised: the query is normalised first
    totals, sims = score_candidates(q, ["a", "b", "c"], _behaviors(), np.random.default_rng(0))
    np.testing.assert_allclose(sims, [[1, 0], [0, 1], [S, 0]])
    np.testing.assert_allclose(totals, [1, 1, S])
    totals, sims = score_candidates(np.array([0, 1.0, 1.0]), ["c", "a"], _behaviors(), np.random.default_rng(0))
    np.testing.assert_allclose(sims, [[0.5, 1.0], [0, S]])
    np.testing.assert_allclose(totals, [1.5, S])


def test_one_random_trial_per_behavior() -> None:
    beh = {"tap": _reps({"a": [[1, 0], [0, 1], [-1, 0]]})}
    seen = {float(score_candidates(np.array([1.0, 0]), ["a"], beh, np.random.default_rng(s))[0][0])
            for s in range(30)}
    assert seen == {1.0, 0.0, -1.0}  # a trial's value, never a mean over trials
    t1 = score_candidates(np.array([1.0, 0]), ["a"], beh, np.random.default_rng(5))[0]
    t2 = score_candidates(np.array([1.0, 0]), ["a"], beh, np.random.default_rng(5))[0]
    assert t1 == t2


def test_missing_candidate_contributes_zero() -> None:
    beh = _behaviors()
    beh["shake"] = _reps({"b": [[1, 0, 0]]})  # lacks a and c
    totals, sims = score_candidates(np.array([1.0, 0, 0]), ["a", "b", "c"], beh, np.random.default_rng(0))
    np.testing.assert_allclose(sims[:, 2], [0, 1, 0])
    np.testing.assert_allclose(totals, [1, 2, S])


def test_pick_and_ties() -> None:
    assert pick(np.array([0.1, 0.7, 0.3])) == 1
    assert pick(np.array([0.7, 0.7, 0.3])) is None
    assert pick(np.array([0.1, 0.7, 0.7])) is None
    assert pick(np.array([0.7, 0.3, 0.3])) == 0  # ties below the top do not matter
    assert pick(np.array([-1.0])) == 0


def test_evaluate_fold_rates_by_position_and_ties_count_as_failures() -> None:
    # q_x = (1, 0, 0): tap a 1, b 0, c S; push a 0, b 1, c 0 -> totals a 1, b 1, c S
    # q_xy -> (S, S, 0): tap a S, b S, c 1; push a 0, b S, c 1/2 -> totals a S, b 2S, c 1.5
    cmds = [
        Command("a", "q_x", ["c"]),  # a beats c: target
        Command("c", "q_x", ["a"]),  # a beats c: distractor 1
        Command("a", "q_x", ["b"]),  # a ties b: neither target nor distractor
        Command("c", "q_xy", ["a", "b"]),  # c (1.5) beats b (1.41) and a: target
    ]
    q = {"q_x": [1.0, 0, 0], "q_xy": [1.0, 1.0, 0]}
    out = evaluate_fold(cmds, np.array([q[c.query] for c in cmds]), _behaviors(), seed=0)
    assert out.n == 4
    assert out.target == pytest.approx(2 / 4)
    assert out.distractors == pytest.approx([1 / 4, 0.0])


def test_evaluate_fold_distractor_positions() -> None:
    cmds = [Command("c", "q", ["a", "b"]), Command("c", "q", ["b", "a"])]
    # (0, 1, 0): tap a 0, b 1, c S; push a 0, b 0, c S -> c (2S) wins both
    out = evaluate_fold(cmds, np.array([[0, 1.0, 0]] * 2), _behaviors(), seed=0)
    assert (out.target, out.distractors) == (1.0, [0.0, 0.0])
    # (1, 0, 0): a and b tie at 1 -> no pick at all
    q = np.array([[1.0, 0, 0]] * 2)
    out = evaluate_fold(cmds, q, _behaviors(), seed=0)
    assert (out.target, out.distractors) == (0.0, [0.0, 0.0])
    # tap only: a 1, b 0, c S -> a wins: the first distractor in one command, the second in the
    # other
    out = evaluate_fold(cmds, q, {"tap": _behaviors()["tap"]}, seed=0)
    assert (out.target, out.distractors) == (0.0, [0.5, 0.5])


def test_evaluate_fold_is_pick_over_score_commands() -> None:
    """The rates counted for all commands at once are those of ``pick`` on each command's totals
    (several trials an object, so the draws matter; 1 to 3 distractors a command; coarse values, so
    ties occur)."""
    rng = np.random.default_rng(3)
    names = [f"o{i}" for i in range(8)]
    behaviors = {b: ObjectReps(np.repeat(names, 3), rng.integers(-1, 2, (24, 4)).astype(float)) for b in ("x", "y")}
    cmds = [Command(t, "q", [d for d in rng.permutation(names).tolist() if d != t][:k])
            for t, k in zip(rng.choice(names, 200).tolist(), rng.integers(1, 4, 200).tolist(), strict=True)]
    q = rng.integers(-1, 2, (200, 4)).astype(float)
    out = evaluate_fold(cmds, q, behaviors, seed=5)
    won = [pick(t) for t in score_commands(q, cmds, behaviors, np.random.default_rng(5))]
    assert any(w is None for w in won) and any(w == 3 for w in won)  # ties, and a third distractor picked
    assert out.target == won.count(0) / 200
    assert out.distractors == [won.count(d) / 200 for d in (1, 2, 3)]


def test_evaluate_fold_empty() -> None:
    out = evaluate_fold([], np.zeros((0, 3)), _behaviors())
    assert (out.target, out.distractors, out.n) == (0.0, [], 0)


def test_fetch_row_means_over_folds() -> None:
    outs = [FetchOutcome(0.5, [0.25, 0.25], 4), FetchOutcome(1.0, [0.0, 0.0], 4), FetchOutcome(0.75, [0.25, 0.0], 4)]
    row = fetch_row("mosaic", "interactive", "L4", outs, centred=True, behaviors=("tap", "push")).to_json()
    assert row == {"method": "mosaic", "condition": "interactive", "level": "L4", "wording": "original",
                   "target": 75.0, "interval95": 62.1, "distractors": [round(50 / 3, 2), round(25 / 3, 2)],
                   "folds": [50.0, 100.0, 75.0], "samples": [50.0, 100.0, 75.0], "centred": True,
                   "behaviors": ["tap", "push"]}


def _synthetic_run(root, dim: int, text_cache):
    """A run directory with look representations of every object for fold 0 only (no training)."""
    from mosaic.catalog import load_catalog
    from mosaic.config import RunConfig
    from mosaic.io import write_json
    from mosaic.rundir import RunDir, write_run_config

    names = load_catalog().names
    write_run_config(RunConfig(out=str(root), folds=[0], behaviors=["look"], fusions=["attention"],
                               text_cache=str(text_cache)))
    run = RunDir(root)
    write_json(run.catalog_path, load_catalog().to_json())  # a trained run carries its dataset's catalog
    write_json(run.method_dir("mosaic") / "train_config.json", {"method": "mosaic"})
    p = run.unit("mosaic", 0, "look").with_suffix(".npz")
    p.parent.mkdir(parents=True, exist_ok=True)
    reps = np.random.default_rng(0).standard_normal((len(names), dim)).astype(np.float32)
    np.savez(p, objects=np.array(names), trials=np.ones(len(names), int), reps=reps)
    return run


def _l1(path, folds):
    from mosaic.catalog import load_catalog
    from mosaic.text.commands import generate_command_set, save_commands

    save_commands(path, generate_command_set(1, n=2, folds=folds, catalog=load_catalog()))
    return path


def test_commands_for_folds_the_run_did_not_train_are_an_error(tmp_path) -> None:
    from mosaic.tasks.fetch import evaluate_fetch

    _synthetic_run(tmp_path / "run", 384, tmp_path / "text")
    with pytest.raises(ValueError, match=r"commands for folds \[1, 2\], but .* trained folds \[0\]"):
        evaluate_fetch(tmp_path / "run", _l1(tmp_path / "L1.yaml", [1, 2]))


def test_representations_of_the_wrong_dimension_are_named(tmp_path) -> None:
    from mosaic.tasks.fetch import evaluate_fetch

    _synthetic_run(tmp_path / "run", 8, tmp_path / "elsewhere" / "text")
    with pytest.raises(ValueError, match=r"fold 0 look: representations of dimension 8, but .* in 384"):
        evaluate_fetch(tmp_path / "run", _l1(tmp_path / "L1.yaml", [0]), condition="look")
    assert not (tmp_path / "elsewhere").exists()  # the config's text cache folder is not created by evaluate


def test_empty_fetch_command_is_an_error(tmp_path) -> None:
    from mosaic.tasks.ranking import rank_objects

    _synthetic_run(tmp_path / "run", 384, tmp_path / "text")
    with pytest.raises(ValueError, match="the command is empty"):
        rank_objects(tmp_path / "run", 0, ["ball_base", "cup_blue"], " ", condition="interactive")


def test_scoring_all_commands_at_once_equals_one_by_one() -> None:
    # several trials per object (random draws), objects missing from a behavior, commands of 2 and 3
    # candidates
    g = np.random.default_rng(7)
    objects = [f"o{i}" for i in range(8)]

    def behavior(skip: set[str]) -> ObjectReps:
        names = [o for o in objects if o not in skip for _ in range(int(g.integers(1, 6)))]
        return ObjectReps(np.array(names), g.normal(size=(len(names), 5)).astype(np.float32))

    behaviors = {"tap": behavior(set()), "push": behavior({"o3"}), "look": behavior({"o3", "o5"})}
    commands = [Command(*(lambda c: (c[0], "q", list(c[1:]), [""] * (len(c) - 1)))(
        list(g.choice(objects + ["unknown"], size=int(g.integers(2, 4)), replace=False)))) for _ in range(40)]
    q = g.normal(size=(len(commands), 5))
    at_once = score_commands(q, commands, behaviors, np.random.default_rng(3))
    rng = np.random.default_rng(3)
    one_by_one = [score_candidates(qi, c.candidates, behaviors, rng)[0] for qi, c in zip(q, commands, strict=True)]
    assert len(at_once) == len(commands)
    for a, b in zip(at_once, one_by_one, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert any(len(t) == 3 for t in at_once) and any(len(t) == 2 for t in at_once)


def test_scoring_with_each_commands_own_behaviors_equals_one_by_one() -> None:
    """Behavior selection scores each command with its own best behaviors, in its own order: at
    once, the same totals and the same draws as one command at a time."""
    g = np.random.default_rng(11)
    objects = [f"o{i}" for i in range(6)]
    behaviors = {b: ObjectReps(np.array(names), g.normal(size=(len(names), 4)).astype(np.float32))
                 for b, names in (("tap", [o for o in objects for _ in range(3)]),
                                  ("push", [o for o in objects if o != "o2" for _ in range(2)]),
                                  ("look", objects))}
    commands = [Command(str(i), "q", list(g.choice(objects, size=3, replace=False)), [""] * 3) for i in range(20)]
    chosen = [list(g.permutation(list(behaviors)))[:2] for _ in commands]
    q = g.normal(size=(len(commands), 4))
    at_once = score_commands(q, commands, behaviors, np.random.default_rng(4), chosen)
    rng = np.random.default_rng(4)
    for qi, c, ch, a in zip(q, commands, chosen, at_once, strict=True):
        np.testing.assert_allclose(a, score_candidates(qi, c.candidates, {b: behaviors[b] for b in ch}, rng)[0],
                                   rtol=1e-12, atol=1e-12)
    assert len({tuple(c) for c in chosen}) > 1
    with pytest.raises(ValueError, match="same number of behaviors"):
        score_commands(q[:2], commands[:2], behaviors, rng, [["tap"], ["tap", "push"]])
