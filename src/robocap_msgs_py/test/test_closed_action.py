"""The segmenter's closed-action message: exact round trip and typed rejections."""

import json

import numpy as np
import pytest
from robocap_msgs_py.closed_action import ClosedAction, closed_action_to_msg, msg_to_closed_action
from robocap_msgs_py.conversions import MessageRejected, dict_to_json_string
from std_msgs.msg import String


def _action(**changes: object) -> ClosedAction:
    values: dict[str, object] = {
        "session": 7, "action_id": 3, "start_stamp_ns": 10, "end_stamp_ns": 20, "closed_by": "boundary",
        "cluster_ids": (1, 1, 2), "tokens": (151, 2),
        "features": np.random.default_rng(0).normal(size=(3, 22)).astype(np.float32), "encoder_sha256": "ab" * 32,
    }
    values.update(changes)
    return ClosedAction(**values)  # type: ignore[arg-type]


def test_round_trip_is_exact_including_float32_features() -> None:
    action = _action()
    back = msg_to_closed_action(closed_action_to_msg(action))
    assert back.tokens == action.tokens and back.cluster_ids == action.cluster_ids
    assert back.features.dtype == np.float32
    np.testing.assert_array_equal(back.features, action.features)
    assert back.encoder_sha256 == action.encoder_sha256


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
    good = closed_action_to_msg(_action())
    data = json.loads(good.data)
    for key, value, reason in [
        ("tokens", ["a"], "action_field_type"),
        ("action_id", 1.5, "action_field_type"),
        ("features", [[0.0] * 21] * 3, "action_features_shape"),
        ("features", "x", "action_field_type"),
    ]:
        bad = dict(data, **{key: value})
        with pytest.raises(MessageRejected) as info:
            msg_to_closed_action(dict_to_json_string(bad))
        assert info.value.reason == reason, key
    with pytest.raises(MessageRejected, match="json_missing_keys"):
        msg_to_closed_action(String(data='{"session": 1}'))
    nan_text = good.data.replace(str(data["features"][0][0]), "NaN", 1)
    with pytest.raises(MessageRejected, match="not_finite"):
        msg_to_closed_action(String(data=nan_text))
