"""Bad input to the hdf5 and rosbag adapters: each mapping is checked before anything runs, and
every defect names the file, the episode (demo, bag window) and the key or topic; ``mosaic data
check`` reports the rates the timestamps give against the declared ones, and dropped messages."""

from __future__ import annotations

import contextlib
import io

import h5py
import lab_files as lf
import pytest
import yaml
from fakes import FAKES

from mosaic.cli import main
from mosaic.data.layouts.hdf5 import Hdf5Dataset
from mosaic.data.layouts.rosbag import RosbagDataset
from mosaic.data.layouts.spec import SpecError

VISION = FAKES["vision_encoder"]
pytestmark = pytest.mark.usefixtures("fake_encoders")


def edit(path, change) -> None:
    doc = yaml.safe_load(path.read_text())
    change(doc)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def check(layout, data) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["data", "check", "--dataset", layout, "--data", str(data)])
    return rc, out.getvalue()


@pytest.fixture()
def robomimic(tmp_path):
    return lf.write_robomimic(tmp_path / "h5", VISION)


@pytest.fixture(scope="module")
def bag_root(tmp_path_factory):
    return lf.write_rosbags(tmp_path_factory.mktemp("bags") / "bags", VISION)


def test_hdf5_keys_and_demos_that_do_not_exist_are_named_together_before_anything_is_read(robomimic) -> None:
    def change(doc):
        doc["modalities"]["wrench"]["key"] = "obs/ft_wrnch"
        doc["episodes"][0]["demo"] = "demo_99"
    edit(robomimic / "mosaic_hdf5.yaml", change)
    with pytest.raises(SpecError) as e:
        Hdf5Dataset(robomimic)
    msg = str(e.value)
    assert "mosaic_hdf5.yaml" in msg and "episodes[0] (file squeeze.hdf5, demo demo_99): squeeze.hdf5 has no " \
        "data/demo_99" in msg
    assert "episodes[1] (file slide.hdf5, demo demo_0): wrench: key data/demo_0/obs/ft_wrnch does not exist in " \
        "slide.hdf5" in msg
    assert "48 defect(s)" in msg and msg.count("does not exist") == 19  # each named; 20 shown, "(+28)"
    assert msg.endswith("... (+28)")
    rc, out = check("hdf5", robomimic)
    assert rc != 0 and "demo_99" in out and "ft_wrnch" in out


def test_a_demo_the_mapping_leaves_out_is_reported_and_a_missing_file_named(robomimic) -> None:
    edit(robomimic / "mosaic_hdf5.yaml", lambda doc: doc["episodes"].pop(1))  # slide's demo_0
    rs = Hdf5Dataset(robomimic)
    assert rs.issues("slide").excluded == ["demo_0 of slide.hdf5 (not in the mapping)"]
    assert len(rs.trials("slide")) == 23
    edit(robomimic / "mosaic_hdf5.yaml", lambda doc: doc["episodes"][0].update(file="gone.hdf5"))
    with pytest.raises(SpecError, match=r"episodes\[0\] \(file gone.hdf5, demo demo_0\): .*gone.hdf5 does not exist"):
        Hdf5Dataset(robomimic)


def test_a_rate_the_timestamps_disagree_with_leaves_the_trials_out_named(robomimic) -> None:
    edit(robomimic / "mosaic_hdf5.yaml", lambda doc: doc["modalities"]["wrench"].update(rate=25))
    rs = Hdf5Dataset(robomimic)
    bad = rs.issues("slide").defective
    assert len(bad) == 24 and rs.trials("slide") == []
    assert "(file slide.hdf5, demo demo_" in bad[0] and "wrench: its timestamps give 50 Hz, declared 25" in bad[0]


@pytest.mark.parametrize(("change", "match"), [
    (lambda d: d["modalities"]["cam"].update(keys="x"), r"modalities.cam: unknown fields keys"),
    (lambda d: d["episodes"][0].update(behavior="poke"), r"episodes\[0\] .*behavior: 'poke' is not in 'behaviors'"),
    (lambda d: d["episodes"][0].update(object="cup_1"), r"episodes\[0\] .*object: 'cup_1' is not in 'objects'"),
    (lambda d: d["episodes"][2].update(trial=1),
     r"episodes\[2\] .*: brick_1 squeeze trial 1 is also episodes\[0\] \(file squeeze.hdf5, demo demo_0\)"),
    (lambda d: d["modalities"]["wrench"].update(rate=0), r"modalities.wrench.rate: must be a positive number"),
    (lambda d: d.update(epsiodes=[]), r"\(top level\): unknown fields epsiodes"),
])
def test_mapping_defects_name_the_file_and_the_field(robomimic, change, match) -> None:
    edit(robomimic / "mosaic_hdf5.yaml", change)
    with pytest.raises(SpecError, match=match):
        Hdf5Dataset(robomimic)
    rc, out = check("hdf5", robomimic)
    assert rc != 0 and "mosaic_hdf5.yaml" in out and "Traceback" not in out


