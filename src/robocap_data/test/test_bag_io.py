"""rosbag2 reading/writing of robocap's topics (robocap_data.bags.io): tiny bags made here, no ROS graph."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Twist
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, String

from robocap_data.bags import io as bag_io
from robocap_data.bags import io as bag_topics
from robocap_data.bags.io import (
    AtomicBagWriter,
    BagError,
    UnknownJoints,
    open_bag,
    parse_topic_map,
    read_messages,
    remap_joint_state,
    write_bag,
)
from robocap_data.stream.resample import parse_joint_map
from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, array_to_twist, ns_to_stamp
from robocap_msgs_py.frame_layout import JOINT_NAMES

T0 = 1_700_000_000_000_000_000


def _image(seed: int = 0) -> Image:
    pixels = np.random.default_rng(seed).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    return array_to_image(pixels, ns_to_stamp(T0 + 7), "hand_camera_frame")


def _messages() -> list[tuple[str, object]]:
    joints = array_to_joint_state(np.linspace(-1.0, 1.0, 9), ns_to_stamp(T0 + 7))
    with_velocity = array_to_joint_state(np.arange(9.0), ns_to_stamp(T0 + 8))
    with_velocity.effort = [0.5] * 9
    return [
        (bag_topics.JOINT_STATES, joints),
        (bag_topics.JOINT_STATES, with_velocity),
        (bag_topics.BASE_VELOCITY, array_to_twist(np.array([0.1, -0.2, 0.3]))),
        (bag_topics.HAND_CAMERA_IMAGE, _image()),
        (bag_topics.GROUND_TRUTH, String(data='{"index":0,"kind":"bring"}')),
        (bag_topics.ACTION_BOUNDARY, Header(stamp=ns_to_stamp(T0 + 7), frame_id="0")),
    ]


@pytest.mark.parametrize("index", range(6))
def test_each_message_type_round_trips_through_cdr(index: int) -> None:
    _, msg = _messages()[index]
    data = bag_io.serialize(msg)
    assert bag_io.deserialize(data, bag_io.msgtype_of(msg)) == msg


def test_cdr_is_standard_rosbags_reads_it_and_rmw_reads_rosbags_encoding() -> None:
    store = bag_io.typestore()
    image = _image(3)
    decoded = store.deserialize_cdr(bag_io.serialize(image), bag_io.IMAGE_TYPE)
    assert (decoded.width, decoded.height, decoded.encoding) == (160, 120, "rgb8")
    assert bytes(decoded.data) == bytes(image.data)
    twist = store.deserialize_cdr(bag_io.serialize(array_to_twist(np.array([1.0, 2.0, 3.0]))), bag_io.TWIST_TYPE)
    assert (twist.linear.x, twist.linear.y, twist.angular.z) == (1.0, 2.0, 3.0)
    # A JointState written by another tool (rosbags' encoding of empty velocity/effort) reads back too.
    types = store.types
    other = types[bag_io.JOINT_STATE_TYPE](
        header=types[bag_io.HEADER_TYPE](stamp=types["builtin_interfaces/msg/Time"](sec=5, nanosec=6), frame_id=""),
        name=list(JOINT_NAMES), position=np.arange(9.0), velocity=np.zeros(0), effort=np.zeros(0))
    msg = bag_io.deserialize(store.serialize_cdr(other, bag_io.JOINT_STATE_TYPE), bag_io.JOINT_STATE_TYPE)
    assert list(msg.name) == list(JOINT_NAMES) and list(msg.position) == list(range(9))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 6)


def test_bad_cdr_bytes_raise_value_error() -> None:
    data = bag_io.serialize(_messages()[0][1])
    for bad in (data[:40], b"\x07\x07\x00\x00" + data[4:], b""):
        with pytest.raises(ValueError, match="cannot decode"):
            bag_io.deserialize(bad, bag_io.JOINT_STATE_TYPE)


def test_header_stamp_is_read_from_the_bytes() -> None:
    for _, msg in _messages():
        if isinstance(msg, JointState | Image | Header):
            stamp = msg.stamp if isinstance(msg, Header) else msg.header.stamp
            assert bag_io.header_stamp_ns(bag_io.serialize(msg)) == stamp.sec * 10**9 + stamp.nanosec


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip_keeps_messages_log_times_and_qos(tmp_path: Path, storage: str) -> None:
    messages = _messages()
    out = tmp_path / "bag"
    with AtomicBagWriter(out, storage) as writer:
        for i, (topic, msg) in enumerate(messages):
            writer.write_message(topic, T0 + 1000 * (len(messages) - i), msg)  # log times out of write order
        assert not out.exists() and writer.temporary_path.exists()
        writer.commit()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no temporary sibling left
    read = list(read_messages(out, list(bag_io.TOPIC_TYPES)))
    assert [m.log_ns for m in read] == sorted(T0 + 1000 * (i + 1) for i in range(len(messages)))
    assert [(m.topic, m.msg) for m in reversed(read)] == messages  # log-time order
    info = open_bag(out)
    assert info.message_count == len(messages)
    assert {t: i.count for t, i in info.topics.items()} == {
        bag_topics.JOINT_STATES: 2, bag_topics.BASE_VELOCITY: 1, bag_topics.HAND_CAMERA_IMAGE: 1,
        bag_topics.GROUND_TRUTH: 1, bag_topics.ACTION_BOUNDARY: 1}
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == storage
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert qos[bag_topics.JOINT_STATES][0]["reliability"] == "reliable"
    assert qos[bag_topics.GROUND_TRUTH][0]["durability"] == "transient_local"
    assert all(t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
               for t in meta["topics_with_message_count"])


def test_an_aborted_bag_leaves_nothing_and_an_existing_one_is_kept(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    with pytest.raises(RuntimeError), AtomicBagWriter(out) as writer:
        writer.write_message(bag_topics.BASE_VELOCITY, T0, Twist())
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    write_bag(out, [(bag_topics.BASE_VELOCITY, T0, Twist())])
    with pytest.raises(BagError, match="exists already"):
        AtomicBagWriter(out)
    assert open_bag(out).message_count == 1


def test_unreadable_bags_raise_bag_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        open_bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        open_bag(tmp_path / "empty")
    bag = write_bag(tmp_path / "cut", [(t, T0 + i, m) for i, (t, m) in enumerate(_messages())])
    mcap = bag / "cut.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(BagError):
        list(read_messages(bag, list(bag_io.TOPIC_TYPES)))


def test_topic_map_renames_and_validates(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "hsr", [("/hsr/joint_states", T0, _messages()[0][1]),
                                       ("/hsr/odom_twist", T0 + 1, Twist())])
    mapping = parse_topic_map(["/hsr/joint_states:=/robot/joint_states", "/hsr/odom_twist := /robot/base_velocity"])
    info = open_bag(bag, mapping)
    assert set(info.topics) == {bag_topics.JOINT_STATES, bag_topics.BASE_VELOCITY}
    assert info.topics[bag_topics.JOINT_STATES].name == "/hsr/joint_states"
    assert [m.topic for m in read_messages(bag, [bag_topics.JOINT_STATES], mapping)] == [bag_topics.JOINT_STATES]
    with pytest.raises(BagError, match="missing topic /robot/hand_camera/image_raw"):
        info.require([bag_topics.JOINT_STATES, bag_topics.HAND_CAMERA_IMAGE])
    # the camera is one source on either topic; base motion has its Twist here
    assert info.missing_sources() == [f"camera ({bag_topics.HAND_CAMERA_IMAGE} or {bag_topics.HAND_CAMERA_COMPRESSED})"]
    with pytest.raises(BagError, match="no topic for camera"):
        info.require_sources()
    with pytest.raises(BagError, match="both map to"):
        open_bag(bag, {"/hsr/joint_states": bag_topics.JOINT_STATES, "/hsr/odom_twist": bag_topics.JOINT_STATES})
    for bad, match in [(["/a=/b"], r"topic_map\[0\]: '/a=/b' is not FROM:=TO"),
                       (["/a:=/robot/nothing"], "not a robocap topic"), (["a:=/robot/joint_states"], "absolute"),
                       (["/a:=/robot/joint_states", "/a:=/robot/base_velocity"], "mapped twice")]:
        with pytest.raises(ValueError, match=match):
            parse_topic_map(bad)


def test_joint_map_renames_into_the_model_order() -> None:
    names = [f"my_{n}" for n in reversed(JOINT_NAMES)] + ["wheel"]
    msg = JointState(name=names, position=[float(i) for i in range(10)], velocity=[], effort=[])
    mapping = parse_joint_map([f"my_{n}:={n}" for n in JOINT_NAMES], model_joints=JOINT_NAMES)
    out = remap_joint_state(msg, mapping)
    assert list(out.name) == [*JOINT_NAMES, "wheel"]
    assert list(out.position) == [8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0, 9.0]
    with pytest.raises(UnknownJoints, match=r"missing.*joint_map"):
        remap_joint_state(msg, {})
    part = JointState(name=["wheel", "my_arm_lift_joint"], position=[1.0, 2.0], velocity=[], effort=[])
    out = remap_joint_state(part, mapping, require_all=False)  # a robot's partial JointState: renamed, model first
    assert list(out.name) == ["arm_lift_joint", "wheel"] and list(out.position) == [2.0, 1.0]
    with pytest.raises(ValueError, match="not a model joint"):
        parse_joint_map(["my_arm:=elbow"], model_joints=JOINT_NAMES)
    with pytest.raises(ValueError, match="same model joint"):
        parse_joint_map(["a:=arm_lift_joint", "b:=arm_lift_joint"])


# rosbag2 Jazzy's emitter (rosbag2_storage/include/rosbag2_storage/yaml.hpp, version 9): the fields of
# rosbag2_bagfile_information, of a topic's metadata and of a file entry, in the order it writes them.
ROSBAG2_FIELDS = ["version", "storage_identifier", "duration", "starting_time", "message_count",
                  "topics_with_message_count", "compression_format", "compression_mode", "relative_file_paths",
                  "files", "custom_data", "ros_distro"]
ROSBAG2_TOPIC_FIELDS = ["name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash"]
ROSBAG2_QOS_FIELDS = ["history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
                      "liveliness_lease_duration", "avoid_ros_namespace_conventions"]


def _mcap_channels(records: bytes) -> dict[str, dict[str, str]]:
    """topic -> its Channel record's metadata map, from a run of MCAP records (chunks read into; MCAP spec)."""
    import struct

    out: dict[str, dict[str, str]] = {}

    def string(at: int) -> tuple[str, int]:
        (n,) = struct.unpack_from("<I", records, at)
        return records[at + 4:at + 4 + n].decode(), at + 4 + n

    pos = 0
    while pos + 9 <= len(records):
        op, length = records[pos], struct.unpack_from("<Q", records, pos + 1)[0]
        body = pos + 9
        if op == 0x04:  # Channel: id u16, schema id u16, topic, message encoding, metadata map
            topic, at = string(body + 4)
            _, at = string(at)
            (size,) = struct.unpack_from("<I", records, at)
            at, end, meta = at + 4, at + 4 + size, {}
            while at < end:
                key, at = string(at)
                meta[key], at = string(at)
            out[topic] = meta
        elif op == 0x06:  # Chunk: times, size, crc, compression (none here), then the records inside
            compression, at = string(body + 8 * 3 + 4)
            assert compression == ""
            (size,) = struct.unpack_from("<Q", records, at)
            out.update(_mcap_channels(records[at + 8:at + 8 + size]))
        pos = body + length
    return out


