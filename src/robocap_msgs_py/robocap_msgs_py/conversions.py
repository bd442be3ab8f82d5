"""Message <-> numpy conversion with validation at the boundary.

Every `*_to_array` function either returns a clean array or raises `MessageRejected` saying what was wrong;
nodes catch it, count it on /diagnostics and carry on. No cv_bridge needed. (JSON records in std_msgs/String:
robocap_msgs_py.wire.)
"""

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header

from robocap_msgs_py.frame_layout import IMAGE_CHANNELS, IMAGE_ENCODING, IMAGE_HEIGHT, IMAGE_WIDTH, JOINT_NAMES

_NS_PER_S = 1_000_000_000


class MessageRejected(ValueError):
    """A message that cannot be used. `reason` is a short stable key used to count rejections."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def stamp_to_ns(stamp: Time) -> int:
    """Nanoseconds since the epoch of a builtin_interfaces/Time."""
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """builtin_interfaces/Time from nanoseconds (non-negative)."""
    if ns < 0:
        raise ValueError(f"stamp must be non-negative, got {ns} ns")
    return Time(sec=ns // _NS_PER_S, nanosec=ns % _NS_PER_S)


def seconds_to_ns(seconds: float) -> int:
    return round(seconds * _NS_PER_S)


def _check_stamp(header: Header) -> None:
    if header.stamp.sec == 0 and header.stamp.nanosec == 0:
        raise MessageRejected("zero_stamp", "header.stamp is 0; stamp each message with its acquisition time")


# --- Image --------------------------------------------------------------------------------------------------

def image_to_array(
    msg: Image, height: int = IMAGE_HEIGHT, width: int = IMAGE_WIDTH
) -> npt.NDArray[np.uint8]:
    """An rgb8 (or bgr8) Image of the expected size as a [height, width, 3] uint8 RGB array."""
    _check_stamp(msg.header)
    if msg.encoding not in ("rgb8", "bgr8"):
        raise MessageRejected("image_encoding", f"encoding '{msg.encoding}' is not rgb8 or bgr8")
    if msg.height != height or msg.width != width:
        raise MessageRejected(
            "image_size", f"image is {msg.width}x{msg.height}, the model expects {width}x{height}"
        )
    row_bytes = width * IMAGE_CHANNELS
    if msg.step < row_bytes:
        raise MessageRejected("image_step", f"step {msg.step} is smaller than width*3 = {row_bytes}")
    expected = msg.step * msg.height
    if len(msg.data) != expected:
        raise MessageRejected("image_data_size", f"data has {len(msg.data)} bytes, step*height = {expected}")
    flat = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)
    pixels = flat[:, :row_bytes].reshape(height, width, IMAGE_CHANNELS)
    if msg.encoding == "bgr8":
        pixels = pixels[:, :, ::-1]
    return np.ascontiguousarray(pixels)


def array_to_image(pixels: npt.NDArray[np.uint8], stamp: Time, frame_id: str) -> Image:
    """An rgb8 Image from a [H, W, 3] uint8 array."""
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != IMAGE_CHANNELS:
        raise ValueError(f"expected uint8 [H, W, 3] pixels, got {pixels.dtype} {pixels.shape}")
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.encoding = IMAGE_ENCODING
    msg.is_bigendian = 0
    msg.step = msg.width * IMAGE_CHANNELS
    msg.data = np.ascontiguousarray(pixels).tobytes()
    return msg


# --- JointState ----------------------------------------------------------------------------------------------

def joint_state_to_array(
    msg: JointState, names: Sequence[str] = JOINT_NAMES
) -> npt.NDArray[np.float64]:
    """Positions of `names` (looked up by name, any order, extra joints ignored) as a float64 array."""
    _check_stamp(msg.header)
    if len(msg.position) != len(msg.name):
        raise MessageRejected(
            "joint_lengths", f"{len(msg.name)} names but {len(msg.position)} positions"
        )
    index: dict[str, int] = {}
    for i, name in enumerate(msg.name):
        if name in index:
            raise MessageRejected("joint_duplicate", f"joint '{name}' appears twice")
        index[name] = i
    missing = [n for n in names if n not in index]
    if missing:
        raise MessageRejected("joint_missing", f"missing joints {missing}; got {list(msg.name)}")
    positions = np.array([msg.position[index[n]] for n in names], dtype=np.float64)
    if not np.all(np.isfinite(positions)):
        bad = [n for n, v in zip(names, positions, strict=True) if not math.isfinite(v)]
        raise MessageRejected("joint_not_finite", f"non-finite position for {bad}")
    return positions


def array_to_joint_state(
    positions: npt.NDArray[np.floating], stamp: Time, names: Sequence[str] = JOINT_NAMES
) -> JointState:
    """A JointState with names and positions filled (no velocity/effort)."""
    if positions.shape != (len(names),):
        raise ValueError(f"expected {len(names)} positions, got shape {positions.shape}")
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    return msg


# --- Twist ---------------------------------------------------------------------------------------------------

def twist_to_array(msg: Twist) -> npt.NDArray[np.float64]:
    """(linear.x, linear.y, angular.z) of a planar base; all six components must be finite."""
    values = (msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y, msg.angular.z)
    if not all(math.isfinite(v) for v in values):
        raise MessageRejected("twist_not_finite", f"non-finite component in {values}")
    return np.array([msg.linear.x, msg.linear.y, msg.angular.z], dtype=np.float64)


def array_to_twist(velocity: npt.NDArray[np.floating]) -> Twist:
    """A Twist from (vx, vy, wz)."""
    if velocity.shape != (3,):
        raise ValueError(f"expected (vx, vy, wz), got shape {velocity.shape}")
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in velocity)
    return msg
