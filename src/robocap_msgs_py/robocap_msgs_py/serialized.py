"""The robot's sensor messages read straight from their serialized (CDR) bytes into small records.

A subscription taken raw (rclpy `raw=True`) hands over the bytes as they came off the wire; rclpy's own conversion
into a Python message costs 30-100 us a message (an Odometry builds a dozen Python objects), which at a robot's
50-1000 Hz was most of the segmenter's CPU. These readers take only what robocap uses (stamps, joint names and
positions, the base twist, an image's header and a view of its pixels) and return records named like the
message's own fields, so the checks in robocap_msgs_py.conversions take a record or a message alike.

Plain CDR (XCDR1, little or big endian: what ROS 2's DDS middlewares send) is read here; any other encapsulation is
handed to rclpy's deserializer and the message itself is returned. A buffer that is cut short or claims more data
than it has raises MessageRejected("malformed", ...).
"""

import struct
from typing import Any, NamedTuple

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CompressedImage, Image, JointState

from robocap_msgs_py.conversions import MessageRejected


class Stamp(NamedTuple):
    sec: int
    nanosec: int


class HeaderRecord(NamedTuple):
    stamp: Stamp
    frame_id: str


class JointStateRecord(NamedTuple):
    """sensor_msgs/JointState without velocity and effort."""

    header: HeaderRecord
    name: tuple[str, ...]
    position: tuple[float, ...]


class Vector3Record(NamedTuple):
    x: float
    y: float
    z: float


class TwistRecord(NamedTuple):
    linear: Vector3Record
    angular: Vector3Record


class TwistWithCovarianceRecord(NamedTuple):
    """(the covariance is not read)"""

    twist: TwistRecord


class OdometryRecord(NamedTuple):
    """nav_msgs/Odometry's header and twist (the pose is not read)."""

    header: HeaderRecord
    twist: TwistWithCovarianceRecord


class ImageRecord(NamedTuple):
    """sensor_msgs/Image; `data` is a view into the serialized buffer (no copy)."""

    header: HeaderRecord
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: memoryview


class CompressedImageRecord(NamedTuple):
    """sensor_msgs/CompressedImage; `data` is a view into the serialized buffer (no copy)."""

    header: HeaderRecord
    format: str
    data: memoryview


_HEADER = 4  # the encapsulation (2 bytes kind, 2 bytes options) before the payload; alignment counts from its end
_STAMP_END = _HEADER + 8  # a std_msgs/Header starts with its stamp (int32 sec, uint32 nanosec)
_LE = {0x00: ">", 0x01: "<"}  # CDR_BE, CDR_LE (the second byte of the encapsulation kind)


class _NotPlainCdr(Exception):
    pass


def _byte_order(data: bytes | memoryview) -> str:
    if len(data) < _HEADER:
        raise MessageRejected("malformed", f"{len(data)} bytes of serialized message, fewer than its 4-byte header")
    if data[0] != 0x00 or data[1] not in _LE:
        raise _NotPlainCdr
    return _LE[data[1]]


def _align(offset: int, size: int) -> int:
    return offset + (-(offset - _HEADER)) % size


def _string(data: bytes | memoryview, offset: int, order: str) -> tuple[str, int]:
    offset = _align(offset, 4)
    (length,) = struct.unpack_from(order + "I", data, offset)
    offset += 4
    if length > len(data) - offset:
        raise MessageRejected("malformed", f"a string of {length} bytes at byte {offset} runs past the "
                                           f"{len(data)}-byte message")
    return _text(data[offset:offset + length]), offset + length


def _text(raw: bytes | memoryview) -> str:
    """A CDR string's bytes as rclpy's conversion reads them: up to the first NUL, bad UTF-8 replaced."""
    return bytes(raw).partition(b"\0")[0].decode("utf-8", errors="replace")


def _stamp(data: bytes | memoryview, order: str) -> Stamp:
    return Stamp(*struct.unpack_from(order + "iI", data, _HEADER))


def _header(data: bytes | memoryview, order: str) -> tuple[HeaderRecord, int]:
    frame_id, offset = _string(data, _STAMP_END, order)
    return HeaderRecord(_stamp(data, order), frame_id), offset


def _count(data: bytes | memoryview, offset: int, order: str, item_bytes: int, what: str) -> tuple[int, int]:
    offset = _align(offset, 4)
    (count,) = struct.unpack_from(order + "I", data, offset)
    offset += 4
    if count * item_bytes > len(data) - offset:
        raise MessageRejected("malformed", f"{what}: {count} items at byte {offset} run past the {len(data)}-byte "
                                           "message")
    return count, offset


def _reading(kind: str, read: Any, data: bytes | memoryview, msg_type: Any) -> Any:
    try:
        return read(data, _byte_order(data))
    except _NotPlainCdr:
        return _deserialized(kind, data, msg_type)
    except (struct.error, IndexError) as exc:
        raise MessageRejected("malformed", f"serialized {kind} of {len(data)} bytes: {exc}") from None


def _deserialized(kind: str, data: bytes | memoryview, msg_type: Any) -> Any:
    """An encapsulation other than plain CDR: rclpy's deserializer (the middleware's own type support)."""
    try:
        return deserialize_message(bytes(data), msg_type)
    except Exception as exc:  # whatever the type support raises for bytes it cannot read
        raise MessageRejected("malformed", f"serialized {kind} of {len(data)} bytes, encapsulation "
                                           f"{bytes(data[:2]).hex()}: {type(exc).__name__}: {exc}") from None


