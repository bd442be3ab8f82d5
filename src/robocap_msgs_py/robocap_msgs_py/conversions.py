"""Message <-> numpy conversion with validation at the boundary.

Every `*_to_array` function either returns a clean array or raises `MessageRejected` saying what was wrong;
nodes catch it, count it on /diagnostics and carry on. No cv_bridge needed. (JSON records in std_msgs/String:
robocap_msgs_py.wire.)
"""

import math
from collections.abc import Collection, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CompressedImage, Image, JointState
from std_msgs.msg import Header

from robocap_msgs_py.frame_layout import IMAGE_CHANNELS, IMAGE_ENCODING, IMAGE_HEIGHT, IMAGE_WIDTH, JOINT_NAMES

if TYPE_CHECKING:  # (serialized imports MessageRejected from here)
    from robocap_msgs_py.serialized import (
        CompressedImageRecord,
        HeaderRecord,
        ImageRecord,
        JointStateRecord,
        OdometryRecord,
        TwistRecord,
    )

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


def _all_finite(values: Collection[float]) -> bool:
    """No NaN or inf among `values`: a finite sum says so in one step (the usual case), and only a sum that is not
    (a non-finite value, or finite ones overflowing) checks them one by one."""
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


def _check_stamp(header: "Header | HeaderRecord") -> None:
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


RAW_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "rgb8": (3, None), "bgr8": (3, cv2.COLOR_BGR2RGB), "mono8": (1, cv2.COLOR_GRAY2RGB),
    "rgba8": (4, cv2.COLOR_RGBA2RGB), "bgra8": (4, cv2.COLOR_BGRA2RGB),
}
"""Image encodings robocap reads: channels, and the OpenCV conversion to RGB."""
MAX_IMAGE_SIDE = 8192
"""Images wider or taller than this are refused (a camera of 8192x8192 would be 200 MB a message)."""
MAX_COMPRESSED_BYTES = 64 << 20
COMPRESSED_FORMATS = ("jpeg", "jpg", "png")


def check_image(msg: "Image | ImageRecord") -> None:
    """Raise MessageRejected unless `msg` is a stamped image of a supported encoding whose sizes add up (cheap: the
    pixels are converted only when a frame uses the image, by `image_to_rgb`)."""
    _check_stamp(msg.header)
    if msg.encoding not in RAW_ENCODINGS:
        raise MessageRejected("image_encoding", f"encoding '{msg.encoding}' is not one of {sorted(RAW_ENCODINGS)}")
    if not (1 <= msg.width <= MAX_IMAGE_SIDE and 1 <= msg.height <= MAX_IMAGE_SIDE):
        raise MessageRejected("image_size", f"image is {msg.width}x{msg.height}; each side must be in "
                                            f"[1, {MAX_IMAGE_SIDE}]")
    row_bytes = msg.width * RAW_ENCODINGS[msg.encoding][0]
    if msg.step < row_bytes:
        raise MessageRejected("image_step", f"step {msg.step} is smaller than width*channels = {row_bytes}")
    expected = msg.step * msg.height
    if len(msg.data) != expected:
        raise MessageRejected("image_data_size", f"data has {len(msg.data)} bytes, step*height = {expected}")


