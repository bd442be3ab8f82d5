"""A segmenter that joins a stream mid-action, or sees the stream break, never closes part of an action."""

import numpy as np
import pytest

from robocap_data.stream.boundaries import ActionSegmenter, BoundaryConfig
from robocap_data.stream.frames import AssemblyConfig, Frame, FrameAssembler
from robocap_msgs_py.conversions import MessageRejected

PERIOD = 300_000_000
IMAGE = np.zeros((120, 160, 3), dtype=np.uint8)


def _stream(pattern: str, start: int = 1, value: float = 0.0) -> list[Frame]:
    """'m' = moving frame, '.' = still frame."""
    frames = []
    for i, c in enumerate(pattern):
        value += 0.1 if c == "m" else 0.0
        frames.append(Frame((start + i) * PERIOD, np.full(9, value), np.zeros(3), IMAGE))
    return frames


def _spans(segments: list) -> list[tuple[int, int, str]]:  # type: ignore[type-arg]
    return [(s.start_stamp_ns // PERIOD, s.end_stamp_ns // PERIOD, s.closed_by) for s in segments]


def _push(segmenter: ActionSegmenter, frames: list[Frame]) -> list[tuple[int, int, str]]:
    out = []
    for frame in frames:
        out += segmenter.push(frame)
    return _spans(out)


def test_joined_mid_action_the_partial_action_is_lost_not_closed_by_hold() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    got = _push(seg, _stream("mmmm" + "." * 6 + "mmmm" + "." * 6))
    assert got == [(11, 14, "hold")]
    assert seg.lost == {"partial_start": 1}


def test_joined_mid_action_the_partial_action_is_lost_not_closed_by_its_boundary() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    seg.boundary(PERIOD // 2)  # replayed (transient local) hint of an older action: ignored
    frames = _stream("mmmmm" + ".." + "mmmm" + "...")
    out = _push(seg, frames[:5])
    out += _spans(seg.boundary(5 * PERIOD))  # the action in flight ends
    out += _push(seg, frames[5:])
    out += _spans(seg.boundary(11 * PERIOD))
    assert out == [(8, 11, "boundary")]
    assert seg.lost == {"partial_start": 1}
    assert seg.ignored_boundaries == 1


def test_joined_while_still_for_a_hold_time_nothing_is_lost() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    assert _push(seg, _stream("." * 6 + "mmmm" + "." * 6)) == [(7, 10, "hold")]
    assert not seg.lost


def test_joined_during_a_pause_inside_an_action_the_rest_is_not_captioned() -> None:
    """Still for less than a hold time when joined: that may be a pause mid-action, so what follows is partial."""
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    got = _push(seg, _stream("..." + "mmm" + "." * 6 + "mmmm" + "." * 6))
    assert got == [(13, 16, "hold")]
    assert seg.lost == {"partial_start": 1}


def test_joined_while_still_a_boundary_hint_syncs_at_once() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    out = _push(seg, _stream(".."))
    out += _spans(seg.boundary(2 * PERIOD))  # an action ended while we watched the robot stand still
    frames = _stream("mmmm..", start=3)
    out += _push(seg, frames) + _spans(seg.boundary(7 * PERIOD))
    assert out == [(3, 7, "boundary")]
    assert not seg.lost


def test_a_pause_of_the_publisher_between_actions_loses_nothing() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5, max_frame_gap_s=1.0))
    out = _push(seg, _stream("." * 6 + "mmm" + "." * 6))
    # 20 periods without frames, the robot where it was; the next action starts right after.
    out += _push(seg, _stream("." + "mmm" + "." * 6, start=36, value=0.3))
    assert out == [(7, 9, "hold"), (37, 39, "hold")]
    assert not seg.lost


def test_a_gap_in_the_stream_drops_the_open_action_instead_of_gluing_two() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5, max_frame_gap_s=1.0))
    out = _push(seg, _stream("..mmm"))
    # The publisher restarted: 10 periods later, a different pose, still, then a new action.
    out += _push(seg, _stream("." * 6 + "mmm" + "." * 6, start=16, value=5.0))
    out += _spans(seg.flush())
    assert out == [(22, 24, "hold")]
    assert seg.lost == {"stream_gap": 1}


def test_abandon_forgets_pending_boundaries_and_resyncs() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    _push(seg, _stream("..mmm"))
    seg.boundary(100 * PERIOD)  # pending, from the old clock
    assert seg.abandon("clock_reset") and seg.lost == {"clock_reset": 1}
    assert not seg.in_action and not seg.synced
    got = _push(seg, _stream("." * 6 + "mmm..", start=1)) + _spans(seg.boundary(9 * PERIOD))
    assert got == [(7, 9, "boundary")]


