"""Deciding from the stream itself when an action ends: the robot holds still for a hold time.

An executive that announces the end of each task (a boundary stamp) gives lower latency; once such hints have been
seen, stillness only closes an action after a much longer fallback hold, so a lost hint cannot merge two actions
and a pause inside an action cannot split it.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from robocap_segmenter.frame_assembly import Frame


@dataclass(frozen=True)
class BoundaryConfig:
    """Stillness thresholds and hold times."""

    hold_time_s: float = 3.0
    """Still this long (stamp time) after the last motion: the action has ended. Must exceed in-action pauses."""
    joint_tolerance: float = 2e-3
    """Largest per-frame joint change (rad or m) that counts as still."""
    twist_tolerance: float = 5e-3
    """Largest base speed component (m/s, rad/s) that counts as still."""
    min_action_frames: int = 3
    """Moving bursts shorter than this are jitter, not actions."""
    max_action_s: float = 180.0
    """An action still open after this long is closed anyway."""
    boundary_fallback_factor: float = 4.0
    """With executive boundary hints present, stillness closes an action only after hold_time_s times this."""

    def __post_init__(self) -> None:
        if not 0.1 <= self.hold_time_s <= 60.0:
            raise ValueError(f"hold_time_s must be in [0.1, 60], got {self.hold_time_s}")
        if self.joint_tolerance <= 0 or self.twist_tolerance <= 0:
            raise ValueError("joint_tolerance and twist_tolerance must be > 0")
        if self.min_action_frames < 1:
            raise ValueError(f"min_action_frames must be >= 1, got {self.min_action_frames}")
        if self.max_action_s <= self.hold_time_s:
            raise ValueError(f"max_action_s ({self.max_action_s}) must exceed hold_time_s ({self.hold_time_s})")
        if self.boundary_fallback_factor < 1.0:
            raise ValueError(f"boundary_fallback_factor must be >= 1, got {self.boundary_fallback_factor}")


@dataclass(frozen=True)
class ActionSegment:
    """The frames of one closed action."""

    frames: tuple[Frame, ...]
    closed_by: str
    """'hold' (stillness), 'boundary' (executive hint), 'max_length' or 'flush' (end of stream)."""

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

    def __post_init__(self) -> None:
        self._previous: Frame | None = None
        self._open: list[Frame] = []
        self._last_moving_ns: int | None = None
        self._pending_boundary_ns: list[int] = []
        self.hints_seen = False
        self.ignored_boundaries = 0

    @property
    def in_action(self) -> bool:
        return bool(self._open)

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

    def _step(self, frame: Frame) -> list[ActionSegment]:
        previous, self._previous = self._previous, frame
        moving = previous is not None and is_moving(previous, frame, self.config)
        if not self._open:
            if moving:
                self._open = [frame]
                self._last_moving_ns = frame.stamp_ns
            return []
        self._open.append(frame)
        if moving:
            self._last_moving_ns = frame.stamp_ns
        assert self._last_moving_ns is not None
        if frame.stamp_ns - self._open[0].stamp_ns > self.config.max_action_s * 1e9:
            return self._close(frame.stamp_ns, "max_length")
        if frame.stamp_ns - self._last_moving_ns >= self._hold_ns():
            return self._close(self._last_moving_ns, "hold")
        return []

    def boundary(self, end_stamp_ns: int) -> list[ActionSegment]:
        """An executive says the action ended at `end_stamp_ns`; closes it now or once that frame has arrived."""
        self.hints_seen = True
        if self._previous is not None and self._previous.stamp_ns >= end_stamp_ns:
            return self._apply_boundary(end_stamp_ns)
        self._pending_boundary_ns.append(end_stamp_ns)
        self._pending_boundary_ns.sort()
        return []

    def _apply_boundary(self, end_stamp_ns: int) -> list[ActionSegment]:
        if not self._open or self._open[0].stamp_ns > end_stamp_ns:
            self.ignored_boundaries += 1
            return []
        return self._close(end_stamp_ns, "boundary")

    def flush(self) -> list[ActionSegment]:
        """End of stream: close the open action, if any."""
        self._pending_boundary_ns.clear()
        if not self._open:
            return []
        assert self._last_moving_ns is not None
        return self._close(self._last_moving_ns, "flush")
