"""Pairing the JointState, Twist and Image streams into frames by stamp, robust to out-of-order arrival.

JointState and Image carry stamps and are paired on equal stamps. geometry_msgs/Twist has no header, so a twist is
attributed to the latest JointState that arrived before it and has no twist yet (the simulator publishes joint
state, twist and image in that order each tick); a frame with no twist keeps the previous one.
"""

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from robocap_msgs_py.config import ConfigError, fmt, setting, validate
from robocap_msgs_py.conversions import MessageRejected


@dataclass(frozen=True)
class AssemblyConfig:
    """How long to wait for the other half of a frame, and what counts as a clock jump."""

    reorder_window_s: float = setting(
        1.0, "A frame missing its image or joints this long (stamp time) after newer stamps arrived is dropped",
        unit="s", range=(0.0, 60.0), open=(True, False))
    clock_jump_s: float = setting(10.0, "A stamp this far behind the newest one means the publisher's clock "
                                        "restarted: start afresh", unit="s", range=(0.0, None), open=(True, False))
    clock_reset_frames: int = setting(3, "This many consecutive increasing JointState stamps behind the last frame "
                                         "also mean a clock restart (a publisher whose clock went back by less "
                                         "than clock_jump_s)", range=(2, None))

    def __post_init__(self) -> None:
        validate(self)
        if self.clock_jump_s <= self.reorder_window_s:
            raise ConfigError("clock_jump_s", f"must be larger than reorder_window_s ({fmt(self.reorder_window_s)}), "
                                              f"got {fmt(self.clock_jump_s)}")


MAX_PENDING_FRAMES = 64
"""Halves of frames (joints without image or image without joints) waiting for their other half: at most this many
(at the paper's 0.3 s period and a 1 s reorder window, 4 are ever needed)."""


@dataclass(frozen=True)
class Frame:
    """One observation tick: joints [9], base twist [3], image [120, 160, 3] uint8."""

    stamp_ns: int
    joints: npt.NDArray[np.float64]
    twist: npt.NDArray[np.float64]
    image: npt.NDArray[np.uint8]


@dataclass
class _Partial:
    joints: npt.NDArray[np.float64] | None = None
    image: npt.NDArray[np.uint8] | None = None
    twist: npt.NDArray[np.float64] | None = None


