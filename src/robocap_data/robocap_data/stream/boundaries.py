"""Deciding from the stream itself when an action ends: the robot holds still for a hold time, or, with the
bundle's end-pose model (robocap_data.stream.end_pose), holds still for a few frames in the pose that ends actions.

An executive that announces the end of each task (a boundary stamp) gives lower latency; once such hints have been
seen, stillness only closes an action after a much longer fallback hold, so a lost hint cannot merge two actions
and a pause inside an action cannot split it.

A segmenter that joins a stream (it was started or restarted, or the stream had a gap or a clock reset) is out of
sync until it knows no action is open: the robot held still for hold_time_s, held still in an end pose (with an
end-pose model: a robot found at rest syncs at once), or an executive boundary hint arrived.
Frames of an action that was already under way (even one paused when the stream was joined) are never closed into
an action of their own; that action is counted in `lost`.
"""

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from robocap_data.domain import EpisodeRecording
from robocap_data.stream.end_pose import EndPoseModel, fit_end_pose_model
from robocap_data.stream.frames import Frame
from robocap_msgs_py.config import ConfigError, fmt, setting, validate
from robocap_msgs_py.wire import MAX_ACTION_FRAMES


@dataclass(frozen=True)
class BoundaryConfig:
    """Stillness thresholds and hold times; the thresholds may change while a segmenter runs."""

    hold_time_s: float = setting(3.0, "Still this long (stamp time) after the last motion: the action has ended; "
                                      "must exceed the pauses inside an action", unit="s", range=(0.1, 60.0),
                                 live=True)
    joint_tolerance: float = setting(2e-3, "Largest per-frame joint change that counts as still", unit="rad or m",
                                     range=(0.0, None), open=(True, False), live=True)
    twist_tolerance: float = setting(5e-3, "Largest base speed component that counts as still", unit="m/s, rad/s",
                                     range=(0.0, None), open=(True, False), live=True)
    min_action_frames: int = setting(3, "Moving bursts shorter than this many frames are jitter, not actions",
                                     range=(1, None), live=True)
    max_action_s: float = setting(180.0, "An action still open after this long is closed anyway", unit="s",
                                  range=(0.0, None), open=(True, False))
    end_pose_frames: int = setting(
        2, "With the bundle's end-pose model and no boundary hints: still this many frames in an end pose ends the "
           "action, and a segmenter joining a stream syncs (0: stillness for hold_time_s only)", range=(0, None),
        live=True)
    boundary_fallback_factor: float = setting(
        4.0, "With executive boundary hints present, stillness closes an action only after hold_time_s times this",
        range=(1.0, None), live=True)
    max_frame_gap_s: float = setting(
        2.0, "Consecutive frames further apart than this (stamp time): the stream was interrupted, an open action "
             "is dropped as lost and the segmenter re-synchronises", unit="s", range=(0.0, 600.0), open=(True, False))

    def __post_init__(self) -> None:
        validate(self)
        if self.max_action_s <= self.hold_time_s:
            raise ConfigError("max_action_s", f"must exceed hold_time_s ({fmt(self.hold_time_s)}), "
                                              f"got {fmt(self.max_action_s)}")


def fit_end_pose(recordings: Iterable[EpisodeRecording], config: BoundaryConfig | None = None) -> EndPoseModel:
    """The end-pose model of a bundle, fitted on its training recordings (one whole action each) with the stillness
    thresholds of `config` (default: the segmenter's defaults); deterministic, milliseconds."""
    boundary = config if config is not None else BoundaryConfig()
    return fit_end_pose_model([(r.joints, r.twist) for r in recordings], boundary.joint_tolerance,
                              boundary.twist_tolerance)


MAX_PENDING_HINTS = 16
"""Boundary hints waiting for their frame are at most this many (a flood of hints costs nothing)."""


@dataclass(frozen=True)
class ActionSegment:
    """The frames of one closed action."""

    frames: tuple[Frame, ...]
    closed_by: str
    """'hold' (stillness), 'end_pose' (stillness in an end pose), 'boundary' (executive hint), 'max_length' or
    'flush' (end of stream)."""

    @property
    def start_stamp_ns(self) -> int:
        return self.frames[0].stamp_ns

    @property
    def end_stamp_ns(self) -> int:
        return self.frames[-1].stamp_ns


def is_moving(previous: Frame, frame: Frame, config: BoundaryConfig) -> bool:
    """Whether the robot moved between two consecutive frames."""
    joint_change = float(np.max(np.abs(frame.joints - previous.joints)))
    speed = float(np.max(np.abs(frame.twist)))
    return joint_change > config.joint_tolerance or speed > config.twist_tolerance


def moving_span(frames: Sequence[Frame], config: BoundaryConfig) -> tuple[int, int] | None:
    """Indices (first, last) of the frames where the robot moves relative to the frame before; None if never."""
    moving = [i for i in range(1, len(frames)) if is_moving(frames[i - 1], frames[i], config)]
    return (moving[0], moving[-1]) if moving else None


