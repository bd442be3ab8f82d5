"""Frame assembly by stamp and action boundaries from stillness or executive hints."""

import numpy as np
import pytest

from robocap_data.stream.boundaries import ActionSegmenter, BoundaryConfig, moving_span
from robocap_data.stream.frames import AssemblyConfig, Frame, FrameAssembler
from robocap_msgs_py.conversions import MessageRejected

PERIOD = 300_000_000
IMAGE = np.zeros((120, 160, 3), dtype=np.uint8)


def _joints(value: float) -> np.ndarray:
    return np.full(9, value)


def test_frames_pair_by_stamp_whatever_the_arrival_order() -> None:
    asm = FrameAssembler()
    assert asm.add_image(2 * PERIOD, IMAGE) == []
    assert asm.add_joints(1 * PERIOD, _joints(1)) == []
    asm.add_twist(np.array([1.0, 0, 0]))
    assert asm.add_joints(2 * PERIOD, _joints(2)) == []  # frame 1 still waits for its image
    asm.add_twist(np.array([2.0, 0, 0]))
    out = asm.add_image(1 * PERIOD, IMAGE)
    assert [f.stamp_ns for f in out] == [PERIOD, 2 * PERIOD]
    assert [f.twist[0] for f in out] == [1.0, 2.0]
    assert [f.joints[0] for f in out] == [1.0, 2.0]


def test_twist_arriving_before_its_joint_state_is_kept() -> None:
    asm = FrameAssembler()
    asm.add_twist(np.array([0.5, 0, 0]))
    asm.add_joints(PERIOD, _joints(0))
    out = asm.add_image(PERIOD, IMAGE)
    assert len(out) == 1 and out[0].twist[0] == 0.5


def test_stale_and_duplicate_stamps_are_rejected() -> None:
    asm = FrameAssembler()
    asm.add_joints(PERIOD, _joints(0))
    asm.add_twist(np.zeros(3))
    assert len(asm.add_image(PERIOD, IMAGE)) == 1
    with pytest.raises(MessageRejected, match="stale_stamp"):
        asm.add_joints(PERIOD, _joints(0))
    asm.add_joints(2 * PERIOD, _joints(0))
    with pytest.raises(MessageRejected, match="duplicate_stamp"):
        asm.add_joints(2 * PERIOD, _joints(0))


def test_silent_camera_drops_frames_after_the_window_and_counts_them() -> None:
    asm = FrameAssembler(AssemblyConfig(reorder_window_s=0.5))
    for i in range(1, 6):
        asm.add_joints(i * PERIOD, _joints(i))
    assert asm.dropped["image_missing"] == 3
    asm.add_twist(np.zeros(3))
    out = asm.add_image(5 * PERIOD, IMAGE)
    assert out == [] or out[0].stamp_ns == 5 * PERIOD


def test_clock_jump_restarts_the_assembler() -> None:
    asm = FrameAssembler()
    asm.add_joints(100 * 10**9, _joints(0))
    asm.add_twist(np.zeros(3))
    asm.add_image(100 * 10**9, IMAGE)
    asm.add_joints(PERIOD, _joints(0))  # publisher restarted: accepted, not stale
    assert asm.dropped["clock_jump"] >= 1


def _stream(pattern: str, start: int = 1) -> list[Frame]:
    """'m' = moving frame, '.' = still frame."""
    frames, value = [], 0.0
    for i, c in enumerate(pattern):
        value += 0.1 if c == "m" else 0.0
        frames.append(Frame((start + i) * PERIOD, _joints(value), np.zeros(3), IMAGE))
    return frames