@dataclass
class FrameAssembler:
    """Collects halves of frames and releases complete frames in stamp order."""

    config: AssemblyConfig = field(default_factory=AssemblyConfig)
    dropped: Counter[str] = field(default_factory=Counter)
    """Frames given up on, by reason (image_missing, joints_missing, clock_jump); rejected messages raise instead."""
    clock_resets: int = 0
    """How often the publisher's clock went back (restarted publisher): everything pending was dropped."""

    def __post_init__(self) -> None:
        self._pending: dict[int, _Partial] = {}
        self._last_emitted_ns: int | None = None
        self._newest_ns: int | None = None
        self._last_twist = np.zeros(3)
        self._twist_target_ns: int | None = None
        self._orphan_twist: npt.NDArray[np.float64] | None = None
        self._stale_joints: list[int] = []

    def reset(self) -> None:
        """Forget everything pending (e.g. after a clock jump)."""
        self.__post_init__()

    def _clock_reset(self) -> None:
        self.dropped["clock_jump"] += len(self._pending) or 1
        self.clock_resets += 1
        self.reset()

    def _check_stamp(self, stamp_ns: int, joints: bool = False) -> None:
        if self._newest_ns is not None and self._newest_ns - stamp_ns > self.config.clock_jump_s * 1e9:
            self._clock_reset()
            return
        if self._last_emitted_ns is not None and stamp_ns <= self._last_emitted_ns:
            if joints:
                run = self._stale_joints
                if run and stamp_ns <= run[-1]:
                    run.clear()
                run.append(stamp_ns)
                if len(run) >= self.config.clock_reset_frames:
                    self._clock_reset()
                    return
            raise MessageRejected(
                "stale_stamp",
                f"stamp {stamp_ns} ns is not newer than the last frame already used ({self._last_emitted_ns} ns)",
            )

    def _slot(self, stamp_ns: int) -> _Partial:
        if stamp_ns not in self._pending and len(self._pending) >= MAX_PENDING_FRAMES:
            # A flood of halves (e.g. images with no joint states, 1 us apart, all inside the reorder window): the
            # oldest waiting half is given up on, so memory stays bounded.
            oldest = min(self._pending)
            part = self._pending.pop(oldest)
            self.dropped["image_missing" if part.image is None else "joints_missing"] += 1
        self._newest_ns = stamp_ns if self._newest_ns is None else max(self._newest_ns, stamp_ns)
        return self._pending.setdefault(stamp_ns, _Partial())

    def add_joints(self, stamp_ns: int, joints: npt.NDArray[np.float64]) -> list[Frame]:
        """A validated joint vector; returns the frames that became complete and releasable."""
        self._check_stamp(stamp_ns, joints=True)
        slot = self._slot(stamp_ns)
        if slot.joints is not None:
            raise MessageRejected("duplicate_stamp", f"a JointState with stamp {stamp_ns} ns was already received")
        self._stale_joints.clear()
        slot.joints = joints
        if self._orphan_twist is not None:
            slot.twist, self._orphan_twist = self._orphan_twist, None
        else:
            self._twist_target_ns = stamp_ns
        return self._release()

    def add_image(self, stamp_ns: int, image: npt.NDArray[np.uint8]) -> list[Frame]:
        """A validated image; returns the frames that became complete and releasable."""
        self._check_stamp(stamp_ns)
        slot = self._slot(stamp_ns)
        if slot.image is not None:
            raise MessageRejected("duplicate_stamp", f"an Image with stamp {stamp_ns} ns was already received")
        slot.image = image
        return self._release()

    def add_twist(self, twist: npt.NDArray[np.float64]) -> list[Frame]:
        """A validated (vx, vy, wz), attributed to the latest JointState still without a twist."""
        target = self._twist_target_ns
        if target is not None and target in self._pending and self._pending[target].twist is None:
            self._pending[target].twist = twist
            self._twist_target_ns = None
        else:
            self._orphan_twist = twist
        return self._release()

    def _release(self) -> list[Frame]:
        out: list[Frame] = []
        assert self._newest_ns is not None or not self._pending
        window_ns = self.config.reorder_window_s * 1e9
        for stamp in sorted(self._pending):
            part = self._pending[stamp]
            complete = part.joints is not None and part.image is not None
            if not complete:
                if self._newest_ns is not None and self._newest_ns - stamp > window_ns:
                    self.dropped["image_missing" if part.image is None else "joints_missing"] += 1
                    del self._pending[stamp]
                    continue
                break  # keep stamp order: wait for this frame before releasing later ones
            if part.twist is None and stamp == self._twist_target_ns and stamp == self._newest_ns:
                break  # its twist is probably in flight
            twist = self._last_twist if part.twist is None else part.twist
            self._last_twist = twist
            assert part.joints is not None and part.image is not None
            out.append(Frame(stamp, part.joints, twist, part.image))
            self._last_emitted_ns = stamp
            del self._pending[stamp]
        return out

    def flush(self) -> list[Frame]:
        """Release every complete frame now (end of stream), dropping incomplete ones."""
        out: list[Frame] = []
        for stamp in sorted(self._pending):
            part = self._pending.pop(stamp)
            if part.joints is None or part.image is None:
                self.dropped["image_missing" if part.image is None else "joints_missing"] += 1
                continue
            twist = self._last_twist if part.twist is None else part.twist
            self._last_twist = twist
            out.append(Frame(stamp, part.joints, twist, part.image))
            self._last_emitted_ns = stamp
        return out