@dataclass
class ActionSegmenter:
    """Consumes frames in stamp order and yields closed actions."""

    config: BoundaryConfig = field(default_factory=BoundaryConfig)
    """Read at every frame: `reconfigure` may swap it at any time (e.g. a live ROS parameter change)."""
    end_model: EndPoseModel | None = None
    """The bundle's end-pose model, if it has one (None: stillness for hold_time_s only)."""

    def __post_init__(self) -> None:
        self._previous: Frame | None = None
        self._still_frames = 0
        self._open: list[Frame] = []
        self._last_moving_ns: int | None = None
        self._pending_boundary_ns: list[int] = []
        self._hint_ids: set[str] = set()
        self.hints_seen = False
        self.ignored: Counter[str] = Counter()
        """Boundary hints not used, by reason: repeated_id (an action index already seen on this stream),
        future_stamp (further ahead of the newest frame than the frame-gap limit), too_many_pending,
        before_sync (older than the stream as joined), no_open_action (no action open at that stamp)."""
        self.lost: Counter[str] = Counter()
        """Actions seen only in part and therefore not closed, by reason (partial_start, stream_gap, ...)."""
        self._unsynced()

    def reconfigure(self, config: BoundaryConfig) -> None:
        """Use `config` from the next frame on, keeping everything seen so far (the open action, sync state,
        pending hints, counts)."""
        self.config = config

    def _unsynced(self) -> None:
        self.synced = False
        self._sync_first_ns: int | None = None
        self._partial_first_ns: int | None = None
        self._partial_last_moving_ns: int | None = None
        self._partial_counted = False  # the partial action in flight was counted already (by abandon())
        self._dropped_may_continue = False

    def _count_partial(self) -> None:
        if not self._partial_counted:
            self.lost["partial_start"] += 1

    def abandon(self, reason: str) -> bool:
        """The stream broke (e.g. the publisher's clock was reset): drop the open action, if any, as lost under
        `reason`, forget pending boundaries and re-synchronise. Returns whether an action was dropped."""
        dropped = bool(self._open) or (self._partial_first_ns is not None and not self._partial_counted)
        if dropped:
            self.lost[reason] += 1
        self._open = []
        self._last_moving_ns = None
        self._previous = None
        self._pending_boundary_ns.clear()
        # The stream may now come from another publisher: trust stillness again until a hint arrives.
        self.hints_seen = False
        self._hint_ids.clear()
        self._unsynced()
        # If the robot is moving in the first frames after the break, that is (probably) the action just
        # dropped going on: it is not counted a second time.
        self._dropped_may_continue = dropped
        return dropped

    @property
    def in_action(self) -> bool:
        return bool(self._open)

    def _at_rest(self, previous: Frame | None, frame: Frame) -> bool:
        """Still for end_pose_frames frames, now resting in a pose that ends actions (needs an end-pose model)."""
        n = self.config.end_pose_frames
        return (self.end_model is not None and n > 0 and self._still_frames >= n and previous is not None
                and self.end_model.is_at_rest(previous.joints, frame.joints, frame.twist))

    def _hold_ns(self) -> float:
        factor = self.config.boundary_fallback_factor if self.hints_seen else 1.0
        return self.config.hold_time_s * factor * 1e9

    def _close(self, upto_ns: int, closed_by: str) -> list[ActionSegment]:
        frames = [f for f in self._open if f.stamp_ns <= upto_ns]
        rest = [f for f in self._open if f.stamp_ns > upto_ns]
        self._open = []
        self._last_moving_ns = None
        out = [ActionSegment(tuple(frames), closed_by)] if len(frames) >= self.config.min_action_frames else []
        # Frames after the boundary belong to the next action only if the robot moves in them.
        if rest:
            self._previous = frames[-1] if frames else None
        for frame in rest:
            out += self._step(frame)
        return out

    def push(self, frame: Frame) -> list[ActionSegment]:
        """The next frame (stamp order); returns actions closed by it."""
        out: list[ActionSegment] = []
        out += self._step(frame)
        while self._pending_boundary_ns and frame.stamp_ns >= self._pending_boundary_ns[0]:
            out += self._apply_boundary(self._pending_boundary_ns.pop(0))
        return out

    def _sync_step(self, previous: Frame | None, frame: Frame, moving: bool) -> None:
        """Out of sync: in sync once no action can be open, i.e. the robot was still for a hold time (which by
        definition outlasts pauses inside an action) since the stream was joined or since its last motion. Motion
        seen before that belongs to an action joined midway (or whose start was not kept): `partial_start`."""
        if self._sync_first_ns is None:
            self._sync_first_ns = frame.stamp_ns
        if previous is None:
            return
        if moving:
            if self._partial_first_ns is None:
                self._partial_first_ns = previous.stamp_ns
                self._partial_counted = self._dropped_may_continue and previous.stamp_ns == self._sync_first_ns
            self._partial_last_moving_ns = frame.stamp_ns
            self._dropped_may_continue = False
            return
        self._dropped_may_continue = False
        if self._partial_first_ns is None:
            if frame.stamp_ns - self._sync_first_ns >= self._hold_ns() or self._at_rest(previous, frame):
                self.synced = True
            return
        assert self._partial_last_moving_ns is not None
        still_ns = frame.stamp_ns - self._partial_last_moving_ns
        if still_ns >= self._hold_ns() or self._at_rest(previous, frame) or (
            frame.stamp_ns - self._partial_first_ns > self.config.max_action_s * 1e9
        ):
            self._count_partial()
            self._unsynced()
            self.synced = True

    def _step(self, frame: Frame) -> list[ActionSegment]:
        previous, self._previous = self._previous, frame
        gap = previous is not None and frame.stamp_ns - previous.stamp_ns > self.config.max_frame_gap_s * 1e9
        # A gap while in sync, between actions, with the robot in the same pose on both sides (the publisher
        # paused): nothing was missed. Anything else may hide motion: drop what is open and re-synchronise.
        if gap and not (self.synced and not self._open and previous is not None
                        and not is_moving(previous, frame, self.config)):
            self.abandon("stream_gap")
            self._previous, previous = frame, None
        moving = previous is not None and is_moving(previous, frame, self.config)
        self._still_frames = 0 if previous is None or moving else self._still_frames + 1
        if not self.synced:
            self._sync_step(previous, frame, moving)
            return []
        if not self._open:
            if moving:
                self._open = [frame]
                self._last_moving_ns = frame.stamp_ns
            return []
        self._open.append(frame)
        if moving:
            self._last_moving_ns = frame.stamp_ns
        assert self._last_moving_ns is not None
        if (frame.stamp_ns - self._open[0].stamp_ns > self.config.max_action_s * 1e9
                or len(self._open) >= MAX_ACTION_FRAMES):
            return self._close(frame.stamp_ns, "max_length")
        if frame.stamp_ns - self._last_moving_ns >= self._hold_ns():
            return self._close(self._last_moving_ns, "hold")
        if not self.hints_seen and self._at_rest(previous, frame):
            return self._close(self._last_moving_ns, "end_pose")
        return []

    @property
    def ignored_boundaries(self) -> int:
        """How many boundary hints were not used (see `ignored` for why)."""
        return sum(self.ignored.values())

    def boundary(self, end_stamp_ns: int, hint_id: str = "") -> list[ActionSegment]:
        """An executive says the action `hint_id` (e.g. its index; may be empty) ended at `end_stamp_ns`; closes it
        now or once that frame has arrived. A hint is used only once per id, and only for a stamp of the stream: not
        far ahead of the newest frame, and inside the action open at that stamp (else it is counted in `ignored`)."""
        if hint_id and hint_id in self._hint_ids:
            self.ignored["repeated_id"] += 1
            return []
        newest = self._previous.stamp_ns if self._previous is not None else None
        if newest is not None and end_stamp_ns - newest > self.config.max_frame_gap_s * 1e9:
            self.ignored["future_stamp"] += 1
            return []
        if hint_id:
            self._hint_ids.add(hint_id)
        self.hints_seen = True
        if newest is not None and newest >= end_stamp_ns:
            return self._apply_boundary(end_stamp_ns)
        if len(self._pending_boundary_ns) >= MAX_PENDING_HINTS:
            self.ignored["too_many_pending"] += 1
            return []
        self._pending_boundary_ns.append(end_stamp_ns)
        self._pending_boundary_ns.sort()
        return []

    def _apply_boundary(self, end_stamp_ns: int) -> list[ActionSegment]:
        if not self.synced:
            if self._sync_first_ns is None or end_stamp_ns < self._sync_first_ns:
                self.ignored["before_sync"] += 1  # (e.g. an old hint replayed to a late joiner)
                return []
            # The action in flight when the stream was joined has ended.
            if self._partial_first_ns is not None and self._partial_first_ns <= end_stamp_ns:
                self._count_partial()
            if self._partial_last_moving_ns is not None and self._partial_last_moving_ns > end_stamp_ns:
                # A late hint: the next action is already under way and its first frames were not kept, so it
                # is partial too; stay out of sync until it ends.
                counted = self._partial_counted and self._partial_first_ns is not None \
                    and self._partial_first_ns > end_stamp_ns
                self._partial_first_ns = max(self._partial_first_ns or end_stamp_ns, end_stamp_ns)
                self._partial_counted = counted
                self._sync_first_ns = end_stamp_ns
                return []
            self._unsynced()
            self.synced = True
            return []
        if not self._open or self._open[0].stamp_ns > end_stamp_ns:
            self.ignored["no_open_action"] += 1
            return []
        return self._close(end_stamp_ns, "boundary")

    def flush(self) -> list[ActionSegment]:
        """End of stream: close the open action, if any."""
        self._pending_boundary_ns.clear()
        if not self.synced and self._partial_first_ns is not None:
            self._count_partial()
            self._unsynced()
        if not self._open:
            return []
        assert self._last_moving_ns is not None
        return self._close(self._last_moving_ns, "flush")