def test_bags_match_rosbag2_jazzy_metadata_and_mcap_channels(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_DISTRO", raising=False)
    stamp = ns_to_stamp(T0)
    out = write_bag(tmp_path / "bag", [
        (bag_topics.JOINT_STATES, T0, array_to_joint_state(np.zeros(9), stamp)),
        (bag_topics.HAND_CAMERA_IMAGE, T0 + 1, array_to_image(np.zeros((120, 160, 3), dtype=np.uint8), stamp, "cam")),
        (bag_topics.ACTION_BOUNDARY, T0 + 2, Header(stamp=stamp, frame_id="0")),
    ])
    text = (out / "metadata.yaml").read_text()
    meta = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert list(meta) == ROSBAG2_FIELDS
    assert meta["ros_distro"] == "jazzy" and meta["version"] == 9 and meta["compression_format"] == ""
    assert meta["relative_file_paths"] == ["bag.mcap"] and list(meta["files"][0]) == ["path", "starting_time",
                                                                                      "duration", "message_count"]
    hashes = {}
    for entry in meta["topics_with_message_count"]:
        assert list(entry) == ["topic_metadata", "message_count"]
        assert list(entry["topic_metadata"]) == ROSBAG2_TOPIC_FIELDS
        assert all(list(q) == ROSBAG2_QOS_FIELDS for q in entry["topic_metadata"]["offered_qos_profiles"])
        hashes[entry["topic_metadata"]["name"]] = entry["topic_metadata"]["type_description_hash"]
    # The RIHS01 hashes are the ones the ROS type descriptions installed with the messages give.
    assert hashes[bag_topics.HAND_CAMERA_IMAGE] == \
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"
    data = (out / "bag.mcap").read_bytes()
    assert data[:8] == b"\x89MCAP0\r\n"
    channels = _mcap_channels(data[8:])
    assert set(channels) == set(hashes)
    for topic, metadata in channels.items():
        assert metadata["topic_type_hash"] == hashes[topic]
        assert yaml.safe_load(metadata["offered_qos_profiles"])[0]["reliability"] in ("reliable", "best_effort")
