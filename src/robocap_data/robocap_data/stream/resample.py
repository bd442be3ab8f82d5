"""Resampling a robot's asynchronous sensor streams into frames, one every `period_s` of message time.

Each source arrives at its own rate with its own stamps: joint positions (by name; one JointState or several partial
ones), camera images, base velocity (a stamped Odometry twist, or an unstamped Twist, which is stamped with the
latest joint state that arrived before it). The tick grid is anchored on the first joint state; a tick T becomes a
frame once every source has shown what it had at T (a message at or after T arrived) or, at the latest, once a
message `reorder_window_s` newer than T arrived:

- joints at T: interpolated between the samples around T (or the latest sample before T, `joint_sampling=hold`);
- the image: the latest one not newer than T;
- the twist: the mean of the samples since the previous tick (at most a period), else the latest before T.

A joint state within `snap_s` of a tick is taken as the tick itself, so a lockstep publisher (the simulator: joint
state, twist and image share one stamp every 0.3 s) gives exactly its own frames, stamps and values, unchanged. A
source older than its `max_*_age_s` at the tick holds the frame back (counted in `dropped`, by source): a frame is
never made up. After a gap in the joint states the grid re-anchors on the next one; a clock that goes back (a
restarted publisher) starts everything afresh (`clock_resets`).

Images are kept as given (e.g. a not yet decoded message) and converted by `decode_image` only when a frame uses
one, so a 30 Hz camera costs one conversion per frame, not one per message.
"""

from bisect import bisect_left, bisect_right, insort
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np
import numpy.typing as npt

from robocap_data.stream.frames import AssemblyConfig, Frame
from robocap_msgs_py.config import ConfigError, fmt, parse_mapping, setting, validate
from robocap_msgs_py.conversions import MessageRejected
from robocap_msgs_py.frame_layout import OBSERVATION_PERIOD_S, TWIST_SOURCES

ImageT = TypeVar("ImageT")

JOINT_SAMPLING = ("interpolate", "hold")
IMAGE_TRANSPORTS = ("raw", "compressed")


@dataclass(frozen=True)
class ResampleConfig:
    """Which streams feed the frames and how old a source may be at a tick."""

    joint_sampling: str = setting("interpolate", "Joint positions at a tick: interpolated between the joint states "
                                                 "around it, or the latest one before it (hold)",
                                  choices=JOINT_SAMPLING)
    joint_map: tuple[str, ...] = setting((), "The robot's joint names renamed onto the model's: "
                                             "['my_arm_lift:=arm_lift_joint', ...]")
    twist_source: str = setting("twist", "Base velocity from a geometry_msgs/Twist (base_velocity) or a "
                                         "nav_msgs/Odometry's twist (odom)", choices=TWIST_SOURCES)
    image_transport: str = setting("raw", "Camera as sensor_msgs/Image (hand_camera/image_raw) or CompressedImage "
                                          "jpeg/png (hand_camera/image_raw/compressed)", choices=IMAGE_TRANSPORTS)
    max_joint_age_s: float = setting(0.5, "A joint whose latest position is older than this at a tick holds the "
                                          "frame back", unit="s", range=(0.0, 60.0), open=(True, False))
    max_image_age_s: float = setting(0.5, "The latest image older than this at a tick holds the frame back",
                                     unit="s", range=(0.0, 60.0), open=(True, False))
    max_twist_age_s: float = setting(1.0, "The latest base velocity older than this at a tick holds the frame back",
                                     unit="s", range=(0.0, 60.0), open=(True, False))
    missing_joint_after_s: float = setting(2.0, "A model joint that no joint state has named after this long of "
                                                "joint states is reported missing (one error line; /diagnostics "
                                                "missing_joints)", unit="s", range=(0.0, 3600.0),
                                           open=(True, False))
    snap_s: float = setting(0.002, "A joint state this close to a tick is taken as the tick (lockstep publishers "
                                   "keep their own stamps)", unit="s", range=(0.0, 1.0))

    def __post_init__(self) -> None:
        validate(self)
        try:
            parse_joint_map(self.joint_map)
        except ValueError as exc:
            path, _, problem = str(exc).partition(": ")  # "joint_map[1]: ..." keeps the entry's index
            raise ConfigError(path, problem) from None


