"""The resampler: frames every period of message time from streams at their own rates."""

import itertools
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robocap_data.stream.frames import Frame, FrameAssembler
from robocap_data.stream.resample import ResampleConfig, Resampler, parse_joint_map
from robocap_msgs_py.config import ConfigError
from robocap_msgs_py.conversions import MessageRejected
from robocap_msgs_py.frame_layout import JOINT_NAMES

EXAMPLES = int(os.environ.get("ROBOCAP_FUZZ_EXAMPLES", "100"))
T0 = 1_700_000_000_000_000_000
P = 300_000_000


def _identity(image: np.ndarray) -> np.ndarray:
    return image


def _resampler(**config: object) -> Resampler[np.ndarray]:
    return Resampler(JOINT_NAMES, _identity, 0.3, ResampleConfig(**config))  # type: ignore[arg-type]


def _same(a: list[Frame], b: list[Frame]) -> None:
    assert [f.stamp_ns for f in a] == [f.stamp_ns for f in b]
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.joints, y.joints) and np.array_equal(x.twist, y.twist)
        assert np.array_equal(x.image, y.image)


@settings(max_examples=EXAMPLES, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), ticks=st.integers(1, 40),
       orders=st.lists(st.permutations(["joints", "twist", "image"]), min_size=40, max_size=40))
def test_lockstep_streams_give_the_pairing_assemblers_frames(seed: int, ticks: int, orders: list[list[str]]) -> None:
    """The simulator's topics (one stamp per tick for joint state, twist and image; stamps off the exact grid by
    the simulator's 1 ns rounding) give exactly the frames the stamp-pairing FrameAssembler gives, in any arrival
    order within a tick."""
    rng = np.random.default_rng(seed)
    resampler, assembler = _resampler(), FrameAssembler()
    got: list[Frame] = []
    want: list[Frame] = []
    for k in range(ticks):
        stamp = T0 + k * P + int(rng.integers(-1, 2))
        joints = rng.normal(size=9)
        twist = rng.normal(size=3)
        image = rng.integers(0, 255, size=(2, 2, 3), dtype=np.uint8)
        for what in orders[k]:
            if what == "joints":
                got += resampler.add_joints(stamp, dict(zip(JOINT_NAMES, joints, strict=True)))
                want += assembler.add_joints(stamp, joints)
            elif what == "twist":
                got += resampler.add_twist(twist)
                want += assembler.add_twist(twist)
            else:
                got += resampler.add_image(stamp, image)
                want += assembler.add_image(stamp, image)
    got += resampler.flush()
    want += assembler.flush()
    _same(got, want)
    assert len(got) == ticks and not resampler.dropped


def _robot_stream(rng: np.random.Generator, seconds: float, joint_hz: float = 50.0, camera_hz: float = 15.0,
                  split: bool = False, jitter_s: float = 0.004) -> list[tuple[int, str, object]]:
    """A robot's topics: joints (linear in time, plus extra joints) at joint_hz, stamped images (value = index)
    at camera_hz with jitter, odometry at joint_hz; in arrival order (stamp + transport delay)."""
    events: list[tuple[int, str, object]] = []
    for i in range(int(seconds * joint_hz)):
        stamp = T0 + round(i / joint_hz * 1e9)
        t = (stamp - T0) / 1e9
        positions = {n: 0.1 * j + 0.5 * t for j, n in enumerate(JOINT_NAMES)}
        positions |= {"wheel_left": 3.0 * t, "head_camera_joint": 0.0}
        names = list(positions)
        rng.shuffle(names)
        if split:
            events.append((stamp, "joints", {n: positions[n] for n in names[:5]}))
            events.append((stamp + 1000, "joints", {n: positions[n] for n in names[5:]}))
        else:
            events.append((stamp, "joints", {n: positions[n] for n in names}))
        events.append((stamp, "odom", np.array([0.2 * t, 0.0, 0.1])))
    for i in range(int(seconds * camera_hz)):
        stamp = T0 + round((i / camera_hz + rng.uniform(-jitter_s, jitter_s)) * 1e9) + 7_000_000
        events.append((stamp, "image", np.full((2, 2, 3), i % 256, dtype=np.uint8)))
    # arrival: stamp plus a delay of up to 30 ms (cameras lag), so streams interleave out of stamp order
    arrival = [(s + int(rng.uniform(0, 30e6)), s, w, v) for s, w, v in events]
    arrival.sort(key=lambda e: e[0])
    return [(s, w, v) for _, s, w, v in arrival]