def _names(data: bytes | memoryview, offset: int, order: str) -> tuple[tuple[str, ...], list[tuple[int, int]], int]:
    """The joint names from `offset` (their count): the names, the bytes of each (its length and text), and the
    offset after them."""
    count, offset = _count(data, offset, order, 4, "name")  # (a name takes at least its 4-byte length)
    names, spans = [], []
    for _ in range(count):
        start = _align(offset, 4)
        name, offset = _string(data, start, order)
        names.append(name)
        spans.append((start, offset))
    return tuple(names), spans, offset


def _positions(data: bytes | memoryview, offset: int, order: str) -> tuple[float, ...]:
    count, offset = _count(data, offset, order, 8, "position")
    return struct.unpack_from(f"{order}{count}d", data, _align(offset, 8) if count else offset)


def _joint_state(data: bytes | memoryview, order: str) -> JointStateRecord:
    header, offset = _header(data, order)
    names, _, offset = _names(data, offset, order)
    return JointStateRecord(header, names, _positions(data, offset, order))


def read_joint_state(data: bytes | memoryview) -> JointStateRecord | JointState:
    """A serialized sensor_msgs/JointState: header, names and positions (velocity and effort are not read)."""
    return _reading("JointState", _joint_state, data, JointState)


class JointStateReader:
    """read_joint_state for one stream: a robot sends the same frame id and joint names in every message, so those
    of the last message are checked in place and reused, the very same tuple, rather than decoded again (decoding 14
    names was most of the cost). The check: the bytes from the frame id to the positions are those of the last
    message (then only the stamp and the positions are read); if not (CDR leaves padding bytes unset, so they may
    differ), the bytes from the name count on, else each name's length and bytes."""

    def __init__(self) -> None:
        self._names_at = -1
        self._region = b""
        self._spans: list[tuple[int, int]] = []
        self._names: tuple[str, ...] = ()
        self._after = 0
        self._order = ""
        self._lead = b""  # the bytes from the frame id's length to the positions' count, of the last message
        self._frame_id = ""

    def read(self, data: bytes | memoryview) -> JointStateRecord | JointState:
        """As read_joint_state."""
        return _reading("JointState", self._read, data, JointState)

    def _read(self, data: bytes | memoryview, order: str) -> JointStateRecord:
        if self._lead and order == self._order and data[_STAMP_END:self._after] == self._lead:
            return JointStateRecord(HeaderRecord(_stamp(data, order), self._frame_id), self._names,
                                    _positions(data, self._after, order))
        header, offset = _header(data, order)
        offset = _align(offset, 4)
        if offset == self._names_at and order == self._order:
            region, last = bytes(data[offset:self._after]), self._region
            if region == last or (region[:4] == last[:4] and all(
                    region[a - offset:b - offset] == last[a - offset:b - offset] for a, b in self._spans)):
                self._region = region
                self._remember_lead(data, header)
                return JointStateRecord(header, self._names, _positions(data, self._after, order))
        names, self._spans, after = _names(data, offset, order)
        self._names_at, self._after, self._order, self._names = offset, after, order, names
        self._region = bytes(data[offset:after])
        self._remember_lead(data, header)
        return JointStateRecord(header, names, _positions(data, after, order))

    def _remember_lead(self, data: bytes | memoryview, header: HeaderRecord) -> None:
        self._lead, self._frame_id = bytes(data[_STAMP_END:self._after]), header.frame_id


def _twist_at(data: bytes | memoryview, offset: int, order: str) -> TwistRecord:
    lx, ly, lz, ax, ay, az = struct.unpack_from(order + "6d", data, _align(offset, 8))
    return TwistRecord(Vector3Record(lx, ly, lz), Vector3Record(ax, ay, az))


_POSE_WITH_COVARIANCE_BYTES = (3 + 4 + 36) * 8


def _odometry(data: bytes | memoryview, order: str) -> OdometryRecord:
    header, offset = _header(data, order)
    _, offset = _string(data, offset, order)  # child_frame_id
    twist = _twist_at(data, _align(offset, 8) + _POSE_WITH_COVARIANCE_BYTES, order)
    return OdometryRecord(header, TwistWithCovarianceRecord(twist))


def read_odometry(data: bytes | memoryview) -> OdometryRecord | Odometry:
    """A serialized nav_msgs/Odometry: header and twist."""
    return _reading("Odometry", _odometry, data, Odometry)


def read_twist(data: bytes | memoryview) -> TwistRecord | Twist:
    """A serialized geometry_msgs/Twist."""
    return _reading("Twist", lambda d, order: _twist_at(d, _HEADER, order), data, Twist)


def _image(data: bytes | memoryview, order: str) -> ImageRecord:
    header, offset = _header(data, order)
    offset = _align(offset, 4)
    height, width = struct.unpack_from(order + "II", data, offset)
    encoding, offset = _string(data, offset + 8, order)
    is_bigendian = data[offset]
    (step,) = struct.unpack_from(order + "I", data, _align(offset + 1, 4))
    count, offset = _count(data, _align(offset + 1, 4) + 4, order, 1, "data")
    return ImageRecord(header, height, width, encoding, is_bigendian, step, memoryview(data)[offset:offset + count])


def read_image(data: bytes | memoryview) -> ImageRecord | Image:
    """A serialized sensor_msgs/Image; its pixels stay in `data` (a view, not a copy)."""
    return _reading("Image", _image, data, Image)


def _compressed_image(data: bytes | memoryview, order: str) -> CompressedImageRecord:
    header, offset = _header(data, order)
    fmt, offset = _string(data, offset, order)
    count, offset = _count(data, offset, order, 1, "data")
    return CompressedImageRecord(header, fmt, memoryview(data)[offset:offset + count])


def read_compressed_image(data: bytes | memoryview) -> CompressedImageRecord | CompressedImage:
    """A serialized sensor_msgs/CompressedImage; its bytes stay in `data` (a view, not a copy)."""
    return _reading("CompressedImage", _compressed_image, data, CompressedImage)
