"""robocap's topics in rosbag2 bags (MCAP or sqlite3), through the `rosbags` library: pure functions, no node.

* :func:`serialize` / :func:`deserialize` convert the message types robocap records (JointState, Twist, Odometry,
  Image, CompressedImage, String, Header) between rclpy messages and the CDR bytes a bag stores (the rmw's own
  encoding, so raw subscription bytes go into a bag unchanged, as `ros2 bag record` does); rosbags provides the
  container, the message definitions (schemas, type hashes) and metadata.yaml.
* :class:`AtomicBagWriter` writes a bag into a temporary sibling and moves it into place with ``os.replace`` only
  when it is finalised, with the publishers' offered QoS in metadata.yaml so a stock ``ros2 bag play`` re-offers it.
* :func:`open_bag` / :func:`read_messages` read a bag in log-time order, renaming topics through a topic map.
* :func:`parse_topic_map` and :func:`remap_joint_state` apply ``FROM:=TO`` topic and joint maps (the joint map is
  parsed by robocap_data.stream.resample.parse_joint_map, as the live node does).
"""

from __future__ import annotations

import os
import shutil
import struct
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Final

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import CompressedImage, Image, JointState
from std_msgs.msg import Header, String

from robocap_data.bags.rosbag2_format import JazzyWriter
from robocap_msgs_py import topics
from robocap_msgs_py.config import parse_mapping
from robocap_msgs_py.files import temporary_sibling_directory
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_msgs_py.qos import EVENT_QOS, SENSOR_PUBLISHER_QOS

JOINT_STATE_TYPE: Final[str] = "sensor_msgs/msg/JointState"
TWIST_TYPE: Final[str] = "geometry_msgs/msg/Twist"
ODOMETRY_TYPE: Final[str] = "nav_msgs/msg/Odometry"
IMAGE_TYPE: Final[str] = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE: Final[str] = "sensor_msgs/msg/CompressedImage"
STRING_TYPE: Final[str] = "std_msgs/msg/String"
HEADER_TYPE: Final[str] = "std_msgs/msg/Header"

JOINT_STATES: Final[str] = topics.resolve(topics.JOINT_STATES)
BASE_VELOCITY: Final[str] = topics.resolve(topics.BASE_VELOCITY)
ODOMETRY: Final[str] = topics.resolve(topics.ODOMETRY)
HAND_CAMERA_IMAGE: Final[str] = topics.resolve(topics.HAND_CAMERA_IMAGE)
HAND_CAMERA_COMPRESSED: Final[str] = topics.resolve(topics.HAND_CAMERA_COMPRESSED)
GROUND_TRUTH: Final[str] = topics.resolve(topics.GROUND_TRUTH)
ACTION_BOUNDARY: Final[str] = topics.resolve(topics.ACTION_BOUNDARY)
"""Bags hold resolved names: robocap's topics as a graph in the default namespace (/robot) names them. A bag of
another namespace (or robot) is read through a topic map (`namespace_map`, `--topic-map`)."""

TOPIC_TYPES: Final[dict[str, str]] = {
    JOINT_STATES: JOINT_STATE_TYPE,
    BASE_VELOCITY: TWIST_TYPE,
    ODOMETRY: ODOMETRY_TYPE,
    HAND_CAMERA_IMAGE: IMAGE_TYPE,
    HAND_CAMERA_COMPRESSED: COMPRESSED_IMAGE_TYPE,
    GROUND_TRUTH: STRING_TYPE,
    ACTION_BOUNDARY: HEADER_TYPE,
}
"""Every topic robocap records or replays (by its name in the default namespace), with its standard message type."""
SENSOR_SOURCES: Final[dict[str, tuple[str, ...]]] = {
    "joint states": (JOINT_STATES,),
    "base motion": (BASE_VELOCITY, ODOMETRY),
    "camera": (HAND_CAMERA_IMAGE, HAND_CAMERA_COMPRESSED),
}
"""The three sources a bag must have for replay and training, each on at least one of its topics (a robot's own
streams: Odometry rather than a Twist, a CompressedImage rather than an Image)."""
SENSOR_TOPICS: Final[tuple[str, ...]] = tuple(t for source in SENSOR_SOURCES.values() for t in source)
EVENT_TOPICS: Final[tuple[str, ...]] = (GROUND_TRUTH, ACTION_BOUNDARY)
"""Optional topics (the simulator's ground truth and an executive's action boundaries)."""
DEFAULT_QOS: Final[dict[str, QoSProfile]] = {
    **{t: SENSOR_PUBLISHER_QOS for t in SENSOR_TOPICS}, **{t: EVENT_QOS for t in EVENT_TOPICS}
}
"""What robocap's simulator offers on each topic (used when the real publisher's QoS is unknown)."""

