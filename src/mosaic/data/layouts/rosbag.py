"""The ``rosbag`` adapter: ROS 2 bags (sqlite3 or mcap storage) and plain MCAP files read with
``rosbags`` (no ROS install), topics mapped to modalities and trials cut from the bags by
``mosaic_rosbag.yaml``.

::

    format: mosaic-rosbag
    modalities:
      cam: {kind: frames, rate: 10, topic: /camera/image_raw}     # sensor_msgs/Image, CompressedImage
      mic: {kind: audio, rate: 16000, topic: /audio}              # Float32/Int16MultiArray, AudioData
      wrench: {kind: timeseries, rate: 50, topic: /wrench, channels: [fx, fy, fz, tx, ty, tz]}
      joints: {kind: timeseries, rate: 50, topic: /joint_states, field: effort, channels: [j1, j2]}
    behaviors: {...}; objects: {...}; property_types: [...]; splits: {...}
    episodes:                                 # windows in seconds from the bag's first message
      - {bag: run_1, start: 0.0, end: 2.5, object: mug_a, behavior: squeeze, trial: 1}
    # or, instead of episodes: trials marked in the bags by std_msgs/String messages
    # "start <object> <behavior> <trial>" ... "end"
    markers: {topic: /mosaic/trial, bags: [run_1, run_2.mcap]}

A message's time is its header stamp where it has one, else the bag's receive time (windows are cut
by receive time); the rate the stamps give is checked against the declared one. Every bag, topic
and window the mapping names is checked when the dataset is opened; the defects are named together.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from mosaic.data.layouts.mapping import Episode, MappedDataset, Probe, measured_rate
from mosaic.data.layouts.recordings import RecordingError, Source, inside, stat_identity
from mosaic.data.layouts.spec import SpecError
from mosaic.extras import require

FORMAT = "rosbag"
#: the message types each kind reads (the short name, package left out)
TYPES = {"frames": ("Image", "CompressedImage"),
         "audio": ("Float32MultiArray", "Float64MultiArray", "Int16MultiArray", "AudioData"),
         "timeseries": ("WrenchStamped", "Wrench", "JointState", "Float32MultiArray", "Float64MultiArray"),
         "vector": ("Float32MultiArray", "Float64MultiArray")}
JOINT_FIELDS = ("position", "velocity", "effort")


def _short(msgtype: str) -> str:
    return msgtype.rsplit("/", 1)[-1]


def _open(path: Path):
    return require("rosbags.highlevel", "data", "the rosbag layout").AnyReader([path])


def _image(msg, msgtype: str) -> np.ndarray:
    """``(H, W, 3)`` uint8 of an Image (rgb8, bgr8, rgba8, bgra8, mono8) or CompressedImage (JPEG,
    PNG)."""
    if _short(msgtype) == "CompressedImage":
        from PIL import Image

        with Image.open(io.BytesIO(bytes(msg.data))) as im:
            return np.asarray(im.convert("RGB"), np.uint8)
    enc = msg.encoding.lower()
    ch = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}.get(enc)
    if ch is None:
        raise ValueError(f"image encoding {msg.encoding!r} is not read (rgb8, bgr8, rgba8, bgra8, mono8)")
    rows = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)
    a = rows[:, :msg.width * ch].reshape(msg.height, msg.width, ch)
    if ch == 1:
        return np.repeat(a, 3, axis=2)
    return np.ascontiguousarray(a[..., [2, 1, 0]] if enc.startswith("bgr") else a[..., :3])


def _values(msg, msgtype: str, field: str | None) -> np.ndarray:
    """The numbers of one message as a row (time series, vector) or samples (audio)."""
    t = _short(msgtype)
    if t in ("WrenchStamped", "Wrench"):
        w = msg.wrench if t == "WrenchStamped" else msg
        return np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z], np.float64)
    if t == "JointState":
        return np.asarray(getattr(msg, field or "position"), np.float64)
    if t == "Int16MultiArray":
        return np.asarray(msg.data, np.float32) / 32768.0
    if t == "AudioData":  # 16-bit little-endian PCM
        return np.frombuffer(bytes(msg.data), "<i2").astype(np.float32) / 32768.0
    return np.asarray(msg.data, np.float64)


def _stamp(msg, log_ns: int) -> float:
    header = getattr(msg, "header", None)
    if header is not None and (header.stamp.sec or header.stamp.nanosec):
        return header.stamp.sec + header.stamp.nanosec * 1e-9
    return log_ns * 1e-9


class RosbagDataset(MappedDataset):
    """Trials cut from ROS 2 bags and MCAP files (time windows or marker messages) by a mapping."""

    format = FORMAT
    source_fields = frozenset({"bag", "start", "end"})
    modality_fields = frozenset({"topic", "field"})
    top_fields = frozenset({"markers"})

    @staticmethod
    def _describe(entry: dict) -> str:
        return f"bag {entry.get('bag')!s:.80}, {entry.get('start')!s:.12}-{entry.get('end')!s:.12} s"

    @classmethod
    def _episode_entries(cls, root: Path, doc: dict) -> list:
        markers = doc.get("markers")
        if markers is None:
            return doc.get("episodes")
        if "episodes" in doc:
            raise SpecError(f"{root}: mosaic_{FORMAT}: give episodes or markers, not both")
        if not isinstance(markers, dict) or not isinstance(markers.get("topic"), str) \
                or not isinstance(markers.get("bags"), list) or not markers["bags"]:
            raise SpecError(f"{root}: mosaic_{FORMAT}: markers: must be {{topic: /a/topic, bags: [bag, ...]}}")
        return [e for bag in markers["bags"] for e in marked_episodes(root, bag, markers["topic"])]

    def _bag(self, ep: Episode) -> Path:
        return self.root / ep.source["bag"]

    def _reader(self, path: Path):
        """The bag at ``path``, opened once per dataset (opening parses its metadata and message
        definitions: most of the cost of reading one trial's window)."""
        readers = self.__dict__.setdefault("_readers", {})
        if path not in readers:
            r = _open(path)
            r.open()
            readers[path] = r
        return readers[path]

    def close(self) -> None:
        """Close the bags this dataset opened (they are reopened when read again)."""
        for r in self.__dict__.pop("_readers", {}).values():
            r.close()

    def __del__(self) -> None:
        self.close()

    def __getstate__(self) -> dict:  # open bags stay in the process that opened them
        return {k: v for k, v in self.__dict__.items() if k != "_readers"}

    def _check_sources(self) -> list[str]:
        defects = []
        for m, src in self.sources.items():
            kind = self.specs[m].kind
            if not isinstance(src.get("topic"), str) or not src["topic"]:
                defects.append(f"modalities.{m}.topic: every modality needs its topic")
            if "field" in src and src["field"] not in JOINT_FIELDS:
                defects.append(f"modalities.{m}.field: one of {', '.join(JOINT_FIELDS)} (a JointState's), got "
                               f"{src['field']!r:.40}")
            if kind == "frames" and "field" in src:
                defects.append(f"modalities.{m}.field: frames take no field")
        if defects:
            return defects
        topics: dict[str, dict[str, str] | None] = {}
        for ep in self.episodes:
            defects += self._check_episode(ep, topics)
        return defects

    def _check_episode(self, ep: Episode, topics: dict) -> list[str]:
        bag, start, end = ep.source.get("bag"), ep.source.get("start"), ep.source.get("end")
        if not isinstance(bag, str) or not bag:
            return [f"{ep.where}: bag must be a path inside the dataset folder"]
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) for v in (start, end)) \
                or not 0 <= start < end:
            return [f"{ep.where}: start and end must be seconds from the bag's start, 0 <= start < end"]
        path = self._bag(ep)
        if not path.exists():
            return [f"{ep.where}: {path} does not exist"]
        if not inside(path, self.root):
            return [f"{ep.where}: {path} links outside the dataset root {self.root} (refused)"]
        if bag not in topics:
            try:
                with _open(path) as r:
                    topics[bag] = ({c.topic: c.msgtype for c in r.connections}, (r.end_time - r.start_time) * 1e-9)
            except Exception as e:  # rosbags raises its own errors for unreadable storage
                topics[bag] = None
                return [f"{ep.where}: {path} is not a readable ROS 2 bag or MCAP file ({type(e).__name__}: {e})"]
        if topics[bag] is None:
            return [f"{ep.where}: {path} is not readable (above)"]
        have, duration = topics[bag]
        out = []
        if start > duration + 1e-3:
            out.append(f"{ep.where}: starts after the bag ends ({duration:.3f} s)")
        for m in self.modalities(ep.behavior):
            topic, kind = self.sources[m]["topic"], self.specs[m].kind
            if topic not in have:
                out.append(f"{ep.where}: {m}: topic {topic} does not exist in {bag} (topics there: "
                           f"{', '.join(sorted(have)) or 'none'})")
            elif _short(have[topic]) not in TYPES[kind]:
                out.append(f"{ep.where}: {m}: topic {topic} carries {have[topic]}, not a {kind} message "
                           f"({', '.join(TYPES[kind])})")
        return out

    def _messages(self, ep: Episode, modality: str) -> list[tuple[float, object, str]]:
        """``(time in seconds, message, type)`` of the modality's topic in the episode's window."""
        topic = self.sources[modality]["topic"]
        r = self._reader(self._bag(ep))
        conns = [c for c in r.connections if c.topic == topic]
        t0 = r.start_time + int(round(ep.source["start"] * 1e9))
        t1 = r.start_time + int(round(ep.source["end"] * 1e9))
        return [(_stamp(msg, ns), msg, c.msgtype) for c, ns, raw in r.messages(conns, start=t0, stop=t1)
                for msg in (r.deserialize(raw, c.msgtype),)]

    def _probe(self, ep: Episode, modality: str) -> Probe:
        kind = self.specs[modality].kind
        try:
            msgs = self._messages(ep, modality)
        except Exception as e:  # a corrupt chunk or message
            return Probe(problem=f"{self.sources[modality]['topic']}: unreadable ({type(e).__name__}: {e})")
        topic = self.sources[modality]["topic"]
        if not msgs:
            return Probe(problem=f"no {topic} message in the window")
        stamps = np.array([t for t, _, _ in msgs])
        if kind == "audio":
            sizes = [len(_values(m, ty, None)) for _, m, ty in msgs]
            n = int(sum(sizes))
            rate = (n - sizes[-1]) / (stamps[-1] - stamps[0]) if len(msgs) > 2 and stamps[-1] > stamps[0] else None
            return Probe(n, None if n else f"{topic}: no samples", rate)
        if kind == "timeseries":
            widths = {len(_values(m, ty, self.sources[modality].get("field"))) for _, m, ty in msgs}
            if widths != {self.channels(modality)}:
                return Probe(problem=f"{topic}: messages of {sorted(widths)} values, declared "
                             f"{self.channels(modality)} channels (modalities.{modality}.channels)")
        rate, dropped = measured_rate(stamps)
        return Probe(len(msgs), None, rate if kind != "vector" else None, dropped if kind != "vector" else 0)

    def _read(self, ep: Episode, modality: str) -> np.ndarray:
        kind, field = self.specs[modality].kind, self.sources[modality].get("field")
        msgs = self._messages(ep, modality)
        if not msgs:
            raise RecordingError(f"{ep.where}: no {self.sources[modality]['topic']} message in the window", "corrupt")
        if kind == "frames":
            frames = [_image(m, ty) for _, m, ty in msgs]
            if len({f.shape for f in frames}) > 1:
                raise RecordingError(f"{ep.where}: {modality}: frames of several sizes "
                                     f"{sorted({f.shape for f in frames})}", "corrupt")
            return np.stack(frames)
        if kind == "audio":
            return np.concatenate([_values(m, ty, None) for _, m, ty in msgs]).astype(np.float32)
        if kind == "vector":
            return _values(msgs[0][1], msgs[0][2], field).astype(np.float32)
        return np.stack([_values(m, ty, field) for _, m, ty in msgs]).astype(np.float32)

    def _source(self, ep: Episode, modality: str) -> Source:
        path = self._bag(ep)
        files = sorted(path.iterdir()) if path.is_dir() else [path]
        ident = ";".join(stat_identity(f) for f in files if f.is_file())
        return Source(path, f"{ident}:{self.sources[modality]['topic']}:{ep.source['start']}:{ep.source['end']}",
                      f"{ep.index}#{modality}")


