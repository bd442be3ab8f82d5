"""Message <-> numpy conversion: round trips and every rejection reason."""

import math

import cv2
import numpy as np
import pytest
from geometry_msgs.msg import Twist
from sensor_msgs.msg import CompressedImage, Image, JointState

from robocap_msgs_py.conversions import (
    MessageRejected,
    array_to_image,
    array_to_joint_state,
    array_to_twist,
    compressed_image_to_rgb,
    image_to_array,
    image_to_rgb,
    joint_state_to_array,
    jpeg_size,
    ns_to_stamp,
    stamp_to_ns,
    twist_to_array,
)
from robocap_msgs_py.frame_layout import JOINT_NAMES

STAMP = ns_to_stamp(1_700_000_000_123_456_789)


def _pixels(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (120, 160, 3), dtype=np.uint8)


def test_stamp_round_trip() -> None:
    assert stamp_to_ns(STAMP) == 1_700_000_000_123_456_789
    with pytest.raises(ValueError, match="non-negative"):
        ns_to_stamp(-1)


def test_image_round_trip() -> None:
    pixels = _pixels()
    msg = array_to_image(pixels, STAMP, "cam")
    assert (msg.encoding, msg.width, msg.height, msg.step) == ("rgb8", 160, 120, 480)
    np.testing.assert_array_equal(image_to_array(msg), pixels)


def test_image_bgr_and_padded_step_are_accepted() -> None:
    pixels = _pixels(1)
    msg = Image(height=120, width=160, encoding="bgr8", step=160 * 3 + 16)
    msg.header.stamp = STAMP
    padded = np.zeros((120, 160 * 3 + 16), dtype=np.uint8)
    padded[:, : 160 * 3] = pixels[:, :, ::-1].reshape(120, -1)
    msg.data = padded.tobytes()
    np.testing.assert_array_equal(image_to_array(msg), pixels)


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"encoding": "mono8"}, "image_encoding"),
        ({"width": 320}, "image_size"),
        ({"step": 100}, "image_step"),
        ({"data": b"\x00" * 10}, "image_data_size"),
    ],
)
def test_image_rejections(change: dict[str, object], reason: str) -> None:
    msg = array_to_image(_pixels(), STAMP, "cam")
    for key, value in change.items():
        setattr(msg, key, value)
    with pytest.raises(MessageRejected) as info:
        image_to_array(msg)
    assert info.value.reason == reason


def test_unstamped_message_is_rejected() -> None:
    msg = array_to_image(_pixels(), ns_to_stamp(0), "cam")
    with pytest.raises(MessageRejected, match="zero_stamp"):
        image_to_array(msg)


def test_joint_state_is_read_by_name_in_any_order() -> None:
    positions = np.arange(9, dtype=np.float64) / 10
    msg = array_to_joint_state(positions, STAMP)
    msg.name = [*list(reversed(msg.name)), "odom_x"]
    msg.position = [*list(reversed(msg.position)), 5.0]
    np.testing.assert_array_equal(joint_state_to_array(msg), positions)


@pytest.mark.parametrize(
    ("names", "positions", "reason"),
    [
        (list(JOINT_NAMES), [0.0] * 8, "joint_lengths"),
        (list(JOINT_NAMES[:8]), [0.0] * 8, "joint_missing"),
        ([*JOINT_NAMES[:8], JOINT_NAMES[0]], [0.0] * 9, "joint_duplicate"),
        (list(JOINT_NAMES), [0.0] * 8 + [math.nan], "joint_not_finite"),
        (list(JOINT_NAMES), [math.inf] + [0.0] * 8, "joint_not_finite"),
    ],
)
def test_joint_state_rejections(names: list[str], positions: list[float], reason: str) -> None:
    msg = JointState(name=names, position=positions)
    msg.header.stamp = STAMP
    with pytest.raises(MessageRejected) as info:
        joint_state_to_array(msg)
    assert info.value.reason == reason
    assert str(info.value)


def test_twist_round_trip_and_rejection() -> None:
    velocity = np.array([0.1, -0.2, 0.3])
    np.testing.assert_array_equal(twist_to_array(array_to_twist(velocity)), velocity)
    bad = Twist()
    bad.angular.x = math.nan
    with pytest.raises(MessageRejected, match="twist_not_finite"):
        twist_to_array(bad)


ENCODINGS = {"rgb8": None, "bgr8": cv2.COLOR_RGB2BGR, "mono8": cv2.COLOR_RGB2GRAY, "rgba8": cv2.COLOR_RGB2RGBA,
             "bgra8": cv2.COLOR_RGB2BGRA}


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
@pytest.mark.parametrize(("height", "width", "pad"),
                         [(120, 160, 0), (480, 640, 0), (720, 1280, 2), (481, 643, 5), (60, 90, 3)])