def _to_size(rgb: Any, height: int, width: int) -> npt.NDArray[np.uint8]:
    # INTER_AREA: the average over each target pixel's footprint (no aliasing when shrinking). Halved first while
    # each side is an even multiple of the target's: OpenCV's 2x2 area step is vectorised, so a 640x480 camera
    # reaches 160x120 in a quarter of the time of one 4x4 step. The footprints are the same blocks; only the
    # rounding in between differs (each value within 1 of one step per halving).
    while rgb.shape[0] % (2 * height) == 0 and rgb.shape[1] % (2 * width) == 0:
        rgb = cv2.resize(rgb, (rgb.shape[1] // 2, rgb.shape[0] // 2), interpolation=cv2.INTER_AREA)
    if rgb.shape[:2] != (height, width):
        rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb, dtype=np.uint8)


def image_to_rgb(msg: "Image | ImageRecord", height: int = IMAGE_HEIGHT,
                 width: int = IMAGE_WIDTH) -> npt.NDArray[np.uint8]:
    """Any rgb8/bgr8/mono8/rgba8/bgra8 Image, of any size, as a [height, width, 3] uint8 RGB array (resized with
    area averaging; another aspect ratio is stretched). An image already of that size and rgb8 is passed through
    unchanged."""
    check_image(msg)
    channels, code = RAW_ENCODINGS[msg.encoding]
    flat = np.frombuffer(msg.data if isinstance(msg.data, bytes | memoryview) else bytes(msg.data),
                         dtype=np.uint8).reshape(msg.height, msg.step)
    pixels = flat[:, :msg.width * channels].reshape(msg.height, msg.width, channels)
    # Resize first, then convert the colours of the small image: the same pixels (area averaging acts on each
    # channel alike, and the conversions only reorder, drop or copy channels), at a fraction of the cost.
    small = _to_size(pixels if channels > 1 else pixels[:, :, 0], height, width)
    return small if code is None else np.ascontiguousarray(cv2.cvtColor(small, code))


def check_compressed_image(msg: "CompressedImage | CompressedImageRecord") -> None:
    """Raise MessageRejected unless `msg` is a stamped jpeg/png CompressedImage of a plausible size (decoded only
    when a frame uses it, by `compressed_image_to_rgb`)."""
    _check_stamp(msg.header)
    fmt = msg.format.lower()
    if not any(f in fmt for f in COMPRESSED_FORMATS):
        raise MessageRejected("image_format", f"format '{cap_text(msg.format)}' is not jpeg or png")
    if not 0 < len(msg.data) <= MAX_COMPRESSED_BYTES:
        raise MessageRejected("image_data_size", f"{len(msg.data)} bytes of compressed data; expected 1 to "
                                                 f"{MAX_COMPRESSED_BYTES}")


_REDUCED = ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4), (2, cv2.IMREAD_REDUCED_COLOR_2))
_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def jpeg_size(data: bytes | memoryview) -> tuple[int, int] | None:
    """(height, width) from a JPEG's frame header, None if `data` is not a JPEG with a readable one."""
    if len(data) < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    i = 2
    while i + 9 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            i += 2
            continue
        length = (data[i + 2] << 8) | data[i + 3]
        if marker in _JPEG_SOF:
            return (data[i + 5] << 8) | data[i + 6], (data[i + 7] << 8) | data[i + 8]
        if marker == 0xDA or length < 2:  # image data before any frame header
            return None
        i += 2 + length
    return None


def _jpeg_reduction(data: bytes | memoryview, height: int, width: int) -> int:
    """The imdecode flag that decodes a JPEG at the smallest power-of-two reduction still at least height x width
    (libjpeg scales in the DCT: a 640x480 camera decoded straight to 160x120 costs a fraction of a full decode)."""
    size = jpeg_size(data)
    if size is not None:
        for factor, flag in _REDUCED:
            if size[0] // factor >= height and size[1] // factor >= width:
                return flag
    return cv2.IMREAD_COLOR


def compressed_image_to_rgb(msg: "CompressedImage | CompressedImageRecord", height: int = IMAGE_HEIGHT,
                            width: int = IMAGE_WIDTH) -> npt.NDArray[np.uint8]:
    """A jpeg/png CompressedImage (decoded by OpenCV) as a [height, width, 3] uint8 RGB array. A large JPEG is
    decoded at a reduced scale first (`_jpeg_reduction`), then resized as a raw image is."""
    check_compressed_image(msg)
    raw = msg.data if isinstance(msg.data, bytes | memoryview) else bytes(msg.data)
    size = jpeg_size(raw)
    if size is not None and max(size) > MAX_IMAGE_SIDE:  # refused before decoding
        raise MessageRejected("image_size", f"JPEG image is {size[1]}x{size[0]}; each side must be at most "
                                            f"{MAX_IMAGE_SIDE}")
    data = np.frombuffer(raw, dtype=np.uint8)
    try:
        decoded = cv2.imdecode(data, _jpeg_reduction(raw, height, width))
    except cv2.error as exc:  # e.g. a frame header claiming more pixels than OpenCV's limit
        raise MessageRejected("image_decode", f"OpenCV refused the {len(msg.data)} bytes: "
                                              f"{cap_text(str(exc).strip().splitlines()[-1], 200)}") from None
    if decoded is None or decoded.ndim != 3 or decoded.shape[2] != 3:
        raise MessageRejected("image_decode", f"OpenCV could not decode the {len(msg.data)} bytes as "
                                              f"'{cap_text(msg.format)}'")
    if max(decoded.shape[:2]) > MAX_IMAGE_SIDE:
        raise MessageRejected("image_size", f"decoded image is {decoded.shape[1]}x{decoded.shape[0]}; each side "
                                            f"must be at most {MAX_IMAGE_SIDE}")
    return _to_size(cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB), height, width)


def rgb_to_compressed_image(pixels: npt.NDArray[np.uint8], stamp: Time, frame_id: str,
                            quality: int = 90) -> CompressedImage:
    """A JPEG CompressedImage of a [H, W, 3] uint8 RGB array, with the format string image_transport's compressed
    plugin writes ("rgb8; jpeg compressed bgr8")."""
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != IMAGE_CHANNELS:
        raise ValueError(f"expected uint8 [H, W, 3] pixels, got {pixels.dtype} {pixels.shape}")
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"OpenCV could not encode a {pixels.shape[1]}x{pixels.shape[0]} image as JPEG")
    msg = CompressedImage()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.format = "rgb8; jpeg compressed bgr8"
    msg.data = data.tobytes()
    return msg