def marked_episodes(root: Path, bag, topic: str) -> list[dict]:
    """The episode entries a bag's marker topic gives: std_msgs/String ``start <object> <behavior>
    <trial>`` ... ``end``; a malformed, unclosed or nested marker is an error naming the bag, the
    topic, the message's time and text."""
    path = Path(root) / str(bag)
    where = f"{path}: marker topic {topic}"
    if not isinstance(bag, str) or not path.exists() or not inside(path, Path(root)):
        raise SpecError(f"{where}: no such bag inside the dataset folder")
    out, open_ = [], None
    with _open(path) as r:
        conns = [c for c in r.connections if c.topic == topic]
        if not conns:
            raise SpecError(f"{where}: the topic does not exist in the bag (topics there: "
                            f"{', '.join(sorted({c.topic for c in r.connections})) or 'none'})")
        for c, ns, raw in r.messages(conns):
            text = str(getattr(r.deserialize(raw, c.msgtype), "data", "")).strip()
            at = (ns - r.start_time) * 1e-9
            words = text.split()
            if len(words) == 4 and words[0] == "start" and words[3].isdigit() and open_ is None:
                open_ = {"bag": bag, "start": round(at, 9), "object": words[1], "behavior": words[2],
                         "trial": int(words[3])}
            elif words == ["end"] and open_ is not None:
                out.append({**open_, "end": round(at, 9)})
                open_ = None
            else:
                state = "inside an open trial" if open_ is not None else "with no trial open"
                raise SpecError(f"{where}: message at {at:.3f} s {text!r:.80} {state} (expected 'start <object> "
                                "<behavior> <trial>' then 'end')")
    if open_ is not None:
        raise SpecError(f"{where}: the trial started at {open_['start']:.3f} s is never ended")
    return out
