"""Fuzzing the message <-> numpy conversions: any message either converts cleanly or raises MessageRejected.

Short by default; `ROBOCAP_FUZZ_EXAMPLES=10000 pytest src/*/test/test_fuzz_*.py` is the long mode.
"""

import json
import math
import os

import cv2
import numpy as np
import pytest
from geometry_msgs.msg import Twist
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import CompressedImage, Image, JointState
from std_msgs.msg import String

from robocap_msgs_py.conversions import (
    MessageRejected,
    compressed_image_to_rgb,
    image_to_array,
    image_to_rgb,
    joint_state_to_array,
    jpeg_size,
    twist_to_array,
)
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_msgs_py.wire import CaptionDetail, ClosedAction, parse_json_object

FEATURE_DIM = 22
EXAMPLES = int(os.environ.get("ROBOCAP_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
stamps = st.tuples(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))


@st.composite
def images(draw: st.DrawFn) -> Image:
    msg = Image()
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(stamps)
    msg.encoding = draw(st.sampled_from(["rgb8", "bgr8", "mono8", "rgba8", "", "16UC1", "RGB8"]))
    msg.height = draw(st.sampled_from([0, 1, 119, 120, 121, 240]))
    msg.width = draw(st.sampled_from([0, 1, 159, 160, 161, 320]))
    msg.step = draw(st.sampled_from([0, 1, msg.width * 3, msg.width * 3 + 4, 480, 484, 2**31]))
    msg.is_bigendian = draw(st.integers(0, 1))
    size = draw(st.sampled_from([0, 1, msg.step * msg.height, msg.step * msg.height + 1, 57600, 58080]))
    msg.data = bytes(draw(st.integers(0, 255)) for _ in range(1)) * min(size, 200_000)
    return msg


@given(images())
@FUZZ
def test_image_conversion_never_fails_otherwise(msg: Image) -> None:
    try:
        pixels = image_to_array(msg)
    except MessageRejected as exc:
        assert exc.reason.startswith(("image_", "zero_stamp"))
        return
    assert pixels.shape == (120, 160, 3) and pixels.dtype == np.uint8
    assert msg.encoding in ("rgb8", "bgr8")


@given(images())
@FUZZ
def test_any_image_becomes_the_bundles_size_or_is_rejected(msg: Image) -> None:
    """The node's converter (any supported encoding and size, resized): a [120, 160, 3] array or MessageRejected."""
    try:
        rgb = image_to_rgb(msg)
    except MessageRejected as exc:
        assert exc.reason.startswith(("image_", "zero_stamp"))
        return
    assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8
    assert msg.encoding in ("rgb8", "bgr8", "mono8", "rgba8")


_yy, _xx = np.mgrid[0:64, 0:96]
JPEG = cv2.imencode(".jpg", np.stack([_xx * 2, _yy * 3, _xx + _yy], axis=2).astype(np.uint8))[1].tobytes()


@given(st.data())
@FUZZ
def test_mutated_jpegs_decode_or_are_rejected(data: st.DataObject) -> None:
    """A JPEG with bytes flipped, cut or inserted (its frame header too): a frame of the bundle's size or
    MessageRejected, never another exception; jpeg_size returns a size or None."""
    raw = bytearray(JPEG)
    for _ in range(data.draw(st.integers(1, 6))):
        kind = data.draw(st.sampled_from(["flip", "cut", "insert", "header"]))
        i = data.draw(st.integers(0, max(len(raw) - 1, 0)))
        if kind == "flip" and raw:
            raw[i] = data.draw(st.integers(0, 255))
        elif kind == "cut":
            del raw[i:i + data.draw(st.integers(1, 64))]
        elif kind == "insert":
            raw[i:i] = bytes(data.draw(st.lists(st.integers(0, 255), max_size=16)))
        else:  # the frame header's size fields
            j = JPEG.find(b"\xff\xc0")
            if 0 <= j < len(raw) - 9:
                raw[j + 5:j + 9] = data.draw(st.binary(min_size=4, max_size=4))
    size = jpeg_size(bytes(raw))
    assert size is None or (len(size) == 2 and all(0 <= v < 65536 for v in size))
    msg = CompressedImage(format="jpeg", data=bytes(raw))
    msg.header.stamp.sec = 1
    try:
        rgb = compressed_image_to_rgb(msg)
    except MessageRejected as exc:
        assert exc.reason.startswith("image_")
        return
    assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8


names = st.one_of(st.sampled_from(JOINT_NAMES), st.text(max_size=12))


@st.composite
def joint_states(draw: st.DrawFn) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(stamps)
    if draw(st.booleans()):
        joint_names = list(draw(st.permutations(JOINT_NAMES)))
        joint_names += draw(st.lists(names, max_size=3))
    else:
        joint_names = draw(st.lists(names, max_size=12))
    msg.name = joint_names
    n = len(joint_names) + draw(st.sampled_from([0, 0, 0, -1, 1]))
    msg.position = draw(st.lists(st.one_of(st.floats(-10, 10), floats), min_size=max(n, 0), max_size=max(n, 0)))
    return msg


@given(joint_states())
@FUZZ
def test_joint_state_conversion_never_fails_otherwise(msg: JointState) -> None:
    try:
        positions = joint_state_to_array(msg)
    except MessageRejected as exc:
        assert exc.reason.startswith(("joint_", "zero_stamp"))
        return
    assert positions.shape == (9,) and np.all(np.isfinite(positions))
    assert [msg.position[list(msg.name).index(n)] for n in JOINT_NAMES] == list(positions)


@given(st.lists(floats, min_size=6, max_size=6))
@FUZZ
def test_twist_conversion_never_fails_otherwise(values: list[float]) -> None:
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y, msg.angular.z = values
    try:
        out = twist_to_array(msg)
    except MessageRejected as exc:
        assert exc.reason == "twist_not_finite" and not all(math.isfinite(v) for v in values)
        return
    assert list(out) == [values[0], values[1], values[5]]


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.sampled_from([10**400, -(10**400)]) | st.floats()
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=20,
)