def _segment(frames: list[Frame], segmenter: ActionSegmenter) -> list[tuple[int, int, str]]:
    out = []
    for frame in frames:
        out += segmenter.push(frame)
    out += segmenter.flush()
    return [(s.start_stamp_ns // PERIOD, s.end_stamp_ns // PERIOD, s.closed_by) for s in out]


def test_stillness_closes_actions_and_short_pauses_do_not_split_them() -> None:
    config = BoundaryConfig(hold_time_s=1.5)  # 5 frames
    # Six still frames first: a segmenter is in sync once the robot was still for a hold time.
    pattern = "......" + "mmmm...mmm" + "." * 8 + "mmmmm" + "." * 8
    got = _segment(_stream(pattern), ActionSegmenter(config))
    assert got == [(7, 16, "hold"), (25, 29, "hold")]


def test_boundary_hints_close_immediately_even_before_the_frame_arrives() -> None:
    segmenter = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    frames = _stream("......mmmmmm" + "mmmmm" + "...")
    out = []
    for frame in frames[:10]:
        out += segmenter.push(frame)
    assert segmenter.boundary(12 * PERIOD) == []  # frame 12 not there yet
    for frame in frames[10:]:
        out += segmenter.push(frame)
    out += segmenter.flush()
    spans = [(s.start_stamp_ns // PERIOD, s.end_stamp_ns // PERIOD, s.closed_by) for s in out]
    assert spans == [(7, 12, "boundary"), (13, 17, "flush")]


def test_with_hints_a_long_pause_does_not_split_an_action() -> None:
    segmenter = ActionSegmenter(BoundaryConfig(hold_time_s=0.9))
    segmenter.hints_seen = True
    # (Still for the hold first, here the fallback hold of 3.6 s, else the stream may have been joined
    # mid-action; see test_resync.)
    got = _segment(_stream("." * 13 + "mmm" + "." * 6 + "mmm..."), segmenter)
    assert got == [(14, 25, "flush")]


def test_a_new_config_applies_from_the_next_frame_and_keeps_the_open_action() -> None:
    segmenter = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))  # 5 still frames close an action
    frames = _stream("......" + "mmmm" + "..." + "." * 6)
    out = []
    for frame in frames[:13]:  # synced, moved for 4 frames, 3 still frames: still open
        out += segmenter.push(frame)
    assert out == [] and segmenter.in_action and segmenter.synced
    segmenter.reconfigure(BoundaryConfig(hold_time_s=0.9))  # 3 still frames now suffice
    out += segmenter.push(frames[13])
    assert [(s.start_stamp_ns // PERIOD, s.end_stamp_ns // PERIOD, s.closed_by) for s in out] == [(7, 10, "hold")]
    assert len(out[0].frames) == 4 and segmenter.config.hold_time_s == 0.9
    # A tolerance that takes the motion for stillness: no new action opens.
    segmenter.reconfigure(BoundaryConfig(hold_time_s=0.9, joint_tolerance=1.0))
    assert _segment(_stream("mmmm....", start=20), segmenter) == []


def test_moving_span() -> None:
    assert moving_span(_stream("..mm.m.."), BoundaryConfig()) == (2, 5)
    assert moving_span(_stream("...."), BoundaryConfig()) is None


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="hold_time_s"):
        BoundaryConfig(hold_time_s=0)
    with pytest.raises(ValueError, match="clock_jump_s"):
        AssemblyConfig(reorder_window_s=5, clock_jump_s=1)


def test_a_flood_of_images_without_joint_states_stays_bounded() -> None:
    from robocap_data.stream.frames import MAX_PENDING_FRAMES

    assembler = FrameAssembler(AssemblyConfig())
    image = np.zeros((120, 160, 3), dtype=np.uint8)
    for i in range(20_000):  # 1 us apart, all inside the 1 s reorder window
        assert assembler.add_image(10**12 + 1000 * i, image) == []
    assert len(assembler._pending) == MAX_PENDING_FRAMES
    assert assembler.dropped["joints_missing"] == 20_000 - MAX_PENDING_FRAMES


def test_an_action_is_closed_at_the_frame_bound() -> None:
    from robocap_msgs_py.wire import MAX_ACTION_FRAMES

    segmenter = ActionSegmenter(BoundaryConfig(hold_time_s=0.5))
    image = np.zeros((120, 160, 3), dtype=np.uint8)
    closed = []
    still = 700  # 0.7 s of stillness (1 ms apart) to synchronise, then always moving: far below max_action_s
    for i in range(still + 2 * MAX_ACTION_FRAMES + 10):
        frame = Frame(10**12 + 10**6 * i, np.full(9, 0.01 * max(i - still, 0)), np.zeros(3), image)
        closed += segmenter.push(frame)
    assert closed and all(len(s.frames) <= MAX_ACTION_FRAMES for s in closed)
    assert closed[0].closed_by == "max_length"
