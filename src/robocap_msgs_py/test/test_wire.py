"""The JSON records of the graph: exact round trips, typed rejections, and the guard against hostile JSON."""

import json

import numpy as np
import pytest
from std_msgs.msg import String

from robocap_msgs_py.conversions import MessageRejected
from robocap_msgs_py.wire import (
    MAX_ACTION_FRAMES,
    ActionRecord,
    CaptionDetail,
    ClosedAction,
    FrameTokens,
    json_msg,
    parse_json_object,
)


def _action(**changes: object) -> ClosedAction:
    values: dict[str, object] = {
        "session": 7, "action_id": 3, "start_stamp_ns": 10, "end_stamp_ns": 20, "closed_by": "boundary",
        "cluster_ids": (1, 1, 2), "tokens": (151, 2),
        "features": np.random.default_rng(0).normal(size=(3, 22)).astype(np.float32), "encoder_sha256": "ab" * 32,
    }
    values.update(changes)
    return ClosedAction(**values)  # type: ignore[arg-type]


def _detail() -> CaptionDetail:
    return CaptionDetail(session=7, action_id=3, start_stamp_ns=10, end_stamp_ns=20, closed_by="hold",
                         caption="bring the cup", variant="implicit", beam_size=5, score=-0.25, finished=True,
                         num_frames=3, tokens=(1, 2), attention=({"word": "bring", "peak_input": 0},), caption_ms=5.0)


def test_closed_action_round_trip_is_exact_including_float32_features() -> None:
    action = _action()
    back = ClosedAction.from_msg(action.to_msg())
    assert back.tokens == action.tokens and back.cluster_ids == action.cluster_ids
    assert back.features.dtype == np.float32
    np.testing.assert_array_equal(back.features, action.features)
    assert back.encoder_sha256 == action.encoder_sha256


def test_int64_stamps_and_session_ids_pass() -> None:
    assert parse_json_object('{"session": 1797451150117587374, "x": -9223372036854775807}')["session"] > 10**18


def test_every_record_round_trips() -> None:
    detail = _detail()
    assert CaptionDetail.from_msg(detail.to_msg()) == detail
    truth = ActionRecord(index=2, kind="bring", object_name=None, place="table", start_time=1.0, end_time=2.5,
                         start_stamp_ns=100, end_stamp_ns=200)
    assert ActionRecord.from_msg(truth.to_msg()) == truth
    assert truth.overlap_ns(150, 400) == 50 and truth.slots == ("bring", None, "table")
    tokens = FrameTokens(stamp_ns=5, cluster_id=3, in_action=True, action_id=0, tokens=(4,))
    assert FrameTokens.from_msg(tokens.to_msg()) == tokens
    assert json_msg({"b": 1, "a": [1, 2]}).data == '{"a":[1,2],"b":1}'


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"features": np.zeros((2, 22), dtype=np.float32)}, "action_features_shape"),
        ({"tokens": ()}, "action_empty"),
        ({"end_stamp_ns": 5}, "action_stamps"),
        ({"features": np.full((3, 22), np.nan, dtype=np.float32)}, "action_features_not_finite"),
        ({"tokens": (-1,)}, "action_negative_id"),
    ],
)
def test_invalid_actions_are_rejected(changes: dict[str, object], reason: str) -> None:
    with pytest.raises(MessageRejected) as info:
        _action(**changes)
    assert info.value.reason == reason


def test_malformed_json_fields_are_rejected() -> None:
    good = _action().to_msg()
    data = json.loads(good.data)
    for key, value, reason in [
        ("tokens", ["a"], "action_field_type"),
        ("action_id", 1.5, "action_field_type"),
        ("features", [[0.0] * 21, [0.0] * 22, [0.0] * 22], "action_features_shape"),
        ("features", "x", "action_field_type"),
        ("start_stamp_ns", None, "action_field_type"),
    ]:
        bad = dict(data, **{key: value})
        with pytest.raises(MessageRejected) as info:
            ClosedAction.from_msg(json_msg(bad))
        assert info.value.reason == reason, key
    with pytest.raises(MessageRejected, match="json_missing_keys"):
        ClosedAction.from_msg(String(data='{"session": 1}'))
    nan_text = good.data.replace(str(data["features"][0][0]), "NaN", 1)
    with pytest.raises(MessageRejected, match="json_invalid"):
        ClosedAction.from_msg(String(data=nan_text))


# Each of these ended the captioner (or, through /robot/caption/detail, the segmenter) with a traceback before the
# guard existed: a RecursionError, Python's limit on the digits of an int, an OverflowError in float conversion.
HOSTILE = {
    "deep_list": ("[" * 100000, "json_invalid"),
    "deep_object": ('{"a":' * 50 + "1" + "}" * 50, "json_too_deep"),
    "huge_int": ('{"session":' + "9" * 5000 + "}", "json_invalid"),
    "big_int": ('{"session":1' + "0" * 400 + "}", "json_number_range"),
    "beyond_int64": ('{"session": 9223372036854775808}', "json_number_range"),
    "infinity": ('{"x": 1e400}', "json_number_range"),
    "nan_token": ('{"x": NaN}', "json_invalid"),
    "not_object": ("[1, 2]", "json_not_object"),
    "not_json": ("not json", "json_invalid"),
    "long_text": ('{"x": "' + "a" * 10000 + '"}', "json_too_large"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_json_is_one_typed_rejection(case: str) -> None:
    text, reason = HOSTILE[case]
    with pytest.raises(MessageRejected) as info:
        parse_json_object(text)
    assert info.value.reason == reason
    assert len(str(info.value)) < 400  # the warning and the /diagnostics entry stay short


def test_a_valid_action_with_a_400_digit_feature_is_rejected() -> None:
    data = json.loads(_action().to_msg().data)
    text = json.dumps(data).replace(json.dumps(data["features"][0][0]), "1" + "0" * 400, 1)
    with pytest.raises(MessageRejected, match="json_number_range"):
        ClosedAction.from_msg(String(data=text))


def test_an_action_longer_than_the_bound_is_rejected() -> None:
    n = MAX_ACTION_FRAMES + 1
    with pytest.raises(MessageRejected, match="action_too_long"):
        _action(cluster_ids=(1,) * n, features=np.zeros((n, 22), dtype=np.float32))
    with pytest.raises(MessageRejected, match="json_too_large"):
        parse_json_object("{}" + " " * 5_000_000)
