"""The segmenter's closed action as JSON in a std_msgs/String (decodable by a stock `ros2 topic echo`)."""

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from std_msgs.msg import String

from robocap_msgs_py.conversions import MessageRejected, dict_to_json_string, json_string_to_dict

FEATURE_DIM = 22


@dataclass(frozen=True)
class ClosedAction:
    """One action as the segmenter closed it: its frames' cluster ids, BPE tokens and standardised features."""

    session: int
    """Start time (ns) of the segmenter process that closed it: action ids restart with each session."""
    action_id: int
    start_stamp_ns: int
    end_stamp_ns: int
    closed_by: str
    cluster_ids: tuple[int, ...]
    tokens: tuple[int, ...]
    features: npt.NDArray[np.float32]
    """[T, 22] standardised frame vectors, T = len(cluster_ids)."""
    encoder_sha256: str
    """sha256 of the frame encoder that made the tokens: a captioner must use the same one."""

    def __post_init__(self) -> None:
        if self.features.ndim != 2 or self.features.shape != (len(self.cluster_ids), FEATURE_DIM):
            raise MessageRejected(
                "action_features_shape",
                f"features {self.features.shape} do not match {len(self.cluster_ids)} frames x {FEATURE_DIM}",
            )
        if not self.tokens or not self.cluster_ids:
            raise MessageRejected("action_empty", "an action needs at least one frame and one token")
        if self.end_stamp_ns < self.start_stamp_ns:
            raise MessageRejected("action_stamps", f"end {self.end_stamp_ns} before start {self.start_stamp_ns}")
        if not np.all(np.isfinite(self.features)):
            raise MessageRejected("action_features_not_finite", "features contain NaN or Inf")
        if min(self.tokens) < 0 or min(self.cluster_ids) < 0:
            raise MessageRejected("action_negative_id", "token and cluster ids must be >= 0")


def closed_action_to_msg(action: ClosedAction) -> String:
    """JSON with float32 features written exactly (shortest repr of each float32 value)."""
    return dict_to_json_string(
        {
            "session": action.session,
            "action_id": action.action_id,
            "start_stamp_ns": action.start_stamp_ns,
            "end_stamp_ns": action.end_stamp_ns,
            "closed_by": action.closed_by,
            "cluster_ids": list(action.cluster_ids),
            "tokens": list(action.tokens),
            "features": [[float(v) for v in row] for row in action.features],
            "encoder_sha256": action.encoder_sha256,
        }
    )


_KEYS = ("session", "action_id", "start_stamp_ns", "end_stamp_ns", "closed_by", "cluster_ids", "tokens", "features",
         "encoder_sha256")


def _int_list(data: dict[str, object], key: str) -> tuple[int, ...]:
    value = data[key]
    if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise MessageRejected("action_field_type", f"'{key}' must be a list of integers")
    return tuple(value)


def _int(data: dict[str, object], key: str) -> int:
    value = data[key]
    if not isinstance(value, int) or isinstance(value, bool):
        raise MessageRejected("action_field_type", f"'{key}' must be an integer, got {value!r}")
    return value


def msg_to_closed_action(msg: String) -> ClosedAction:
    """A validated ClosedAction from its JSON message."""
    data = json_string_to_dict(msg, required=_KEYS)
    rows = data["features"]
    if not isinstance(rows, list) or not all(
        isinstance(r, list) and all(isinstance(v, int | float) and not isinstance(v, bool) for v in r) for r in rows
    ):
        raise MessageRejected("action_field_type", "'features' must be a list of lists of numbers")
    if any(len(r) != FEATURE_DIM for r in rows):
        raise MessageRejected("action_features_shape", f"every feature row needs {FEATURE_DIM} values")
    if any(not math.isfinite(v) for r in rows for v in r):
        raise MessageRejected("action_features_not_finite", "features contain NaN or Inf")
    features = np.array(rows, dtype=np.float32).reshape(len(rows), FEATURE_DIM)
    return ClosedAction(
        session=_int(data, "session"),
        action_id=_int(data, "action_id"),
        start_stamp_ns=_int(data, "start_stamp_ns"),
        end_stamp_ns=_int(data, "end_stamp_ns"),
        closed_by=str(data["closed_by"]),
        cluster_ids=_int_list(data, "cluster_ids"),
        tokens=_int_list(data, "tokens"),
        features=features,
        encoder_sha256=str(data["encoder_sha256"]),
    )