MESSAGE_CLASSES: Final[dict[str, type]] = {
    JOINT_STATE_TYPE: JointState, TWIST_TYPE: Twist, ODOMETRY_TYPE: Odometry, IMAGE_TYPE: Image,
    COMPRESSED_IMAGE_TYPE: CompressedImage, STRING_TYPE: String, HEADER_TYPE: Header,
}
STORAGES: Final[dict[str, StoragePlugin]] = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
BAG_VERSION: Final = 9
"""rosbag2 metadata version written (the one ROS 2 Jazzy writes)."""


class BagError(ValueError):
    """A bag that cannot be read or written as asked. ``str()`` is ``'BAG: problem; fix'``."""

    def __init__(self, path: str | os.PathLike[str], problem: str, fix: str = "") -> None:
        self.path = str(path)
        self.problem = problem
        self.fix = fix
        super().__init__(f"{self.path}: {problem}" + (f"; {fix}" if fix else ""))


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The rosbags type store of ROS 2 Jazzy's standard messages."""
    return get_typestore(Stores.ROS2_JAZZY)


# ------------------------------------------------------------------------------------- message conversion


def msgtype_of(msg: object) -> str:
    """The ROS type name ('sensor_msgs/msg/JointState') of a supported rclpy message."""
    for name, cls in MESSAGE_CLASSES.items():
        if isinstance(msg, cls):
            return name
    raise TypeError(f"unsupported message type {type(msg).__name__}; supported: {sorted(MESSAGE_CLASSES)}")


