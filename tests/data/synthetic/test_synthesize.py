"""The synthetic CY101: object choice keeps the fold structure, and signals follow the properties
they should."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from mosaic.catalog import BEHAVIORS, load_catalog, make_folds
from mosaic.cli import main
from mosaic.data.synthetic.signals import object_latent, render_frames, render_torques, stable_rng
from mosaic.data.synthetic.synthesize import (
    SynthConfig,
    choose_objects,
    parse_size,
    synthesize,
    synthesize_trial,
)

CFG = SynthConfig(width=32, height=24, time_scale=0.25, audio_rate=16000)


def test_choose_objects_takes_whole_categories():
    cat = load_catalog()
    objs = choose_objects(12)
    assert len(objs) == 10
    cats = {cat.category_of(o) for o in objs}
    assert all(sum(cat.category_of(o) == c for o in objs) == 5 for c in cats)
    assert choose_objects(12) == objs  # deterministic
    assert len(choose_objects(3)) == 3 and len(choose_objects(100)) == 100
    assert choose_objects(0 or 5, categories=["cup"]) == cat.objects_of("cup")
    with pytest.raises(ValueError, match="unknown categories"):
        choose_objects(5, categories=["spaceship"])
    # the chosen subset supports the 5-fold by-object protocol: CY101's folds, restricted to it
    from mosaic.catalog import kfold_splits

    sub = cat.subset(choose_objects(15))
    folds = make_folds(sub)
    assert len(folds) == 5 and all(len(f.test) == 3 for f in folds)
    assert sub.splits == kfold_splits(sub, 5)


def test_default_set_has_commands_at_every_fetch_level(tmp_path) -> None:
    # the greedy cover of property values alone left L5/Weight without commands in some folds (and
    # so skipped)
    from mosaic.data.synthetic.synthesize import fetch_levels_supported
    from mosaic.text.commands import generate_for_objects

    cat = load_catalog()
    objs = choose_objects(25)
    assert len(objs) == 25
    assert fetch_levels_supported(sorted({cat.category_of(o) for o in objs}), cat) == 5 * len(cat.l5_types)
    sets, notes = generate_for_objects(tmp_path, objs, catalog=cat)
    assert sorted(sets) == sorted(["L1", "L2", "L3", "L4", *(f"L5/{t}" for t in cat.l5_types)])
    assert not any("skipped" in n for n in notes)
    assert all(len(cmds) >= 5 for by_fold in sets.values() for cmds in by_fold.values())


def _lift_load(obj: str) -> float:
    """Mean shoulder-torque magnitude at the end of lift (the object is up)."""
    return float(np.mean([-synthesize_trial(obj, "lift_slow", k, CFG)["torques"][-20:, 2].mean()
                          for k in range(1, 6)]))


def test_heavy_objects_load_the_arm_more_in_lift_and_hold():
    heavy = ["cannedfood_chili", "timber_pentagon", "tupperware_coffee_beans"]
    light = ["can_coke", "noodle_1", "cup_blue"]
    assert min(map(_lift_load, heavy)) > max(map(_lift_load, light)) + 3
    hold = {o: -synthesize_trial(o, "hold", 1, CFG)["torques"][:, 2].mean() for o in ("cannedfood_chili", "can_coke")}
    assert hold["cannedfood_chili"] > hold["can_coke"] + 3


def test_hard_objects_resist_the_press_more_than_soft_ones():
    def peak(o):
        return np.mean([(-synthesize_trial(o, "crush", k, CFG)["torques"][:, 2]).max() for k in range(1, 6)])
    assert min(peak("timber_pentagon"), peak("tin_poker")) > max(peak("smallstuffedanimal_bunny"),
                                                                  peak("noodle_1")) + 3


def _spectrum(audio: np.ndarray, rate: int) -> tuple[np.ndarray, np.ndarray]:
    s = np.abs(np.fft.rfft(audio)) ** 2
    return s, np.fft.rfftfreq(len(audio), 1 / rate)


def test_material_and_hardness_shape_the_impact_sound():
    def centroid(o, b="tap"):
        s, f = _spectrum(synthesize_trial(o, b, 1, CFG)["audio"], CFG.audio_rate)
        return (s * f).sum() / s.sum()
    assert centroid("tin_poker") > centroid("timber_pentagon") > centroid("noodle_1")  # metal > wood > foam
    assert centroid("tin_poker", "low_drop") > centroid("noodle_1", "low_drop")


def test_full_containers_rattle_when_shaken():
    def high(o):
        s, f = _spectrum(synthesize_trial(o, "shake", 2, CFG)["audio"], CFG.audio_rate)
        return s[f > 2500].sum() / s.sum()
    full = ["cannedfood_chili", "pasta_macaroni", "medicine_aspirin"]
    empty = ["can_coke", "bottle_fuse", "cup_blue"]
    assert min(map(high, full)) > 2 * max(map(high, empty))


def test_weight_and_deformability_are_invisible_but_colour_is_always_visible():
    info = load_catalog().get("cannedfood_chili")
    lat = object_latent(info)
    other = dataclasses.replace(lat, mass=0.1, stiffness=0.1, brittle=True, full=False)
    for b in BEHAVIORS:
        a = render_frames(lat, b, 6, 32, 24, stable_rng("x", b))
        z = render_frames(other, b, 6, 32, 24, stable_rng("x", b))
        np.testing.assert_array_equal(a, z)
        # ... while torques do change with weight
        if b == "lift_slow":
            ta = render_torques(lat, b, 2.0, 500, stable_rng("t"))
            tz = render_torques(other, b, 2.0, 500, stable_rng("t"))
            assert np.abs(ta - tz).max() > 1
    for b in BEHAVIORS:
        red = synthesize_trial("can_coke", b, 1, CFG)["vision"].astype(float)
        blue = synthesize_trial("ball_blue", b, 1, CFG)["vision"].astype(float)
        assert (red[..., 0] - red[..., 2]).mean() > (blue[..., 0] - blue[..., 2]).mean() + 10, b


def _visible(obj: str, **change) -> float:
    """Mean absolute difference between frames of the object and of the same scene without it (alpha
    0)."""
    lat = dataclasses.replace(object_latent(load_catalog().get(obj)), **change)
    with_obj = render_frames(lat, "look", 2, 32, 24, stable_rng("v")).astype(float)
    without = render_frames(dataclasses.replace(lat, alpha=0.0), "look", 2, 32, 24, stable_rng("v")).astype(float)
    return float(np.abs(with_obj - without).mean())


def test_size_shape_and_transparency_are_visible():
    assert _visible("bigstuffedanimal_bear") > 1.5 * _visible("smallstuffedanimal_chick")  # both brown
    clear = object_latent(load_catalog().get("bottle_google"))
    assert clear.alpha < 1 and _visible("bottle_google") < 0.6 * _visible("bottle_google", alpha=1.0)
    assert object_latent(load_catalog().get("cone_1")).shape == "cone"
    cone = _visible("cone_1")
    assert cone < _visible("cone_1", shape="box")  # a cone covers half its box


def test_trials_vary_and_seeds_reproduce():
    a = synthesize_trial("ball_blue", "tap", 1, CFG)
    b = synthesize_trial("ball_blue", "tap", 1, CFG)
    c = synthesize_trial("ball_blue", "tap", 2, CFG)
    d = synthesize_trial("ball_blue", "tap", 1, dataclasses.replace(CFG, seed=1))
    np.testing.assert_array_equal(a["vision"], b["vision"])
    np.testing.assert_array_equal(a["audio"], b["audio"])
    assert a["vision"].shape != c["vision"].shape or not np.array_equal(a["vision"], c["vision"])
    assert not np.array_equal(a["torques"][:, 1:], d["torques"][:, 1:])
    assert a["audio"].dtype == np.float32 and np.abs(a["audio"]).max() <= 1


def test_bad_sizes_are_clear_errors():
    assert parse_size("64x48") == (64, 48)
    with pytest.raises(ValueError, match="WIDTHxHEIGHT"):
        parse_size("64")
    with pytest.raises(ValueError, match="at least 8x8"):
        SynthConfig(width=4, height=4)
    with pytest.raises(ValueError, match="unknown format"):
        synthesize("/nonexistent", "hdf5", 5)


def test_cli_synthesize_then_check(tmp_path, capsys):
    out = tmp_path / "syn"
    rc = main(["data", "synthesize", "--out", str(out), "--objects", "5", "--behaviors", "look,tap",
               "--size", "24x16", "--seed", "3", "--time-scale", "0.1", "--audio-rate", "8000"])
    assert rc == 0
    summary = json.loads((out / "synthetic.json").read_text())
    assert summary["width"] == 24 and summary["seed"] == 3 and len(summary["objects"]) == 5
    assert "5 objects" in capsys.readouterr().out
    assert main(["data", "check", "--dataset", "binary", "--data", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["behaviors"]["tap"]["modalities"]["vision"]["shapes"] == [[16, 24, 3]]
    rc = main(["data", "synthesize", "--out", str(tmp_path / "raw"), "--format", "raw", "--objects", "1",
               "--behaviors", "look", "--size", "16x16"])
    assert rc == 0 and main(["data", "check", "--dataset", "raw", "--data", str(tmp_path / "raw"), "--json"]) == 0
