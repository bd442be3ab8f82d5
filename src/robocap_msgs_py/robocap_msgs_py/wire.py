"""The JSON records the graph sends in std_msgs/String, one typed class each, with `to_msg` and `from_msg`.

Custom .msg packages cannot be built from the PyPI ROS wheels, so structured records travel as JSON (readable with a
stock `ros2 topic echo`). Everything that arrives is hostile until checked: `parse_json_object` bounds the size,
nesting depth and numbers of a message before any field is read, and every `from_msg` raises `MessageRejected`
(with a short reason key, counted on /diagnostics) for anything it cannot use, never another exception.

| record | topic | sent by |
|---|---|---|
| `ActionRecord` | /robot/ground_truth/action | the simulator: what the robot really did |
| `FrameTokens` | /robot/segmenter/tokens | the segmenter, per frame |
| `ClosedAction` | /robot/segmenter/action | the segmenter, per closed action |
| `CaptionDetail` | /robot/caption/detail | the captioner, per caption |
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from std_msgs.msg import String

from robocap_msgs_py.conversions import MessageRejected

MAX_MESSAGE_BYTES: Final[int] = 4 * 1024 * 1024
"""Largest JSON record accepted (a closed action of MAX_ACTION_FRAMES 22-wide frames is about 0.5 MB)."""
MAX_DEPTH: Final[int] = 6
"""Deepest nesting of lists and objects a record may have (the deepest one, a closed action, has 3)."""
MAX_ACTION_FRAMES: Final[int] = 2000
"""Most frames one action may have: 10 min at the paper's 0.3 s period. The segmenter closes an action at this
length, and the captioner refuses a longer one."""
MAX_FRAME_WIDTH: Final[int] = 512
"""Most numbers per frame vector (joints + base velocity + image embedding)."""
MAX_ABS_INT: Final[int] = 2**63 - 1
"""Integers beyond int64 are refused (stamps in ns and session ids are about 1.8e18)."""
MAX_ABS_FLOAT: Final[float] = 1e30
"""Non-integer numbers beyond this (or non-finite) are refused: nothing the graph sends is that large, and a larger
one would overflow float32 (features) further on."""
MAX_TEXT: Final[int] = 4096
"""Longest string field (a caption, a hash, a reason)."""


# ------------------------------------------------------------------------------------------------ the guard

def _check_tree(value: object, depth: int) -> None:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        if isinstance(value, str) and len(value) > MAX_TEXT:
            raise MessageRejected("json_too_large", f"a string of {len(value)} characters (at most {MAX_TEXT})")
        return
    if isinstance(value, int):
        if abs(value) > MAX_ABS_INT:
            raise MessageRejected("json_number_range", f"integer with {len(str(value))} digits is out of range")
        return
    if isinstance(value, float):
        if not math.isfinite(value) or abs(value) > MAX_ABS_FLOAT:
            raise MessageRejected("json_number_range", f"number {value!r} is out of range (|x| <= {MAX_ABS_FLOAT:g})")
        return
    if depth >= MAX_DEPTH:
        raise MessageRejected("json_too_deep", f"nested deeper than {MAX_DEPTH} levels")
    children = value.values() if isinstance(value, dict) else value
    for child in children:  # type: ignore[attr-defined,union-attr]
        _check_tree(child, depth + 1)


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not JSON")


def parse_json_object(text: str, max_bytes: int = MAX_MESSAGE_BYTES) -> dict[str, Any]:
    """The JSON object in `text`, or MessageRejected: too large, not JSON, not an object, too deep, or holding a
    number out of range (NaN, Infinity, beyond int64 or MAX_ABS_FLOAT, an integer of thousands of digits)."""
    if len(text) > max_bytes:
        raise MessageRejected("json_too_large", f"{len(text)} bytes (at most {max_bytes})")
    try:
        data = json.loads(text, parse_constant=_refuse_constant)
    # JSONDecodeError, NaN/Infinity, Python's limit on the digits of an int, and "[[[[..." beyond the recursion limit
    except (ValueError, RecursionError) as exc:
        raise MessageRejected("json_invalid", f"not JSON: {str(exc)[:200]}") from None
    if not isinstance(data, dict):
        raise MessageRejected("json_not_object", f"expected a JSON object, got {type(data).__name__}")
    _check_tree(data, 0)
    return data


def json_msg(data: dict[str, Any]) -> String:
    """A std_msgs/String holding compact, key-sorted JSON."""
    return String(data=json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False))


# ------------------------------------------------------------------------------------------- field readers

def _field(data: dict[str, Any], key: str, record: str) -> Any:
    if key not in data:
        raise MessageRejected("json_missing_keys", f"{record}: missing key '{key}'")
    return data[key]


def _int(data: dict[str, Any], key: str, record: str, minimum: int | None = None) -> int:
    value = _field(data, key, record)
    if not isinstance(value, int) or isinstance(value, bool):
        raise MessageRejected(f"{record}_field_type", f"'{key}' must be an integer, got {value!r:.80}")
    if minimum is not None and value < minimum:
        raise MessageRejected(f"{record}_field_range", f"'{key}' must be >= {minimum}, got {value}")
    return value


def _float(data: dict[str, Any], key: str, record: str) -> float:
    value = _field(data, key, record)
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise MessageRejected(f"{record}_field_type", f"'{key}' must be a number, got {value!r:.80}")
    return float(value)


def _str(data: dict[str, Any], key: str, record: str, optional: bool = False) -> str | None:
    value = _field(data, key, record)
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise MessageRejected(f"{record}_field_type", f"'{key}' must be a string, got {value!r:.80}")
    return value


def _bool(data: dict[str, Any], key: str, record: str) -> bool:
    value = _field(data, key, record)
    if not isinstance(value, bool):
        raise MessageRejected(f"{record}_field_type", f"'{key}' must be true or false, got {value!r:.80}")
    return value


def _ids(data: dict[str, Any], key: str, record: str) -> tuple[int, ...]:
    value = _field(data, key, record)
    if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise MessageRejected(f"{record}_field_type", f"'{key}' must be a list of integers")
    if len(value) > MAX_ACTION_FRAMES:
        raise MessageRejected(f"{record}_too_long", f"'{key}' has {len(value)} entries (at most {MAX_ACTION_FRAMES})")
    if any(v < 0 for v in value):
        raise MessageRejected("action_negative_id", f"'{key}': ids must be >= 0")
    return tuple(value)


# ------------------------------------------------------------------------------------------------- records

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
    """[T, D] standardised frame vectors, T = len(cluster_ids), D = the bundle's frame width."""
    encoder_sha256: str
    """sha256 of the frame encoder that made the tokens: a captioner must use the same one."""

    def __post_init__(self) -> None:
        if self.features.ndim != 2 or self.features.shape[0] != len(self.cluster_ids):
            raise MessageRejected("action_features_shape",
                                  f"features {self.features.shape} do not match {len(self.cluster_ids)} frames")
        if not 1 <= self.features.shape[1] <= MAX_FRAME_WIDTH:
            raise MessageRejected("action_features_shape", f"frames of {self.features.shape[1]} numbers")
        if not self.tokens or not self.cluster_ids:
            raise MessageRejected("action_empty", "an action needs at least one frame and one token")
        if len(self.cluster_ids) > MAX_ACTION_FRAMES:
            raise MessageRejected("action_too_long", f"{len(self.cluster_ids)} frames (at most {MAX_ACTION_FRAMES})")
        if self.end_stamp_ns < self.start_stamp_ns:
            raise MessageRejected("action_stamps", f"end {self.end_stamp_ns} before start {self.start_stamp_ns}")
        if not np.all(np.isfinite(self.features)):
            raise MessageRejected("action_features_not_finite", "features contain NaN or Inf")
        if min(self.tokens) < 0 or min(self.cluster_ids) < 0:
            raise MessageRejected("action_negative_id", "token and cluster ids must be >= 0")

    @property
    def num_frames(self) -> int:
        return len(self.cluster_ids)

    def to_msg(self) -> String:
        """JSON with the float32 features written exactly (shortest repr of each float32 value)."""
        return json_msg({
            "session": self.session, "action_id": self.action_id, "start_stamp_ns": self.start_stamp_ns,
            "end_stamp_ns": self.end_stamp_ns, "closed_by": self.closed_by, "cluster_ids": list(self.cluster_ids),
            "tokens": list(self.tokens), "features": [[float(v) for v in row] for row in self.features],
            "encoder_sha256": self.encoder_sha256,
        })

    @classmethod
    def from_msg(cls, msg: String) -> ClosedAction:
        """A validated ClosedAction, or MessageRejected saying what is wrong."""
        data = parse_json_object(msg.data)
        r = "action"
        rows = _field(data, "features", r)
        if not isinstance(rows, list) or not all(
            isinstance(row, list) and all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
            for row in rows
        ):
            raise MessageRejected("action_field_type", "'features' must be a list of lists of numbers")
        if len(rows) > MAX_ACTION_FRAMES:
            raise MessageRejected("action_too_long", f"{len(rows)} frames (at most {MAX_ACTION_FRAMES})")
        width = len(rows[0]) if rows else 0
        if any(len(row) != width for row in rows):
            raise MessageRejected("action_features_shape", "feature rows of different lengths")
        features = np.array(rows, dtype=np.float32).reshape(len(rows), width)
        return cls(
            session=_int(data, "session", r), action_id=_int(data, "action_id", r, 0),
            start_stamp_ns=_int(data, "start_stamp_ns", r, 0), end_stamp_ns=_int(data, "end_stamp_ns", r, 0),
            closed_by=str(_str(data, "closed_by", r)), cluster_ids=_ids(data, "cluster_ids", r),
            tokens=_ids(data, "tokens", r), features=features, encoder_sha256=str(_str(data, "encoder_sha256", r)),
        )


