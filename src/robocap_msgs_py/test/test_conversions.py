"""Message <-> numpy conversion: round trips and every rejection reason."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from sensor_msgs.msg import Image, JointState

from robocap_msgs_py.conversions import (
    MessageRejected,
    array_to_image,
    array_to_joint_state,
    array_to_twist,
    image_to_array,
    joint_state_to_array,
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