def _feed(resampler: Resampler[np.ndarray], events: list[tuple[int, str, object]],
          late: list[str] | None = None) -> list[Frame]:
    """Frames from the events; messages that arrive after their tick was formed are refused (stale_stamp) and
    listed in `late`."""
    out: list[Frame] = []
    for stamp, what, value in events:
        try:
            if what == "joints":
                picked = {n: v for n, v in value.items() if n in JOINT_NAMES}  # type: ignore[attr-defined]
                if picked:
                    out += resampler.add_joints(stamp, picked)
            elif what == "odom":
                out += resampler.add_twist(value, stamp)  # type: ignore[arg-type]
            else:
                out += resampler.add_image(stamp, value)  # type: ignore[arg-type]
        except MessageRejected as exc:
            assert exc.reason == "stale_stamp", exc
            if late is not None:
                late.append(what)
    return out


@settings(max_examples=max(EXAMPLES // 4, 10), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), split=st.booleans())
def test_robot_streams_give_a_frame_every_period_with_each_source_as_of_the_tick(seed: int, split: bool) -> None:
    rng = np.random.default_rng(seed)
    events = _robot_stream(rng, 6.0, split=split)
    late: list[str] = []
    frames = _feed(_resampler(), events, late)
    assert len(frames) >= 18
    assert len(late) <= 0.05 * len(events), late
    stamps = [f.stamp_ns for f in frames]
    # one frame every period (a tick within snap_s of a joint state takes its stamp)
    assert all(abs(b - a - P) <= 2_000_000 for a, b in itertools.pairwise(stamps))
    images = sorted((s, v) for s, w, v in events if w == "image")
    for frame in frames:
        t = (frame.stamp_ns - T0) / 1e9
        # joints linear in time: interpolation at the tick is exact; a joint state within snap_s (2 ms) of the
        # tick is taken as it is (0.5 rad/s * 2 ms)
        np.testing.assert_allclose(frame.joints, [0.1 * j + 0.5 * t for j in range(9)], atol=1e-3 if split else 1e-9)
        latest = max((s, v) for s, v in images if s <= frame.stamp_ns + 2_000_000)
        assert np.array_equal(frame.image, latest[1])  # type: ignore[arg-type]  # the latest image not newer than the tick
        # odometry vx = 0.2 t averaged over (T - period, T] (from the stream's start for the first ticks): 50 Hz
        # samples, so about 0.2 (t - 0.15) once a whole period has passed
        assert frame.twist[0] == pytest.approx(0.2 * (max(t - 0.3, 0.0) + t) / 2, abs=0.01)
        assert frame.twist[2] == pytest.approx(0.1)


def test_a_silent_camera_holds_frames_back_and_counts_them() -> None:
    rng = np.random.default_rng(0)
    events = [e for e in _robot_stream(rng, 6.0) if not (e[1] == "image" and e[0] > T0 + 2_000_000_000)]
    resampler = _resampler()
    frames = _feed(resampler, events) + resampler.flush()
    assert frames and max(f.stamp_ns for f in frames) <= T0 + 2_000_000_000 + 500_000_000
    assert resampler.dropped["image_missing"] >= 8


def test_a_joint_the_robot_never_publishes_gives_no_frame() -> None:
    resampler = _resampler()
    out: list[Frame] = []
    for k in range(20):
        stamp = T0 + k * P
        out += resampler.add_joints(stamp, dict(zip(JOINT_NAMES[:-1], np.zeros(8), strict=True)))
        out += resampler.add_twist(np.zeros(3))
        out += resampler.add_image(stamp, np.zeros((2, 2, 3), dtype=np.uint8))
    assert out == [] and resampler.dropped["joints_missing"] >= 15


def test_a_model_joint_the_robot_never_names_is_reported_after_the_coverage_window() -> None:
    resampler = _resampler(missing_joint_after_s=1.0)
    for k in range(10):  # 50 Hz: 0.18 s, then 1.2 s of joint states
        resampler.add_joints(T0 + k * 20_000_000, dict(zip(JOINT_NAMES[:-1], np.zeros(8), strict=True)))
    assert resampler.missing_joints() == ()  # too early to tell: a slower partial publisher may still come
    for k in range(10, 61):
        resampler.add_joints(T0 + k * 20_000_000, dict(zip(JOINT_NAMES[:-1], np.zeros(8), strict=True)))
    assert resampler.missing_joints() == (JOINT_NAMES[-1],)
    resampler.add_joints(T0 + 61 * 20_000_000, {JOINT_NAMES[-1]: 0.0})  # a late, partial JointState names it
    assert resampler.missing_joints() == ()


def test_hold_mode_takes_the_latest_joint_state_before_the_tick() -> None:
    rng = np.random.default_rng(1)
    frames = _feed(_resampler(joint_sampling="hold"), _robot_stream(rng, 3.0))
    for frame in frames:
        t = (frame.stamp_ns - T0) / 1e9
        held = np.floor(t * 50 + 1e-9) / 50  # the last 50 Hz sample at or before t
        np.testing.assert_allclose(frame.joints, [0.1 * j + 0.5 * held for j in range(9)], atol=1e-9)


def test_stale_duplicate_and_reset_stamps() -> None:
    resampler = _resampler()
    joints = dict(zip(JOINT_NAMES, np.zeros(9), strict=True))
    image = np.zeros((2, 2, 3), dtype=np.uint8)
    for k in range(4):
        resampler.add_joints(T0 + k * P, joints)
        resampler.add_twist(np.zeros(3))
        resampler.add_image(T0 + k * P, image)
    resampler.add_joints(T0 + 4 * P, joints)  # no image yet: the tick is open
    with pytest.raises(MessageRejected, match="duplicate_stamp"):
        resampler.add_joints(T0 + 4 * P, joints)
    with pytest.raises(MessageRejected, match="stale_stamp"):
        resampler.add_image(T0, image)
    # a publisher restarted with its clock 100 s back: everything starts afresh
    assert resampler.add_joints(T0 - 100 * 10**9, joints) == []
    assert resampler.clock_resets == 1 and resampler.dropped["clock_jump"] == 1
    resampler.add_twist(np.zeros(3))
    assert [f.stamp_ns for f in resampler.add_image(T0 - 100 * 10**9, image)] == [T0 - 100 * 10**9]


def test_a_far_future_stamp_on_any_source_costs_no_walk_through_empty_ticks() -> None:
    """One message stamped 100 years ahead (a hostile or broken publisher) is decided at once: the grid does not
    step through the ~1e10 empty ticks up to it (this hung the segmenter in tests/test_fuzz_nodes.py)."""
    joints = dict(zip(JOINT_NAMES, np.zeros(9), strict=True))
    image = np.zeros((2, 2, 3), dtype=np.uint8)
    future = T0 + 100 * 365 * 86_400 * 10**9
    for source in ("image", "twist", "joints"):
        resampler = _resampler()
        frames: list[Frame] = []
        for k in range(4):
            frames += resampler.add_joints(T0 + k * P, joints)
            frames += resampler.add_twist(np.zeros(3))
            frames += resampler.add_image(T0 + k * P, image)
        if source == "image":
            frames += resampler.add_image(future, image)
        elif source == "twist":
            frames += resampler.add_twist(np.zeros(3), stamp_ns=future)
        else:
            frames += resampler.add_joints(future, joints)
        frames += resampler.flush()
        assert [f.stamp_ns for f in frames][:4] == [T0 + k * P for k in range(4)], source
        assert sum(resampler.dropped.values()) < 10, (source, resampler.dropped)


def test_an_image_the_decoder_fails_on_holds_back_one_frame_not_the_stream() -> None:
    """Whatever the decoder raises (MessageRejected, or an error of the library under it), that tick is dropped as
    image_rejected with the reason kept, and the next frames form as usual."""
    def decode(image: np.ndarray) -> np.ndarray:
        if image[0, 0, 0] == 1:
            raise RuntimeError("the codec library failed")
        if image[0, 0, 0] == 2:
            raise MessageRejected("image_decode", "not an image")
        return image

    resampler: Resampler[np.ndarray] = Resampler(JOINT_NAMES, decode, 0.3)
    joints = dict(zip(JOINT_NAMES, np.zeros(9), strict=True))
    frames: list[Frame] = []
    for k in range(6):
        image = np.full((2, 2, 3), 1 if k == 2 else 2 if k == 3 else 0, dtype=np.uint8)
        frames += resampler.add_joints(T0 + k * P, joints)
        frames += resampler.add_twist(np.zeros(3))
        frames += resampler.add_image(T0 + k * P, image)
    frames += resampler.flush()
    assert [f.stamp_ns for f in frames] == [T0 + k * P for k in (0, 1, 4, 5)]
    assert resampler.dropped["image_rejected"] == 2
    assert [e.reason for e in resampler.image_errors] == ["image_decode", "image_decode"]
    assert "RuntimeError: the codec library failed" in str(resampler.image_errors[0])


def test_memory_stays_bounded_under_a_flood_of_joint_states() -> None:
    resampler = _resampler()
    for i in range(20_000):  # 20 kHz of joint states, no camera
        resampler.add_joints(T0 + i * 50_000, {JOINT_NAMES[0]: 0.0})
    assert all(len(s.stamps) <= 4096 for s in resampler._joints.values())


def test_bad_configs_are_refused() -> None:
    with pytest.raises(ConfigError, match="joint_map"):
        ResampleConfig(joint_map=("no_arrow",))
    with pytest.raises(ConfigError, match="joint_sampling"):
        ResampleConfig(joint_sampling="cubic")
    with pytest.raises(ValueError, match="snap_s"):
        Resampler(JOINT_NAMES, _identity, 0.3, ResampleConfig(snap_s=0.2))
    config = ResampleConfig(joint_map=("my_lift:=arm_lift_joint",))
    assert parse_joint_map(config.joint_map) == {"my_lift": "arm_lift_joint"}
    with pytest.raises(ValueError, match=r"joint_map\[0\]: 'elbow' is not a model joint"):
        parse_joint_map(["my_arm:=elbow"], model_joints=JOINT_NAMES)


def test_an_unstamped_twist_goes_with_the_joint_state_published_before_it_whatever_the_arrival_order() -> None:
    """A busy node's executor can hand over twist n after joint state n+1; the publication times (DDS source
    timestamps) still place it on frame n. Without them it would go with the latest joint state (n+1)."""
    joints = dict(zip(JOINT_NAMES, np.zeros(9), strict=True))
    image = np.zeros((2, 2, 3), dtype=np.uint8)

    def run(sourced: bool) -> list[Frame]:
        resampler, out = _resampler(), []
        for k in range(6):  # arrival per tick: joints k, image k, then twist k-1 (one tick late), published in order
            published = 1_000 + 10 * k
            out += resampler.add_joints(T0 + k * P, joints, source_ns=published if sourced else None)
            out += resampler.add_image(T0 + k * P, image)
            if k:
                out += resampler.add_twist(np.full(3, float(k - 1)), source_ns=published - 9 if sourced else None)
        return out

    sourced = run(True)
    assert [f.twist[0] for f in sourced] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert [f.stamp_ns for f in sourced] == [T0 + k * P for k in range(5)]
    shifted = {(f.stamp_ns - T0) // P: f.twist[0] for f in run(False)}
    assert shifted[1] == 0.0 and shifted[2] == 1.0  # without publication times: a frame late