@dataclass(frozen=True)
class CaptionDetail:
    """What the captioner said about one closed action, and how."""

    session: int
    action_id: int
    start_stamp_ns: int
    end_stamp_ns: int
    closed_by: str
    caption: str
    variant: str
    beam_size: int
    score: float
    finished: bool
    num_frames: int
    tokens: tuple[int, ...]
    attention: tuple[dict[str, Any], ...] | None
    """Per word: the input step attended to most ({word, peak_input, peak_weight, input_fraction}); None without
    attention."""
    caption_ms: float

    def to_msg(self) -> String:
        return json_msg({
            "session": self.session, "action_id": self.action_id, "start_stamp_ns": self.start_stamp_ns,
            "end_stamp_ns": self.end_stamp_ns, "closed_by": self.closed_by, "caption": self.caption,
            "variant": self.variant, "beam_size": self.beam_size, "score": round(self.score, 6),
            "finished": self.finished, "num_frames": self.num_frames, "tokens": list(self.tokens),
            "attention": None if self.attention is None else list(self.attention),
            "caption_ms": round(self.caption_ms, 3),
        })

    @classmethod
    def from_msg(cls, msg: String) -> CaptionDetail:
        data = parse_json_object(msg.data)
        r = "detail"
        attention = _field(data, "attention", r)
        if attention is not None and not (isinstance(attention, list) and all(isinstance(a, dict) for a in attention)):
            raise MessageRejected("detail_field_type", "'attention' must be null or a list of objects")
        return cls(
            session=_int(data, "session", r), action_id=_int(data, "action_id", r, 0),
            start_stamp_ns=_int(data, "start_stamp_ns", r, 0), end_stamp_ns=_int(data, "end_stamp_ns", r, 0),
            closed_by=str(_str(data, "closed_by", r)), caption=str(_str(data, "caption", r)),
            variant=str(_str(data, "variant", r)), beam_size=_int(data, "beam_size", r, 1),
            score=_float(data, "score", r), finished=_bool(data, "finished", r),
            num_frames=_int(data, "num_frames", r, 0), tokens=_ids(data, "tokens", r),
            attention=None if attention is None else tuple(attention), caption_ms=_float(data, "caption_ms", r),
        )