def test_any_raw_image_becomes_the_bundles_rgb_size_as_convert_then_resize_would(
        encoding: str, height: int, width: int, pad: int) -> None:
    """image_to_rgb resizes before converting colours (cheaper); the pixels are those of converting first."""
    rgb = np.random.default_rng(height + width).integers(0, 256, (height, width, 3), dtype=np.uint8)
    code = ENCODINGS[encoding]
    native = rgb if code is None else cv2.cvtColor(rgb, code)
    channels = 1 if native.ndim == 2 else native.shape[2]
    rows = native.reshape(height, width * channels)
    padded = np.concatenate([rows, np.full((height, pad), 7, dtype=np.uint8)], axis=1)
    msg = Image(height=height, width=width, encoding=encoding, step=width * channels + pad,
                data=padded.tobytes())
    msg.header.stamp = STAMP
    back = {"rgb8": None, "bgr8": cv2.COLOR_BGR2RGB, "mono8": cv2.COLOR_GRAY2RGB, "rgba8": cv2.COLOR_RGBA2RGB,
            "bgra8": cv2.COLOR_BGRA2RGB}[encoding]
    want = native if back is None else cv2.cvtColor(native, back)
    one_step = cv2.resize(want, (160, 120), interpolation=cv2.INTER_AREA)
    halvings = 0
    while want.shape[0] % 240 == 0 and want.shape[1] % 320 == 0:
        want = cv2.resize(want, (want.shape[1] // 2, want.shape[0] // 2), interpolation=cv2.INTER_AREA)
        halvings += 1  # (exact 2x2 area steps first, as _to_size does)
    want = cv2.resize(want, (160, 120), interpolation=cv2.INTER_AREA) if want.shape[:2] != (120, 160) else want
    got = image_to_rgb(msg)
    assert got.shape == (120, 160, 3) and got.dtype == np.uint8 and got.flags.c_contiguous
    np.testing.assert_array_equal(got, want)
    # the same footprints as one area step; only the rounding in between differs
    assert np.abs(got.astype(int) - one_step.astype(int)).max() <= halvings


@pytest.mark.parametrize("progressive", [False, True])
def test_a_large_jpeg_is_decoded_at_a_reduced_scale_close_to_a_full_decode(progressive: bool) -> None:
    yy, xx = np.mgrid[0:480, 0:640]
    bgr = np.stack([(xx // 3) % 256, (yy // 2) % 256, ((xx + yy) // 5) % 256], axis=2).astype(np.uint8)
    params = [cv2.IMWRITE_JPEG_QUALITY, 90, cv2.IMWRITE_JPEG_PROGRESSIVE, int(progressive)]
    data = cv2.imencode(".jpg", bgr, params)[1].tobytes()
    assert jpeg_size(data) == (480, 640)
    msg = CompressedImage(format="jpeg", data=data)
    msg.header.stamp = STAMP
    got = compressed_image_to_rgb(msg)
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert decoded is not None
    full = cv2.resize(cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB), (160, 120), interpolation=cv2.INTER_AREA)
    assert got.shape == (120, 160, 3)
    assert np.abs(got.astype(int) - full.astype(int)).mean() < 3.0  # DCT scaling vs area averaging
    # a size that no power of two reaches exactly: reduced to at least the target, then resized
    odd = cv2.imencode(".jpg", bgr[:470, :630])[1].tobytes()
    assert jpeg_size(odd) == (470, 630)
    assert compressed_image_to_rgb(CompressedImage(header=msg.header, format="jpeg", data=odd)).shape == (120, 160, 3)


def test_jpeg_headers_that_say_nothing_or_too_much() -> None:
    png = cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
    for data in (b"", b"\xff\xd8", b"\xff\xd8\xff", b"\xff\xd8\x00\x00\x00\x00\x00\x00\x00\x00", png,
                 b"\xff\xd8\xff\xe0\x00\x01" + b"\x00" * 20):
        assert jpeg_size(data) is None, data[:12]
    # a header claiming 60000 x 60000 is refused before any decoding
    bomb = bytearray(cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    i = next(i for i in range(2, len(bomb) - 1) if bomb[i] == 0xFF and bomb[i + 1] in (0xC0, 0xC2))
    bomb[i + 5:i + 9] = (60000).to_bytes(2, "big") * 2
    msg = CompressedImage(format="jpeg", data=bytes(bomb))
    msg.header.stamp = STAMP
    with pytest.raises(MessageRejected, match="image_size"):
        compressed_image_to_rgb(msg)