def parse_joint_map(entries: Sequence[str], what: str = "joint_map",
                    model_joints: Sequence[str] | None = None) -> dict[str, str]:
    """A joint map ``["ROBOT_NAME:=MODEL_NAME", ...]`` (robot name -> model name) as a dict; with `model_joints`,
    every target must be one of them. ValueError naming `what` and the bad entry."""
    mapping = parse_mapping(entries, what, example="my_arm_lift:=arm_lift_joint")
    if model_joints is not None:
        for i, target in enumerate(mapping.values()):
            if target not in model_joints:
                raise ValueError(f"{what}[{i}]: {target!r} is not a model joint; use one of {list(model_joints)}")
    if len(set(mapping.values())) != len(mapping):
        raise ValueError(f"{what}: two joints map onto the same model joint")
    return mapping


MAX_SAMPLES = 4096
"""Samples kept per joint (about 4 s of a 1 kHz joint-state publisher); older ones are dropped first."""
MAX_IMAGES = 64
MAX_TWISTS = 4096
MAX_JOINT_SOURCES = 256
"""Publication times of recent joint states kept to place unstamped twists (about 5 s of a 50 Hz publisher)."""
MAX_STAMP = 2**63


@dataclass
class _Series:
    """Stamped samples of one source, sorted by stamp, bounded."""

    limit: int
    stamps: list[int] = field(default_factory=list)
    values: list[object] = field(default_factory=list)

    def add(self, stamp: int, value: object) -> None:
        if not self.stamps or stamp >= self.stamps[-1]:  # the usual case: in stamp order
            self.stamps.append(stamp)
            self.values.append(value)
        else:
            i = bisect_right(self.stamps, stamp)
            self.stamps.insert(i, stamp)
            self.values.insert(i, value)
        if len(self.stamps) > self.limit:
            del self.stamps[0], self.values[0]

    def has(self, stamp: int) -> bool:
        if not self.stamps or stamp > self.stamps[-1]:
            return False
        i = bisect_left(self.stamps, stamp)
        return i < len(self.stamps) and self.stamps[i] == stamp

    def at_or_before(self, t: int) -> int | None:
        """Index of the latest sample with stamp <= t."""
        i = bisect_right(self.stamps, t) - 1
        return i if i >= 0 else None

    def first_after(self, t: int) -> int | None:
        """Index of the earliest sample with stamp >= t."""
        i = bisect_left(self.stamps, t)
        return i if i < len(self.stamps) else None

    def trim_before(self, t: int) -> None:
        """Drop samples older than t, keeping the latest one before it."""
        i = bisect_left(self.stamps, t) - 1
        if i > 0:
            del self.stamps[:i], self.values[:i]