@dataclass(frozen=True)
class ActionRecord:
    """What the robot really did in one action (the simulator's ground truth, or a robot executive's log)."""

    index: int
    kind: str
    object_name: str | None
    place: str
    start_time: float
    """Seconds since the publisher started (simulated time for the simulator)."""
    end_time: float
    start_stamp_ns: int
    """Stamp of the action's first frame."""
    end_stamp_ns: int
    """Stamp of its last frame."""

    @property
    def slots(self) -> tuple[str, str | None, str]:
        """(kind, object_name, place): what a caption of it must say."""
        return self.kind, self.object_name, self.place

    def overlap_ns(self, start_ns: int, end_ns: int) -> int:
        """How long [start_ns, end_ns] overlaps this action (negative: apart by that much)."""
        return min(end_ns, self.end_stamp_ns) - max(start_ns, self.start_stamp_ns)

    def to_msg(self) -> String:
        return json_msg({"index": self.index, "kind": self.kind, "object_name": self.object_name,
                         "place": self.place, "start_time": self.start_time, "end_time": self.end_time,
                         "start_stamp_ns": self.start_stamp_ns, "end_stamp_ns": self.end_stamp_ns})

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ActionRecord:
        """From the JSON object of a ground-truth message (also as stored in bags)."""
        r = "truth"
        record = cls(
            index=_int(data, "index", r, 0), kind=str(_str(data, "kind", r)),
            object_name=_str(data, "object_name", r, optional=True), place=str(_str(data, "place", r)),
            start_time=_float(data, "start_time", r), end_time=_float(data, "end_time", r),
            start_stamp_ns=_int(data, "start_stamp_ns", r, 0), end_stamp_ns=_int(data, "end_stamp_ns", r, 0),
        )
        if record.end_stamp_ns < record.start_stamp_ns:
            raise MessageRejected("truth_stamps", f"end {record.end_stamp_ns} before start {record.start_stamp_ns}")
        return record

    @classmethod
    def from_msg(cls, msg: String) -> ActionRecord:
        return cls.from_dict(parse_json_object(msg.data))


@dataclass(frozen=True)
class FrameTokens:
    """The segmenter's view of one frame: its cluster, whether an action is open, BPE tokens that became final."""

    stamp_ns: int
    cluster_id: int
    in_action: bool
    action_id: int
    tokens: tuple[int, ...]

    def to_msg(self) -> String:
        return json_msg({"stamp_ns": self.stamp_ns, "cluster_id": self.cluster_id, "in_action": self.in_action,
                         "action_id": self.action_id, "tokens": list(self.tokens)})

    @classmethod
    def from_msg(cls, msg: String) -> FrameTokens:
        data = parse_json_object(msg.data)
        r = "tokens"
        return cls(stamp_ns=_int(data, "stamp_ns", r, 0), cluster_id=_int(data, "cluster_id", r, 0),
                   in_action=_bool(data, "in_action", r), action_id=_int(data, "action_id", r, 0),
                   tokens=_ids(data, "tokens", r))