def serialize(msg: object) -> bytes:
    """CDR bytes of a supported rclpy message, exactly as the rmw puts them on the wire (and `ros2 bag record`
    stores them)."""
    msgtype_of(msg)
    return bytes(serialize_message(msg))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """The rclpy message stored as CDR `data` of type `msgtype`. Raises ValueError for bytes that do not parse.

    Decoded by the rmw, not by rosbags: Fast DDS pads empty float64 sequences (a JointState without velocity or
    effort) in a way rosbags' decoder rejects, while the rmw reads both its own and rosbags' encoding."""
    if msgtype not in MESSAGE_CLASSES:
        raise ValueError(f"unsupported message type {msgtype}; supported: {sorted(MESSAGE_CLASSES)}")
    if len(data) < 4 or bytes(data[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise ValueError(f"cannot decode a {msgtype}: not CDR (bad encapsulation header)")
    try:
        return deserialize_message(bytes(data), MESSAGE_CLASSES[msgtype])
    except Exception as exc:  # the rmw raises RuntimeError/RCLError subclasses on bad bytes
        raise ValueError(f"cannot decode a {msgtype}: {type(exc).__name__}: {exc}") from None


def header_stamp_ns(data: bytes | memoryview) -> int:
    """The header stamp (ns) of CDR bytes of a message whose first field is a std_msgs/Header (JointState, Image,
    Header), read without decoding the rest. Raises ValueError for bytes too short or not CDR."""
    if len(data) < 12 or bytes(data[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise ValueError("not CDR bytes of a stamped message")
    order = "<" if data[1] else ">"
    sec, nanosec = struct.unpack_from(order + "iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


# -------------------------------------------------------------------------------------------- QoS metadata


def _qos_time(duration: Duration | None) -> QosTime:
    ns = 0 if duration is None else int(duration.nanoseconds)
    return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def offered_qos(profile: QoSProfile) -> Qos:
    """A publisher's QoS profile in rosbag2 metadata form."""
    return Qos(
        history=QosHistory[HistoryPolicy(profile.history).name],
        depth=int(profile.depth),
        reliability=QosReliability[ReliabilityPolicy(profile.reliability).name],
        durability=QosDurability[DurabilityPolicy(profile.durability).name],
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=QosLiveliness[LivelinessPolicy(profile.liveliness).name],
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def qos_profile(qos: Qos) -> QoSProfile:
    """An rclpy profile re-offering a recorded publisher's QoS (history, depth, reliability, durability)."""
    history = HistoryPolicy[qos.history.name] if qos.history.name in HistoryPolicy.__members__ else \
        HistoryPolicy.KEEP_LAST
    reliability = ReliabilityPolicy[qos.reliability.name] if qos.reliability.name in \
        ReliabilityPolicy.__members__ else ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy[qos.durability.name] if qos.durability.name in DurabilityPolicy.__members__ \
        else DurabilityPolicy.VOLATILE
    return QoSProfile(history=history, depth=max(int(qos.depth), 1), reliability=reliability, durability=durability)


# ------------------------------------------------------------------------------------------------- writing


class AtomicBagWriter:
    """Writes a rosbag2 bag into a temporary sibling of `out`; :meth:`commit` finalises it and moves it in.

    Connections are added on first use (:meth:`write`), with the QoS the publisher offered. Leaving the context
    without :meth:`commit` (an exception) deletes the temporary bag, so nothing half-written ever sits at `out`.
    """

    def __init__(self, out: str | os.PathLike[str], storage: str = "mcap") -> None:
        self.out = Path(out).expanduser().absolute()
        if storage not in STORAGES:
            raise BagError(self.out, f"unknown storage {storage!r}", f"use one of {sorted(STORAGES)}")
        if self.out.exists() or self.out.is_symlink():
            raise BagError(self.out, "exists already", "choose another path or remove it")
        if not self.out.parent.is_dir():
            raise BagError(self.out, f"cannot be created: {self.out.parent} is not a directory",
                           "create the parent directory first")
        try:
            self._tmp_root = temporary_sibling_directory(self.out, "partial")
        except OSError as exc:
            raise BagError(self.out, f"cannot write next to it: {exc.strerror}",
                           "choose a path in a writable directory") from None
        # The bag directory gets its final name inside the temporary one, so its file names are final too.
        self._tmp = self._tmp_root / self.out.name
        self._writer = JazzyWriter(self._tmp, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._done = False

    @property
    def temporary_path(self) -> Path:
        """Where the bag is written until :meth:`commit`."""
        return self._tmp

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[QoSProfile] = ()) -> None:
        """Declare a topic (done by :meth:`write` on first use); `qos`: the publishers' offered profiles."""
        if topic in self._connections:
            return
        profiles = list(qos) or ([DEFAULT_QOS[topic]] if topic in DEFAULT_QOS else [])
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=[offered_qos(p) for p in profiles])
        self.counts[topic] = 0

    def write(self, topic: str, log_ns: int, data: bytes | memoryview, msgtype: str | None = None,
              qos: Sequence[QoSProfile] = ()) -> None:
        """Append one serialized message with its receive time (`log_ns`, ns since the epoch)."""
        if self._done:
            raise RuntimeError("AtomicBagWriter: write() after commit() or abort()")
        if topic not in self._connections:
            self.add_topic(topic, msgtype or TOPIC_TYPES[topic], qos)
        self._writer.write(self._connections[topic], int(log_ns), data)
        self.counts[topic] += 1

    def write_message(self, topic: str, log_ns: int, msg: object) -> None:
        """Append one rclpy message (serialized here)."""
        self.write(topic, log_ns, serialize(msg), msgtype_of(msg))

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def commit(self) -> Path:
        """Finalise the bag (index, metadata.yaml) and move it to `out`. Returns `out`."""
        if self._done:
            raise RuntimeError("AtomicBagWriter: commit() after commit() or abort()")
        try:
            self._writer.close()
            if self.out.exists():
                raise BagError(self.out, "appeared while recording", "choose another path")
            os.replace(self._tmp, self.out)
        except BaseException:
            self.abort()
            raise
        self._done = True
        shutil.rmtree(self._tmp_root, ignore_errors=True)
        return self.out

    def abort(self) -> None:
        """Delete everything written so far."""
        if not self._done:
            self._done = True
            try:
                self._writer.abort()
            finally:
                shutil.rmtree(self._tmp_root, ignore_errors=True)

    def __enter__(self) -> AtomicBagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.abort()


def write_bag(out: str | os.PathLike[str], messages: Iterable[tuple[str, int, object]],
              storage: str = "mcap") -> Path:
    """Write (topic, log time ns, rclpy message) triples into a new bag at `out`, atomically. Returns `out`."""
    with AtomicBagWriter(out, storage) as writer:
        for topic, log_ns, msg in messages:
            writer.write_message(topic, log_ns, msg)
        return writer.commit()


# ------------------------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag, named as in the bag and as robocap sees it (after the topic map)."""

    name: str
    robocap_name: str
    msgtype: str
    count: int
    qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagInfo:
    path: Path
    start_ns: int
    end_ns: int
    message_count: int
    topics: dict[str, BagTopic]
    """By robocap topic name (after the topic map)."""

    def missing_sources(self) -> list[str]:
        """The sensor sources (SENSOR_SOURCES) none of whose topics the bag has, as 'camera (/robot/..., ...)'."""
        return [f"{source} ({' or '.join(names)})" for source, names in SENSOR_SOURCES.items()
                if not any(t in self.topics for t in names)]

    def require_sources(self) -> None:
        """Raise BagError unless every sensor source has a topic in the bag, each of its standard type."""
        missing = self.missing_sources()
        if missing:
            have = ", ".join(sorted(t.name for t in self.topics.values())) or "none"
            raise BagError(self.path, f"no topic for {'; '.join(missing)} (the bag has: {have})",
                           "record it, or map your robot's topic onto it with topic_map FROM:=TO")
        self.require([t for t in SENSOR_TOPICS if t in self.topics])

    def require(self, wanted: Sequence[str]) -> None:
        """Raise BagError if a wanted robocap topic is missing or has another type."""
        for topic in wanted:
            if topic not in self.topics:
                have = ", ".join(sorted(t.name for t in self.topics.values())) or "none"
                raise BagError(self.path, f"missing topic {topic} (the bag has: {have})",
                               "record it, or map your robot's topic onto it with topic_map FROM:=TO")
            info = self.topics[topic]
            if topic in TOPIC_TYPES and info.msgtype != TOPIC_TYPES[topic]:
                raise BagError(self.path, f"topic {info.name} is a {info.msgtype}, expected {TOPIC_TYPES[topic]}",
                               "map a topic of the right type onto it with topic_map")


@dataclass(frozen=True)
class BagMessage:
    """One message read from a bag: robocap topic name, receive time, type, rclpy message."""

    topic: str
    bag_topic: str
    log_ns: int
    msgtype: str
    msg: Any


def _open_reader(path: Path) -> Reader:
    if not path.exists():
        raise BagError(path, "does not exist", "pass the directory `record` or `ros2 bag record` wrote")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # ReaderError, and assorted errors of corrupt files
        raise BagError(path, f"not a readable rosbag2 bag: {exc}",
                       "pass a rosbag2 directory (metadata.yaml + .mcap or .db3)") from None
    return reader


def open_bag(path: str | os.PathLike[str], topic_map: Mapping[str, str] | None = None) -> BagInfo:
    """What a bag holds; topics renamed by `topic_map` (bag name -> robocap name). Raises BagError."""
    p = Path(path)
    reader = _open_reader(p)
    try:
        return _info(p, reader, topic_map or {})
    finally:
        reader.close()


def _info(path: Path, reader: Reader, topic_map: Mapping[str, str]) -> BagInfo:
    found: dict[str, BagTopic] = {}
    for conn in reader.connections:
        name = topic_map.get(conn.topic, conn.topic)
        qos = tuple(getattr(conn.ext, "offered_qos_profiles", ()) or ())
        if name in found:
            old = found[name]
            if old.name != conn.topic:
                raise BagError(path, f"topics {old.name} and {conn.topic} both map to {name}",
                               "map only one of them with topic_map")
            found[name] = BagTopic(old.name, name, old.msgtype, old.count + conn.msgcount, old.qos + qos)
            continue
        found[name] = BagTopic(conn.topic, name, conn.msgtype, conn.msgcount, qos)
    return BagInfo(path, int(reader.start_time) if reader.message_count else 0,
                   int(reader.end_time) if reader.message_count else 0, int(reader.message_count), found)


def read_messages(path: str | os.PathLike[str], wanted: Sequence[str],
                  topic_map: Mapping[str, str] | None = None) -> Iterator[BagMessage]:
    """The bag's messages on the `wanted` robocap topics (after `topic_map`) in log-time order, as rclpy messages.
    Raises BagError for a bag that cannot be read or a message that does not decode."""
    p = Path(path)
    mapping = topic_map or {}
    reader = _open_reader(p)
    try:
        _info(p, reader, mapping)  # rejects a topic map that merges two topics
        connections = [c for c in reader.connections if mapping.get(c.topic, c.topic) in wanted
                       and c.msgtype in MESSAGE_CLASSES]
        try:
            for conn, log_ns, raw in reader.messages(connections=connections):
                name = mapping.get(conn.topic, conn.topic)
                try:
                    msg = deserialize(raw, conn.msgtype)
                except ValueError as exc:
                    raise BagError(p, f"topic {conn.topic}: message at log time {log_ns} ns: {exc}",
                                   "the bag is corrupt; record it again") from None
                yield BagMessage(name, conn.topic, int(log_ns), conn.msgtype, msg)
        except BagError:
            raise
        except Exception as exc:
            raise BagError(p, f"cannot read messages: {type(exc).__name__}: {exc}",
                           "the bag is truncated or corrupt; record it again") from None
    finally:
        reader.close()


# ------------------------------------------------------------------------------------------- name mapping


def parse_topic_map(entries: Sequence[str], what: str = "topic_map") -> dict[str, str]:
    """A topic map: every target must be one of robocap's topics (absolute, "/robot/joint_states", or relative,
    "joint_states"), every source absolute."""
    pairs = parse_mapping(entries, what, example="/my/joint_states:=/robot/joint_states")
    mapping = {source: topics.resolve(target) for source, target in pairs.items()}
    for i, (source, target) in enumerate(mapping.items()):
        if not source.startswith("/"):
            raise ValueError(f"{what}[{i}]: topic {source!r} must be absolute (start with '/')")
        if target not in TOPIC_TYPES:
            raise ValueError(f"{what}[{i}]: {target!r} is not a robocap topic; use one of {sorted(TOPIC_TYPES)}")
    return mapping


def namespace_map(namespace: str) -> dict[str, str]:
    """The topic map that reads a bag recorded in another namespace ("/robot2/joint_states" -> robocap's)."""
    return {topics.resolve(topics.relative(t), namespace): t for t in TOPIC_TYPES
            if topics.resolve(topics.relative(t), namespace) != t}


class UnknownJoints(ValueError):
    """A JointState that lacks model joints even after the joint map."""


def missing_joints_error(missing: Sequence[str], seen: Sequence[str], joint_map: Mapping[str, str],
                         where: str = "the message has") -> UnknownJoints:
    """The UnknownJoints for model joints `missing` when `seen` joint names were there: names a joint_map fix."""
    unmapped = [n for n in seen if n not in joint_map and n not in JOINT_NAMES]
    return UnknownJoints(f"model joints {list(missing)} are missing; {where} {list(seen)}; map yours, "
                         f"e.g. joint_map [\"{unmapped[0] if unmapped else 'your_joint'}:={missing[0]}\"]")


def remap_joint_state(msg: JointState, joint_map: Mapping[str, str], require_all: bool = True) -> JointState:
    """`msg` with names renamed by `joint_map` and reordered to the model's joint order (other joints after them).
    Raises UnknownJoints if a name appears twice, or (`require_all`) if model joints are missing; without
    `require_all` a message with some of the model's joints (a robot that splits them over several messages) is
    renamed as it is."""
    names = [joint_map.get(n, n) for n in msg.name]
    if len(set(names)) != len(names):
        raise UnknownJoints(f"joint names {list(msg.name)} give duplicates {names} after joint_map")
    missing = [n for n in JOINT_NAMES if n not in names]
    if missing and require_all:
        raise missing_joints_error(missing, list(msg.name), joint_map)
    order = [names.index(n) for n in JOINT_NAMES if n in names] + \
        [i for i, n in enumerate(names) if n not in JOINT_NAMES]

    def pick(values: Sequence[float]) -> list[float]:
        return [float(values[i]) for i in order] if len(values) == len(names) else []

    return JointState(header=msg.header, name=[names[i] for i in order], position=pick(msg.position),
                      velocity=pick(msg.velocity), effort=pick(msg.effort))