def test_a_bag_topic_that_does_not_exist_is_named_with_the_bag_and_its_topics(bag_root, tmp_path) -> None:
    doc = yaml.safe_load((bag_root / "mosaic_rosbag.yaml").read_text())
    doc["modalities"]["wrench"]["topic"] = "/ft_sensor"
    with pytest.raises(SpecError) as e:
        RosbagDataset(bag_root, mapping=doc, path=bag_root / "mosaic_rosbag.yaml")
    assert "episodes[0] (bag squeeze_bag, 0.0-" in str(e.value)
    assert "wrench: topic /ft_sensor does not exist in squeeze_bag (topics there: /camera, /wrench)" in str(e.value)


def test_a_rate_the_header_stamps_disagree_with_is_named(bag_root) -> None:
    doc = yaml.safe_load((bag_root / "mosaic_rosbag.yaml").read_text())
    doc["modalities"]["wrench"]["rate"] = 100
    rs = RosbagDataset(bag_root, mapping=doc, path=bag_root / "mosaic_rosbag.yaml")
    bad = rs.issues("slide").defective
    assert len(bad) == 24 and "(bag slide_bag, " in bad[0] and "its timestamps give 50 Hz, declared 100" in bad[0]


def test_data_check_counts_dropped_messages_and_the_rates_found(tmp_path) -> None:
    names = lf.objects()
    rows = [(o, "slide", k, sig) for o, k, sig in lf.trials_of(names)]
    root = tmp_path / "lossy"
    root.mkdir()
    episodes = lf.write_bag(root / "slide_bag", rows, drop=frozenset({10, 11, 12, 40}))
    doc = {"format": "mosaic-rosbag", "modalities": {"wrench": {"kind": "timeseries", "rate": 50, "topic": "/wrench",
                                                                 "channels": lf.CHANNELS}},
           "behaviors": {"slide": {"modalities": ["wrench"]}}, "episodes": episodes, **lf.catalog_part(names)}
    (root / "mosaic_rosbag.yaml").write_text(yaml.safe_dump(doc))
    rc, out = check("rosbag", root)
    assert rc == 0 and "slide: 24 of 24 trials usable" in out
    assert "wrench: declared 50 Hz, found 50 Hz, 96 dropped" in out  # 4 per trial
    assert "slide: wrench: 96 messages missing (gaps in its timestamps)" in out


def test_malformed_markers_are_named_with_bag_topic_time_and_text(tmp_path) -> None:
    names = lf.objects()
    root = lf.write_rosbags(tmp_path / "m", VISION, names=names, markers=True)
    edit(root / "mosaic_rosbag.yaml", lambda d: d["markers"].update(topic="/markers"))
    with pytest.raises(SpecError, match=r"squeeze_bag: marker topic /markers: the topic does not exist in the bag "
                                        r"\(topics there: /camera, /mosaic/trial, /wrench\)"):
        RosbagDataset(root)
    from rosbags.rosbag2 import Writer

    bad = tmp_path / "m" / "bad_bag"
    ts = lf._typestore()
    with Writer(bad, version=9) as w:
        c = w.add_connection("/mosaic/trial", "std_msgs/msg/String", typestore=ts)
        w.write(c, 10**9, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="begin sponge_1"), c.msgtype))
    edit(root / "mosaic_rosbag.yaml", lambda d: d["markers"].update(topic="/mosaic/trial", bags=["bad_bag"]))
    with pytest.raises(SpecError, match=r"bad_bag: marker topic /mosaic/trial: message at 0.000 s 'begin sponge_1' "
                                        r"with no trial open"):
        RosbagDataset(root)


def test_an_hdf5_frames_dataset_of_the_wrong_dtype_is_a_named_defect(robomimic) -> None:
    with h5py.File(robomimic / "squeeze.hdf5", "a") as h:
        a = h["data/demo_3/obs/agentview_image"][()]
        del h["data/demo_3/obs/agentview_image"]
        h["data/demo_3/obs/agentview_image"] = a.astype("float32") / 255
    rs = Hdf5Dataset(robomimic)
    (bad,) = rs.issues("squeeze").defective
    assert "demo demo_3" in bad and "data/demo_3/obs/agentview_image: frames must be (T, H, W, 3) uint8" in bad