def cap_text(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[:limit] + "..."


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


class JointPicker:
    """The model joints `names` picked by name (after renaming the message's joints with `rename`, robot name ->
    model name) out of JointStates that may carry any joints in any order, or only some of the model's (a robot
    that splits its joints over several messages). Which message joint gives which model joint is worked out once
    per distinct list of names and then reused: a robot sends the same list in every message."""

    MAX_LISTS = 64
    """Distinct name lists remembered (a robot that splits its joints sends a handful)."""
    MAX_REMEMBERED_NAMES = 256
    """Longer lists, and refused ones, are worked out each time: what anyone on the graph can make the picker hold
    stays small."""

    def __init__(self, names: Sequence[str] = JOINT_NAMES, rename: Mapping[str, str] | None = None) -> None:
        self.names = tuple(names)
        self.rename = dict(rename or {})
        self._picks: dict[tuple[str, ...], tuple[tuple[int, str], ...]] = {}

    def _pick(self, joints: tuple[str, ...]) -> tuple[tuple[int, str], ...] | MessageRejected:
        """(message index, model name) of each model joint the list has, or why the list is refused."""
        wanted = set(self.names)
        found: dict[str, int] = {}
        seen: set[str] = set()
        for i, raw in enumerate(joints):
            if raw in seen:
                return MessageRejected("joint_duplicate", f"joint '{cap_text(raw)}' appears twice")
            seen.add(raw)
            name = self.rename.get(raw, raw)
            if name in wanted:
                if name in found:
                    return MessageRejected("joint_duplicate", f"two joints map onto '{name}'")
                found[name] = i
        if not found:
            return MessageRejected("joint_missing", f"none of the model's joints {list(self.names)}; got "
                                                    f"{cap_text(str(list(joints)), 200)}")
        return tuple((i, name) for name, i in found.items())

    def positions(self, msg: "JointState | JointStateRecord") -> dict[str, float]:
        """The positions of those model joints that `msg` has, by model name. MessageRejected if it has none of
        them, names a joint twice, has not one position per name, or a position is not finite."""
        _check_stamp(msg.header)
        joints = msg.name if isinstance(msg.name, tuple) else tuple(msg.name)
        position = msg.position
        if len(position) != len(joints):
            raise MessageRejected("joint_lengths", f"{len(joints)} names but {len(position)} positions")
        pick = self._picks.get(joints)
        if pick is None:
            worked_out = self._pick(joints)
            if isinstance(worked_out, MessageRejected):
                raise worked_out
            pick = worked_out
            if len(joints) <= self.MAX_REMEMBERED_NAMES:
                if len(self._picks) >= self.MAX_LISTS:
                    self._picks.clear()
                self._picks[joints] = pick
        found = {name: float(position[i]) for i, name in pick}
        if not _all_finite(found.values()):
            raise MessageRejected("joint_not_finite",
                                  f"non-finite position for {[n for n, v in found.items() if not math.isfinite(v)]}")
        return found


def joint_state_positions(msg: "JointState | JointStateRecord", names: Sequence[str] = JOINT_NAMES,
                          rename: Mapping[str, str] | None = None) -> dict[str, float]:
    """The positions of those of `names` that `msg` has (JointPicker, for one message)."""
    return JointPicker(names, rename).positions(msg)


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

def twist_to_array(msg: "Twist | TwistRecord") -> npt.NDArray[np.float64]:
    """(linear.x, linear.y, angular.z) of a planar base; all six components must be finite."""
    values = (msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y, msg.angular.z)
    _check_finite_twist(values)
    return np.array([msg.linear.x, msg.linear.y, msg.angular.z], dtype=np.float64)


def _check_finite_twist(values: tuple[float, ...]) -> None:
    if not _all_finite(values):
        raise MessageRejected("twist_not_finite", f"non-finite component in {values}")


def odometry_to_array(msg: "Odometry | OdometryRecord") -> npt.NDArray[np.float64]:
    """The (vx, vy, wz) of a nav_msgs/Odometry's twist (child frame: the base), stamped; all finite."""
    _check_stamp(msg.header)
    linear, angular = msg.twist.twist.linear, msg.twist.twist.angular
    values = (linear.x, linear.y, linear.z, angular.x, angular.y, angular.z)
    _check_finite_twist(values)
    return np.array([values[0], values[1], values[5]], dtype=np.float64)


def array_to_twist(velocity: npt.NDArray[np.floating]) -> Twist:
    """A Twist from (vx, vy, wz)."""
    if velocity.shape != (3,):
        raise ValueError(f"expected (vx, vy, wz), got shape {velocity.shape}")
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in velocity)
    return msg