@dataclass
class Resampler(Generic[ImageT]):
    """Frames on a `period_s` grid of message time from joint, image and twist streams (see the module docstring).

    `decode_image(image)` turns a stored image into a [H, W, 3] uint8 array (it may raise MessageRejected: the
    tick is then held back, counted as image_rejected)."""

    joint_names: tuple[str, ...]
    decode_image: Callable[[ImageT], npt.NDArray[np.uint8]]
    period_s: float = OBSERVATION_PERIOD_S
    config: ResampleConfig = field(default_factory=ResampleConfig)
    assembly: AssemblyConfig = field(default_factory=AssemblyConfig)
    dropped: Counter[str] = field(default_factory=Counter)
    """Ticks held back, by reason (joints_missing, image_missing, twist_missing, image_rejected, clock_jump)."""
    clock_resets: int = 0
    image_errors: list[MessageRejected] = field(default_factory=list)
    """Why the images held back as image_rejected were refused (the caller reports and clears them)."""
    on_dropped: Callable[[int, str], None] | None = None
    """Called with (tick stamp, reason) for each tick held back (e.g. to say which span of a bag lacks frames)."""

    def __post_init__(self) -> None:
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f"joint_names: at least one, none twice; got {list(self.joint_names)}")
        if not 0.0 < self.period_s <= 60.0:
            raise ValueError(f"period_s: in (0, 60] s, got {self.period_s!r}")
        if not self.config.snap_s < self.period_s / 2:
            raise ValueError(f"snap_s ({fmt(self.config.snap_s)} s) must be under half the period "
                             f"({fmt(self.period_s)} s)")
        self._period_ns = round(self.period_s * 1e9)
        self._snap_ns = round(self.config.snap_s * 1e9)
        self._wait_ns = round(self.assembly.reorder_window_s * 1e9)
        self._joint_age_ns = round(self.config.max_joint_age_s * 1e9)
        self._image_age_ns = round(self.config.max_image_age_s * 1e9)
        self._twist_age_ns = round(self.config.max_twist_age_s * 1e9)
        self._named: set[str] = set()  # model joints some joint state has named (kept across clock resets)
        self.reset()

    def reset(self) -> None:
        """Forget every sample and the grid (e.g. after a clock reset)."""
        self._joints = {name: _Series(MAX_SAMPLES) for name in self.joint_names}
        self._images: _Series = _Series(MAX_IMAGES)
        self._twists: _Series = _Series(MAX_TWISTS)
        self._next_tick: int | None = None
        self._last_tick: int | None = None
        self._newest: int | None = None
        self._newest_joint: int | None = None
        self._twisted_joint: int | None = None
        self._orphan_twists: list[npt.NDArray[np.float64]] = []
        self._joint_sources: list[tuple[int, int]] = []  # (publication time, stamp) of recent joint states
        self._stale_joints: list[int] = []
        self._last_twist: npt.NDArray[np.float64] | None = None
        self._first_joint: int | None = None

    # --- intake --------------------------------------------------------------------------------------------

    def _check_stamp(self, stamp: int, joints: bool = False) -> bool:
        """False if this stamp restarted everything (clock reset); MessageRejected if it is too old to use."""
        if self._newest is not None and self._newest - stamp > self.assembly.clock_jump_s * 1e9:
            self._clock_reset()
            return False
        if self._last_tick is not None and stamp <= self._last_tick:
            if joints:
                run = self._stale_joints
                if run and stamp <= run[-1]:
                    run.clear()
                run.append(stamp)
                if len(run) >= self.assembly.clock_reset_frames:
                    self._clock_reset()
                    return False
            raise MessageRejected("stale_stamp", f"stamp {stamp} ns is not newer than the last frame already "
                                                 f"formed ({self._last_tick} ns)")
        return True

    def _clock_reset(self) -> None:
        self.dropped["clock_jump"] += 1
        self.clock_resets += 1
        self.reset()

    def _seen(self, stamp: int) -> None:
        self._newest = stamp if self._newest is None else max(self._newest, stamp)

    def add_joints(self, stamp_ns: int, positions: Mapping[str, float], source_ns: int | None = None) -> list[Frame]:
        """Positions of some (or all) of the model's joints, by name, at `stamp_ns`; the frames now decided.
        `source_ns`: when the message was published (DDS source timestamp), which places unstamped twists."""
        if not positions.keys() <= self._joints.keys():
            raise ValueError(f"not model joints: {[n for n in positions if n not in self._joints]}")
        self._check_stamp(stamp_ns, joints=True)
        newer = self._newest_joint is None or stamp_ns > self._newest_joint  # (then no joint has this stamp yet)
        duplicate = [] if newer else [n for n in positions if self._joints[n].has(stamp_ns)]
        if duplicate:
            raise MessageRejected("duplicate_stamp", f"a JointState with stamp {stamp_ns} ns for {duplicate} was "
                                                     "already received")
        self._stale_joints.clear()
        for name, value in positions.items():
            self._joints[name].add(stamp_ns, float(value))
        if len(self._named) < len(self._joints):  # (until every model joint was named once)
            self._named.update(positions)
        if self._first_joint is None or stamp_ns < self._first_joint:
            self._first_joint = stamp_ns
        self._seen(stamp_ns)
        if self._newest_joint is None or stamp_ns > self._newest_joint:
            self._newest_joint = stamp_ns
            if self._orphan_twists:  # twists that arrived before any joint state they could belong to
                for twist in self._orphan_twists:
                    self._twists.add(stamp_ns, twist)
                self._orphan_twists.clear()
                self._twisted_joint = stamp_ns
        if source_ns is not None:
            insort(self._joint_sources, (source_ns, stamp_ns))
            del self._joint_sources[:-MAX_JOINT_SOURCES]
        if self._next_tick is None:
            self._next_tick = stamp_ns
        return self._decide()

    def missing_joints(self) -> tuple[str, ...]:
        """Model joints that no joint state has named, once joint states have come for `missing_joint_after_s`
        of message time (before that, and once every joint was named: ())."""
        if self._first_joint is None or self._newest_joint is None or len(self._named) == len(self.joint_names):
            return ()
        if self._newest_joint - self._first_joint < self.config.missing_joint_after_s * 1e9:
            return ()
        return tuple(n for n in self.joint_names if n not in self._named)

    def _sourced_stamp(self, source_ns: int) -> int | None:
        """Stamp of the joint state published last at or before `source_ns`, if one is known."""
        i = bisect_right(self._joint_sources, (source_ns, MAX_STAMP)) - 1
        return self._joint_sources[i][1] if i >= 0 else None

    def add_twist(self, twist: npt.NDArray[np.float64], stamp_ns: int | None = None,
                  source_ns: int | None = None) -> list[Frame]:
        """A base velocity (vx, vy, wz). Without a stamp (geometry_msgs/Twist) it is stamped with the joint state
        published last before it, if `source_ns` (its publication time) is given and joint states came with theirs;
        else with the latest joint state that has no twist yet, else with the next joint state to come."""
        placed = None if stamp_ns is not None or source_ns is None else self._sourced_stamp(source_ns)
        if placed is not None:
            self._twists.add(placed, twist)
            self._twisted_joint = placed
            return self._decide()
        if stamp_ns is None:
            if self._newest_joint is not None and self._twisted_joint != self._newest_joint:
                self._twists.add(self._newest_joint, twist)
                self._twisted_joint = self._newest_joint
            else:
                self._orphan_twists = [*self._orphan_twists[-(MAX_TWISTS - 1):], twist]
            return self._decide()
        if not self._check_stamp(stamp_ns):
            return []
        self._twists.add(stamp_ns, twist)
        self._seen(stamp_ns)
        return self._decide()

    def add_image(self, stamp_ns: int, image: ImageT) -> list[Frame]:
        """A camera image (kept as given; decoded only if a frame uses it); the frames now decided."""
        if not self._check_stamp(stamp_ns):
            return []
        if self._images.has(stamp_ns):
            raise MessageRejected("duplicate_stamp", f"an Image with stamp {stamp_ns} ns was already received")
        self._images.add(stamp_ns, image)
        self._seen(stamp_ns)
        return self._decide()

    def flush(self) -> list[Frame]:
        """End of stream: decide every tick up to the newest stamp with what is there."""
        if self._newest is None:
            return []
        return self._decide(force_until=self._newest)

    # --- ticks ---------------------------------------------------------------------------------------------

    def _reference(self) -> _Series:
        return self._joints[self.joint_names[0]]

    def _place(self, nominal: int) -> tuple[int, int]:
        """(the tick, its place on the grid): the tick is moved onto a joint state within snap_s of the grid (the
        grid itself stays put, so snapping never drifts it); after a gap (no joint state within max_joint_age_s
        before it) the grid starts again on the next joint state."""
        ref = self._reference()
        after = ref.first_after(nominal - self._snap_ns)
        if after is not None and ref.stamps[after] <= nominal + self._snap_ns:
            return ref.stamps[after], nominal
        before = ref.at_or_before(nominal)
        if after is not None and (before is None or nominal - ref.stamps[before] > self._joint_age_ns):
            return ref.stamps[after], ref.stamps[after]  # a gap: a new grid from the joint state after it
        return nominal, nominal

    def _ready(self, tick: int) -> bool:
        """Every source has shown what it had at `tick` (a sample at or after it arrived)."""
        hi = tick - self._snap_ns
        if any(not s.stamps or s.stamps[-1] < hi for s in self._joints.values()):
            return False
        if not self._images.stamps or self._images.stamps[-1] < hi:
            return False
        return bool(self._twists.stamps) and self._twists.stamps[-1] >= tick

    def _decide(self, force_until: int | None = None) -> list[Frame]:
        if force_until is None and self._next_tick is not None and self._cannot_decide(self._next_tick):
            return []  # (the usual case for a 50-1000 Hz joint state between two ticks: no bisecting)
        out: list[Frame] = []
        while self._next_tick is not None:
            tick, nominal = self._place(self._next_tick)
            if self._reference().first_after(tick - max(self._joint_age_ns, self._snap_ns)) is None:
                # No joint state can give this tick (or a later one) a position until a newer one arrives, and
                # that one restarts the grid (see _place). Without this, a far-future stamp on any source would
                # walk the grid through every empty tick up to it: 1e10 steps for a stamp 100 years ahead.
                break
            timed_out = self._newest is not None and self._newest - tick > self._wait_ns
            forced = force_until is not None and tick <= force_until
            if not (self._ready(tick) or timed_out or forced):
                break
            frame = self._frame(tick)
            if frame is not None:
                out.append(frame)
            self._last_tick = tick
            self._next_tick = nominal + self._period_ns
            self._trim(tick)
        return out

    def _cannot_decide(self, nominal: int) -> bool:
        """True only if `_decide` would decide nothing now: the tick placed from `nominal` is at least nominal -
        snap_s (see _place), so it is not ready while the newest image is older than that minus snap_s, and not
        timed out while the newest stamp is within reorder_window_s of it."""
        earliest = nominal - self._snap_ns
        images = self._images.stamps
        return (not images or images[-1] < earliest - self._snap_ns) and \
            (self._newest is None or self._newest - earliest <= self._wait_ns)

    def _joint_value(self, series: _Series, tick: int) -> float | None:
        near = series.first_after(tick - self._snap_ns)
        if near is not None and series.stamps[near] <= tick + self._snap_ns:
            return float(series.values[near])  # type: ignore[arg-type]
        before = series.at_or_before(tick)
        if before is None or tick - series.stamps[before] > self._joint_age_ns:
            return None
        a = float(series.values[before])  # type: ignore[arg-type]
        after = before + 1
        if self.config.joint_sampling == "hold" or after >= len(series.stamps) \
                or series.stamps[after] - tick > self._joint_age_ns:
            return a
        t0, t1 = series.stamps[before], series.stamps[after]
        b = float(series.values[after])  # type: ignore[arg-type]
        return a + (b - a) * (tick - t0) / (t1 - t0)

    def _frame(self, tick: int) -> Frame | None:
        joints = [self._joint_value(self._joints[name], tick) for name in self.joint_names]
        if any(v is None for v in joints):
            self._drop(tick, "joints_missing")
            return None
        i = self._images.at_or_before(tick + self._snap_ns)
        if i is None or tick - self._images.stamps[i] > self._image_age_ns:
            self._drop(tick, "image_missing")
            return None
        twist = self._twist(tick)
        if twist is None:
            self._drop(tick, "twist_missing")
            return None
        try:
            image = self.decode_image(self._images.values[i])  # type: ignore[arg-type]
        except Exception as exc:  # whatever the decoder raised, the tick must not stay undecided
            # (an exception out of here would leave the grid on this tick, and every later message would fail too)
            rejected = exc if isinstance(exc, MessageRejected) else MessageRejected(
                "image_decode", f"{type(exc).__name__}: {exc}")
            self.image_errors = [*self.image_errors[-9:], rejected]
            self._drop(tick, "image_rejected")
            return None
        self._last_twist = twist
        return Frame(tick, np.array(joints, dtype=np.float64), twist, image)

    def _drop(self, tick: int, reason: str) -> None:
        self.dropped[reason] += 1
        if self.on_dropped is not None:
            self.on_dropped(tick, reason)

    def _twist(self, tick: int) -> npt.NDArray[np.float64] | None:
        stamps = self._twists.stamps
        start = tick - self._period_ns if self._last_tick is None else max(tick - self._period_ns, self._last_tick)
        lo, hi = bisect_right(stamps, start), bisect_right(stamps, tick)  # (previous tick, tick]
        if hi > lo:
            window: list[npt.NDArray[np.float64]] = self._twists.values[lo:hi]  # type: ignore[assignment]
            return window[0] if hi - lo == 1 else np.mean(np.stack(window), axis=0)
        if hi > 0 and tick - stamps[hi - 1] <= self._twist_age_ns:
            return self._twists.values[hi - 1]  # type: ignore[return-value]
        return None

    def _trim(self, tick: int) -> None:
        keep = tick - max(self._joint_age_ns, self._image_age_ns, self._twist_age_ns, self._period_ns)
        for series in (*self._joints.values(), self._images, self._twists):
            series.trim_before(keep)