@st.composite
def closed_action_texts(draw: st.DrawFn) -> str:
    kind = draw(st.integers(0, 3))
    if kind == 0:
        return draw(st.text(max_size=60))  # anything, mostly not JSON
    if kind == 1:
        return json.dumps(draw(json_values))
    frames = draw(st.integers(0, 4))
    record: dict[str, object] = {
        "session": draw(st.one_of(st.integers(), json_values)),
        "action_id": draw(st.one_of(st.integers(), json_values)),
        "start_stamp_ns": draw(st.integers(-5, 10)), "end_stamp_ns": draw(st.integers(-5, 10)),
        "closed_by": draw(st.one_of(st.text(max_size=5), json_values)),
        "cluster_ids": draw(st.lists(st.integers(-2, 50), min_size=frames, max_size=frames) | json_values),
        "tokens": draw(st.lists(st.integers(-2, 50), max_size=4) | json_values),
        "features": draw(st.lists(st.lists(st.one_of(st.floats(-3, 3), floats, st.booleans()),
                                           min_size=FEATURE_DIM - 1, max_size=FEATURE_DIM + 1),
                                  min_size=frames, max_size=frames) | json_values),
        "encoder_sha256": draw(st.text(max_size=4)),
    }
    for key in draw(st.lists(st.sampled_from(sorted(record)), max_size=2)) if kind == 3 else []:
        record.pop(key, None)
    return json.dumps(record)  # NaN/Infinity become non-standard JSON tokens, which json.loads accepts


@given(closed_action_texts())
@FUZZ
def test_closed_action_decoding_never_fails_otherwise(text: str) -> None:
    msg = String(data=text)
    try:
        action = ClosedAction.from_msg(msg)
    except MessageRejected as exc:
        assert exc.reason.startswith(("json_", "action_")), exc
        return
    assert action.features.shape[0] == len(action.cluster_ids) and action.features.shape[1] >= 1
    assert np.all(np.isfinite(action.features)) and action.tokens and min(action.tokens) >= 0


HOSTILE_JSON = ("[" * 100000, '{"session":' + "9" * 5000 + "}", '{"x": 1' + "0" * 400 + "}", '{"a":' * 5000 + "1"
                + "}" * 5000, '{"x": ' + "-" * 10 + "1}", '"' + "\\u0000" * 1000 + '"')
"""Texts that once ended a node (RecursionError, the int digit limit, float overflow) and their relatives."""


@given(st.text(max_size=80))
@FUZZ
def test_json_strings_never_fail_otherwise(text: str) -> None:
    try:
        parse_json_object(text)
    except MessageRejected as exc:
        assert exc.reason.startswith("json_")


@pytest.mark.parametrize("text", HOSTILE_JSON, ids=["deep_list", "long_int", "huge_float", "deep_object",
                                                    "bad_number", "nul_escapes"])
def test_hostile_json_is_one_rejection_on_every_record(text: str) -> None:
    for decode in (parse_json_object, lambda t: ClosedAction.from_msg(String(data=t)),
                   lambda t: CaptionDetail.from_msg(String(data=t))):
        try:
            decode(text)
        except MessageRejected as exc:
            assert exc.reason.startswith(("json_", "action_", "detail_")) and len(str(exc)) <= 300, exc
        else:
            raise AssertionError(f"accepted {text[:40]!r}")
