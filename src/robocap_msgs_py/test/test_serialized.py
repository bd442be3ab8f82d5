"""The CDR readers give the fields rclpy's own deserializer gives, for any message; refuse cut or lying buffers."""

import struct

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CompressedImage, Image, JointState

from robocap_msgs_py.conversions import JointPicker, MessageRejected, check_image, image_to_rgb, joint_state_positions
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_msgs_py.serialized import (
    JointStateReader,
    read_compressed_image,
    read_image,
    read_joint_state,
    read_odometry,
    read_twist,
)


def _joint_state(rng: np.random.Generator) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
    msg.header.frame_id = "f" * int(rng.integers(0, 9))
    msg.name = ["j" * int(rng.integers(0, 7)) + str(i) + "\u00e9" for i in range(int(rng.integers(0, 20)))]
    msg.position = [float(v) for v in rng.normal(size=int(rng.integers(0, 22)))]
    msg.velocity = [1.0] * int(rng.integers(0, 3))
    return msg


def test_joint_state_read_as_rclpy_reads_it() -> None:
    rng = np.random.default_rng(0)
    reader = JointStateReader()
    for _ in range(300):
        msg = _joint_state(rng)
        for got in (read_joint_state(serialize_message(msg)), reader.read(serialize_message(msg))):
            assert got.name == tuple(msg.name)
            assert got.position == tuple(msg.position)
            assert (got.header.stamp.sec, got.header.stamp.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
            assert got.header.frame_id == msg.header.frame_id


def test_reader_reuses_the_names_only_when_they_are_the_same() -> None:
    msg = JointState(name=list(JOINT_NAMES), position=[0.1] * len(JOINT_NAMES))
    msg.header.stamp.sec = 1
    reader = JointStateReader()
    first = reader.read(serialize_message(msg))
    msg.position = [0.2] * len(JOINT_NAMES)
    second = reader.read(serialize_message(msg))
    assert second.name is first.name and second.position == (0.2,) * len(JOINT_NAMES)
    # a new stamp and another frame id of the same length: both read, the names still the same tuple
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 9, 5, "arm1"
    first = reader.read(serialize_message(msg))
    msg.header.stamp.sec, msg.header.frame_id = 10, "arm2"
    got = reader.read(serialize_message(msg))
    assert got.header == ((10, 5), "arm2") and got.name is first.name
    msg.header.stamp.sec = 11
    assert reader.read(serialize_message(msg)).header == ((11, 5), "arm2")
    msg.header.frame_id = ""
    # same lengths, other bytes: one letter differs
    msg.name = [JOINT_NAMES[0][:-1] + "X", *JOINT_NAMES[1:]]
    assert reader.read(serialize_message(msg)).name == tuple(msg.name)
    # another order, and a frame_id that moves the names
    msg.name, msg.header.frame_id = list(reversed(JOINT_NAMES)), "camera"
    assert reader.read(serialize_message(msg)).name == tuple(reversed(JOINT_NAMES))
    # padding bytes between the names that differ do not matter (CDR leaves them unset): still the same tuple
    msg.name, msg.header.frame_id = ["ab", "c"], ""
    data = bytearray(serialize_message(msg))
    kept = reader.read(bytes(data)).name
    pad = 4 + 8 + 4 + 1 + 3 + 4 + 4 + 3  # after the first name "ab" and its NUL: 1 byte of padding
    assert data[pad - 3:pad] == b"ab\x00"
    data[pad] = 0xAA
    again = reader.read(bytes(data))
    assert again.name is kept and again.name == ("ab", "c")


def _be_joint_state(sec: int, names: list[str], positions: list[float]) -> bytes:
    """A big-endian CDR JointState, written by hand (rclpy writes little-endian only)."""
    out = bytearray(b"\x00\x00\x00\x00")

    def align(n: int) -> None:
        out.extend(b"\x00" * ((-(len(out) - 4)) % n))

    out += struct.pack(">iI", sec, 0)
    out += struct.pack(">I", 1) + b"\x00"  # frame_id ""
    align(4)
    out += struct.pack(">I", len(names))
    for name in names:
        align(4)
        raw = name.encode() + b"\x00"
        out += struct.pack(">I", len(raw)) + raw
    align(4)
    out += struct.pack(">I", len(positions))
    align(8)
    out += struct.pack(f">{len(positions)}d", *positions)
    out += struct.pack(">II", 0, 0)
    return bytes(out)


def test_big_endian() -> None:
    data = _be_joint_state(7, ["a", "bc"], [1.5, -2.0])
    for read in (read_joint_state, JointStateReader().read):
        got = read(data)
        assert (got.header.stamp.sec, got.name, got.position) == (7, ("a", "bc"), (1.5, -2.0))


def test_odometry_twist_image_compressed_as_rclpy_reads_them() -> None:
    rng = np.random.default_rng(1)
    for trial in range(200):
        odom = Odometry()
        odom.header.frame_id, odom.child_frame_id = "o" * (trial % 9), "c" * (trial % 7)
        odom.header.stamp.sec = trial + 1
        t = odom.twist.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = map(float, rng.normal(size=6))
        odom.pose.pose.position.x, odom.pose.covariance[3] = 5.0, 7.0
        got = read_odometry(serialize_message(odom))
        assert got.twist.twist == ((t.linear.x, t.linear.y, t.linear.z), (t.angular.x, t.angular.y, t.angular.z))
        assert (got.header.stamp.sec, got.header.frame_id) == (trial + 1, odom.header.frame_id)

        twist = Twist()
        twist.linear.x, twist.angular.z = float(trial), -1.5
        assert read_twist(serialize_message(twist)) == ((trial, 0.0, 0.0), (0.0, 0.0, -1.5))

        image = Image(height=int(rng.integers(0, 5)), width=int(rng.integers(0, 5)),
                      encoding=["rgb8", "mono8", "bgra8", ""][trial % 4], step=trial % 17, is_bigendian=trial % 2,
                      data=rng.integers(0, 255, size=int(rng.integers(0, 60)), dtype=np.uint8).tobytes())
        image.header.frame_id = "x" * (trial % 5)
        got_image = read_image(serialize_message(image))
        assert (got_image.height, got_image.width, got_image.encoding, got_image.is_bigendian, got_image.step,
                bytes(got_image.data)) == (image.height, image.width, image.encoding, image.is_bigendian,
                                           image.step, bytes(image.data))

        compressed = CompressedImage(format="jpeg"[:trial % 5],
                                     data=rng.integers(0, 255, size=trial % 40, dtype=np.uint8).tobytes())
        got_compressed = read_compressed_image(serialize_message(compressed))
        assert (got_compressed.format, bytes(got_compressed.data)) == (compressed.format, bytes(compressed.data))


def test_the_checks_take_records_as_they_take_messages() -> None:
    pixels = np.random.default_rng(2).integers(0, 255, size=(480, 640, 3), dtype=np.uint8)
    msg = Image(height=480, width=640, encoding="bgr8", step=640 * 3, data=pixels.tobytes())
    msg.header.stamp.sec = 3
    record = read_image(serialize_message(msg))
    check_image(record)
    np.testing.assert_array_equal(image_to_rgb(record), image_to_rgb(msg))
    joints = JointState(name=["x", *JOINT_NAMES], position=[9.0, *range(len(JOINT_NAMES))])
    joints.header.stamp.sec = 3
    assert joint_state_positions(read_joint_state(serialize_message(joints))) == joint_state_positions(joints)
    joints.header.stamp.sec = 0
    with pytest.raises(MessageRejected, match="zero_stamp"):
        joint_state_positions(read_joint_state(serialize_message(joints)))


@pytest.mark.parametrize("read", [read_joint_state, JointStateReader().read, read_odometry, read_image,
                                  read_compressed_image, read_twist])
def test_cut_buffers_are_rejected_never_misread(read: object) -> None:
    msgs = {read_joint_state: JointState(name=list(JOINT_NAMES), position=[0.5] * len(JOINT_NAMES)),
            read_odometry: Odometry(), read_twist: Twist(),
            read_image: Image(height=2, width=2, encoding="rgb8", step=6, data=bytes(12)),
            read_compressed_image: CompressedImage(format="jpeg", data=bytes(10))}
    msg = msgs.get(read, msgs[read_joint_state])  # type: ignore[call-overload]
    full = serialize_message(msg)
    for cut in range(len(full)):
        try:
            got = read(full[:cut])  # type: ignore[operator]
        except MessageRejected as exc:
            assert exc.reason == "malformed"
            continue
        # a prefix that reads at all reads the same fields: only trailing, unread fields were cut
        assert got == read(full)  # type: ignore[operator]


def test_a_count_beyond_the_buffer_is_refused_before_allocating() -> None:
    msg = JointState(name=["a"], position=[1.0])
    data = bytearray(serialize_message(msg))
    names_at = 4 + 8 + 4 + 1 + 3
    data[names_at:names_at + 4] = struct.pack("<I", 2**31)
    with pytest.raises(MessageRejected, match="malformed"):
        read_joint_state(bytes(data))


def test_another_encapsulation_goes_to_rclpy() -> None:
    twist = Twist()
    twist.linear.x = 2.0
    data = bytearray(serialize_message(twist))
    data[1] = 0x07  # PLAIN_CDR2, little endian: not read here but by the middleware's type support
    got = read_twist(bytes(data))
    assert isinstance(got, Twist) and got.linear.x == 2.0
    with pytest.raises(MessageRejected, match="encapsulation 0007"):
        read_joint_state(bytes(data[:6]))  # what it cannot read is refused, not raised as rclpy's error


def test_picker_remembers_each_name_list_not_its_refusals() -> None:
    picker = JointPicker(JOINT_NAMES, {"my_lift": JOINT_NAMES[0]})
    msg = JointState(name=["my_lift", "extra"], position=[0.3, 1.0])
    msg.header.stamp.sec = 1
    assert picker.positions(msg) == {JOINT_NAMES[0]: 0.3}
    msg.position = [0.4, float("nan")]
    assert picker.positions(msg) == {JOINT_NAMES[0]: 0.4}  # a NaN in a joint the model does not use is fine
    msg.position = [float("inf"), 1.0]
    with pytest.raises(MessageRejected, match="joint_not_finite"):
        picker.positions(msg)
    twice = JointState(name=["extra", "extra"], position=[0.0, 0.0])
    twice.header.stamp.sec = 1
    for _ in range(2):  # refused each time, and not remembered
        with pytest.raises(MessageRejected, match="joint_duplicate"):
            picker.positions(twice)
    assert ("extra", "extra") not in picker._picks
    for i in range(JointPicker.MAX_LISTS + 5):  # bounded
        other = JointState(name=[f"n{i}", "my_lift"], position=[0.0, 0.1])
        other.header.stamp.sec = 1
        picker.positions(other)
    assert len(picker._picks) <= JointPicker.MAX_LISTS


def _with_frame_id(raw: bytes) -> bytes:
    """A serialized Twist-less Header-first message (a CompressedImage) whose frame_id bytes are `raw`."""
    out = bytearray(b"\x00\x01\x00\x00") + struct.pack("<iI", 1, 0) + struct.pack("<I", len(raw)) + raw
    out.extend(b"\x00" * ((-(len(out) - 4)) % 4))
    out += struct.pack("<I", 5) + b"jpeg\x00"
    out.extend(b"\x00" * ((-(len(out) - 4)) % 4))
    return bytes(out + struct.pack("<I", 2) + b"\xff\xd8")


@pytest.mark.parametrize(("raw", "text"), [(b"cam\x00", "cam"), (b"cam", "cam"), (b"ca\x00m\x00", "ca"),
                                           (b"c\xffm\x00", "c\ufffdm"), (b"", "")])
def test_strings_read_as_rclpy_converts_them(raw: bytes, text: str) -> None:
    """Up to the first NUL, bad UTF-8 replaced (rclpy's conversion of a message, as the bag path reads it)."""
    got = read_compressed_image(_with_frame_id(raw))
    assert got.header.frame_id == text and bytes(got.data) == b"\xff\xd8"
    if raw.endswith(b"\x00"):
        assert deserialize_message(_with_frame_id(raw), CompressedImage).header.frame_id == text


def test_picker_refusals_are_those_of_the_message_path() -> None:
    none = JointState(name=["a", "b"], position=[0.0, 0.0])
    none.header.stamp.sec = 1
    for msg in (none, read_joint_state(serialize_message(none))):
        with pytest.raises(MessageRejected, match="joint_missing: none of the model's joints"):
            JointPicker().positions(msg)
    short = JointState(name=list(JOINT_NAMES), position=[0.0])
    short.header.stamp.sec = 1
    with pytest.raises(MessageRejected, match="joint_lengths"):
        JointPicker().positions(read_joint_state(serialize_message(short)))