def test_a_small_clock_step_back_is_a_reset_after_a_few_frames() -> None:
    asm = FrameAssembler(AssemblyConfig(clock_reset_frames=3))
    for i in range(10, 14):
        asm.add_joints(i * PERIOD, np.zeros(9))
        asm.add_twist(np.zeros(3))
        asm.add_image(i * PERIOD, IMAGE)
    # Restarted publisher, clock 2 s back (less than clock_jump_s): two stale frames, then a reset.
    for i in (6, 7):
        with pytest.raises(MessageRejected, match="stale_stamp"):
            asm.add_joints(i * PERIOD, np.zeros(9))
    asm.add_joints(8 * PERIOD, np.zeros(9))
    asm.add_twist(np.zeros(3))
    assert asm.clock_resets == 1
    assert [f.stamp_ns for f in asm.add_image(8 * PERIOD, IMAGE)] == [8 * PERIOD]


def test_isolated_stale_stamps_are_only_rejected() -> None:
    asm = FrameAssembler()
    for i in range(10, 20):
        asm.add_joints(i * PERIOD, np.zeros(9))
        asm.add_twist(np.zeros(3))
        asm.add_image(i * PERIOD, IMAGE)
        with pytest.raises(MessageRejected):
            asm.add_joints((i - 5) * PERIOD, np.zeros(9))
    assert asm.clock_resets == 0


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="max_frame_gap_s"):
        BoundaryConfig(max_frame_gap_s=0)
    with pytest.raises(ValueError, match="clock_reset_frames"):
        AssemblyConfig(clock_reset_frames=1)


def test_a_late_hint_does_not_let_the_next_action_be_captioned_from_its_middle() -> None:
    """Joined mid-action A; B starts at once; A's hint comes only after B's first frames: B is partial too."""
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    frames = _stream("mmm" + "mmmmmmmm" + "." * 8)  # A: frames 1-3, B: 4-11
    out = _push(seg, frames[:6])
    out += _spans(seg.boundary(3 * PERIOD))  # late: frame 6 is already in
    out += _push(seg, frames[6:]) + _spans(seg.boundary(11 * PERIOD))
    out += _push(seg, _stream("mmmm" + "." * 6, start=20, value=2.0)) + _spans(seg.flush())
    assert out == [(20, 23, "flush")]  # the next action is whole (hints in use: closed by flush, not a 1.5 s hold)
    assert seg.lost == {"partial_start": 2}


def test_with_hints_seen_syncing_needs_the_fallback_hold() -> None:
    """Hints allow pauses longer than hold_time_s inside an action, so a joiner waits for the longer hold."""
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    seg.boundary(0)  # an old hint, replayed to this late joiner: hints are in use
    # Joined in a 2.1 s pause inside an action (longer than the 1.5 s hold, shorter than the 6 s fallback).
    got = _push(seg, _stream("." * 8 + "mmmm" + "." * 3))
    assert got == [] and not seg.synced
    got += _spans(seg.boundary(12 * PERIOD))
    assert got == [] and seg.synced and seg.lost == {"partial_start": 1}


def test_an_action_going_on_across_a_break_is_counted_lost_once() -> None:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5, max_frame_gap_s=1.0))
    _push(seg, _stream("." * 6 + "mmm"))
    # The stream breaks off mid-action and comes back with the robot still moving, then still.
    _push(seg, _stream("mmm" + "." * 6, start=20, value=5.0))
    assert seg.lost == {"stream_gap": 1}
    assert seg.synced


def _synced_with_an_open_action() -> tuple[ActionSegmenter, list[Frame]]:
    seg = ActionSegmenter(BoundaryConfig(hold_time_s=1.5))
    frames = _stream("." * 6 + "mmmmmm")
    assert _push(seg, frames) == [] and seg.in_action
    return seg, frames


def test_a_hint_with_an_index_already_used_does_not_cut_the_running_action() -> None:
    seg, _ = _synced_with_an_open_action()
    assert _spans(seg.boundary(9 * PERIOD, "0")) == [(7, 9, "boundary")]
    more = _stream("mmmm", start=13, value=0.6)
    assert _push(seg, more) == [] and seg.in_action
    assert seg.boundary(14 * PERIOD, "0") == []  # the index of the action already closed: ignored
    assert seg.in_action and seg.ignored == {"repeated_id": 1}
    assert _spans(seg.boundary(16 * PERIOD, "1")) == [(10, 16, "boundary")]  # frames 10-12 moved: this action


@pytest.mark.parametrize(("stamp", "reason"), [
    (100 * PERIOD, "future_stamp"),  # 88 frames ahead of the newest: not a hint of this stream
    (3 * PERIOD, "no_open_action"),  # before the open action started
])
def test_hints_outside_the_stream_or_the_open_action_are_ignored_with_the_reason(stamp: int, reason: str) -> None:
    seg, _ = _synced_with_an_open_action()
    assert seg.boundary(stamp, "5") == []
    assert seg.in_action and seg.ignored == {reason: 1}


def test_a_flood_of_pending_hints_is_bounded() -> None:
    seg, _ = _synced_with_an_open_action()
    for i in range(100):
        seg.boundary(13 * PERIOD + i, str(i))  # all just ahead of the newest frame: pending
    assert seg.ignored["too_many_pending"] == 100 - 16
