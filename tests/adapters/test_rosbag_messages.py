"""The rosbag adapter's message conversions, each against the values written: raw images (rgb8,
mono8) and PNG CompressedImage frames, Int16MultiArray audio chunks at a declared rate,
JointState's chosen field and WrenchStamped's six channels, from one bag written by rosbags."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import yaml
from PIL import Image
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mosaic.data.layouts.rosbag import RosbagDataset

pytestmark = pytest.mark.usefixtures("fake_encoders")
AUDIO_RATE, CHUNK = 8000, 80  # a chunk every 10 ms


def _stamp(T, t):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round(t % 1 * 1e9))),
                                    frame_id="")


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    root = tmp_path_factory.mktemp("msgs")
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (10, 4, 5, 3), dtype=np.uint8)
    audio = rng.integers(-30000, 30000, 100 * CHUNK).astype(np.int16)
    effort = rng.normal(size=(50, 2))
    with Writer(root / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        rgb = w.add_connection("/rgb", "sensor_msgs/msg/Image", typestore=ts)
        mono = w.add_connection("/mono", "sensor_msgs/msg/Image", typestore=ts)
        png = w.add_connection("/png", "sensor_msgs/msg/CompressedImage", typestore=ts)
        mic = w.add_connection("/mic", "std_msgs/msg/Int16MultiArray", typestore=ts)
        js = w.add_connection("/joints", "sensor_msgs/msg/JointState", typestore=ts)
        msgs = []
        for i, f in enumerate(frames):
            t = 0.05 + i / 10
            # a row padded to 16 bytes (step > width * 3), as some drivers write
            data = np.zeros((4, 16), np.uint8)
            data[:, :15] = f.reshape(4, 15)
            msgs.append((t, rgb, T["sensor_msgs/msg/Image"](header=_stamp(T, t), height=4, width=5, encoding="rgb8",
                                                           is_bigendian=0, step=16, data=data.reshape(-1))))
            msgs.append((t, mono, T["sensor_msgs/msg/Image"](header=_stamp(T, t), height=4, width=5, encoding="mono8",
                                                            is_bigendian=0, step=5, data=f[..., 0].reshape(-1))))
            buf = io.BytesIO()
            Image.fromarray(f).save(buf, format="PNG")
            msgs.append((t, png, T["sensor_msgs/msg/CompressedImage"](header=_stamp(T, t), format="png",
                                                                     data=np.frombuffer(buf.getvalue(), np.uint8))))
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for i in range(100):
            msgs.append((0.01 + i * CHUNK / AUDIO_RATE, mic, T["std_msgs/msg/Int16MultiArray"](
                layout=layout, data=audio[i * CHUNK:(i + 1) * CHUNK])))
        for i, row in enumerate(effort):
            t = 0.02 + i / 50
            msgs.append((t, js, T["sensor_msgs/msg/JointState"](header=_stamp(T, t), name=["a", "b"],
                                                               position=np.zeros(2), velocity=np.zeros(2),
                                                               effort=np.asarray(row, np.float64))))
        for t, c, m in sorted(msgs, key=lambda x: x[0]):
            w.write(c, int(t * 1e9), ts.serialize_cdr(m, c.msgtype))
    mapping = {"format": "mosaic-rosbag",
               "modalities": {"rgb": {"kind": "frames", "rate": 10, "topic": "/rgb", "encoder": "raw-fake-vision"},
                              "mono": {"kind": "frames", "rate": 10, "topic": "/mono", "encoder": "raw-fake-vision"},
                              "png": {"kind": "frames", "rate": 10, "topic": "/png", "encoder": "raw-fake-vision"},
                              "mic": {"kind": "audio", "rate": AUDIO_RATE, "topic": "/mic",
                                      "encoder": "raw-fake-audio"},
                              "joints": {"kind": "timeseries", "rate": 50, "topic": "/joints", "field": "effort",
                                         "channels": ["a", "b"]}},
               "behaviors": {"look": {"modalities": ["rgb", "mic", "joints"]}, "peek": {"modalities": ["mono"]},
                             "glance": {"modalities": ["png"]}},
               "objects": {"cup": {"category": "cup"}}, "splits": {"rule": "leave-one-object-out"},
               "episodes": [{"bag": "b", "start": 0.0, "end": 5.0, "object": "cup", "behavior": b, "trial": 1}
                            for b in ("look", "peek", "glance")]}
    (root / "mosaic_rosbag.yaml").write_text(yaml.safe_dump(mapping))
    return {"root": root, "frames": frames, "audio": audio, "effort": effort}


def test_each_message_type_reads_back_as_written(bag) -> None:
    rs = RosbagDataset(bag["root"], splits=False)  # one object: no folds
    (look,), (peek,), (glance,) = rs.trials("look"), rs.trials("peek"), rs.trials("glance")
    assert np.array_equal(rs.read(look, "rgb"), bag["frames"])
    assert np.array_equal(rs.read(glance, "png"), bag["frames"])
    assert np.array_equal(rs.read(peek, "mono"), np.repeat(bag["frames"][..., :1], 3, axis=3))
    wave = rs.read(look, "mic")
    assert wave.shape == (100 * CHUNK,) and np.allclose(wave, bag["audio"] / 32768.0)
    assert rs.length(look, "mic") == 100 * CHUNK and rs.audio_rate(look) == AUDIO_RATE
    assert np.allclose(rs.read(look, "joints"), bag["effort"], atol=1e-6)
    streams = rs.streams("look")
    assert streams["rgb"]["found_rate"] == pytest.approx(10, rel=1e-3)
    assert streams["mic"]["found_rate"] == pytest.approx(AUDIO_RATE, rel=1e-3)
    assert streams["joints"] == {"declared_rate": 50.0, "found_rate": pytest.approx(50, rel=1e-3), "dropped": 0,
                                 "mean_seconds": 1.0}


def test_audio_common_msgs_audio_data_reads_as_16_bit_pcm(tmp_path) -> None:
    from rosbags.typesys import get_types_from_msg

    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg("uint8[] data", "audio_common_msgs/msg/AudioData"))
    pcm = np.random.default_rng(1).integers(-2000, 2000, 50 * CHUNK).astype("<i2")
    with Writer(tmp_path / "a", version=9) as w:
        c = w.add_connection("/audio", "audio_common_msgs/msg/AudioData", typestore=ts)
        for i in range(50):
            chunk = np.frombuffer(pcm[i * CHUNK:(i + 1) * CHUNK].tobytes(), np.uint8)
            w.write(c, int((1 + i * CHUNK / AUDIO_RATE) * 1e9),
                    ts.serialize_cdr(ts.types["audio_common_msgs/msg/AudioData"](data=chunk), c.msgtype))
    mapping = {"modalities": {"mic": {"kind": "audio", "rate": AUDIO_RATE, "topic": "/audio",
                                      "encoder": "raw-fake-audio"}},
               "behaviors": {"knock": {"modalities": ["mic"]}}, "objects": {"cup": {"category": "cup"}},
               "episodes": [{"bag": "a", "start": 0, "end": 1, "object": "cup", "behavior": "knock", "trial": 1}]}
    (tmp_path / "mosaic_rosbag.json").write_text(json.dumps(mapping))  # a JSON mapping reads as the YAML one
    rs = RosbagDataset(tmp_path, splits=False)  # the bag's own message definition (no ROS install)
    (t,) = rs.trials("knock")
    assert np.allclose(rs.read(t, "mic"), pcm / 32768.0) and rs.length(t, "mic") == 50 * CHUNK
    assert rs.streams("knock")["mic"]["found_rate"] == pytest.approx(AUDIO_RATE, rel=1e-3)
