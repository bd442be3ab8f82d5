"""The end-pose model: fitted on training segments, it ends an action after a short rest in an end pose, and lets a
segmenter that joins a stream with the robot at rest sync at once; pauses inside an action and joins mid-action
are handled as before."""

import numpy as np
import pytest

from robocap_data.stream.boundaries import ActionSegmenter, BoundaryConfig
from robocap_data.stream.end_pose import EndPoseModel, fit_end_pose_model, moving_flags
from robocap_data.stream.frames import Frame

PERIOD = 300_000_000
NO_IMAGE = np.zeros((0, 0, 3), dtype=np.uint8)
REST = np.array([0.05, 0.1, -0.35, 0.0, -1.85, 0.0, 0.0, -0.35, 0.75])
"""The travel pose every action ends in."""
WORK = np.array([0.34, 0.69, -1.46, 0.0, -1.6, 0.0, 0.0, -0.7, 0.3])
"""A pose held inside an action (looking at a place)."""


def _segment(pattern: str) -> tuple[np.ndarray, np.ndarray]:
    """One training action: 'm' moving frames between poses, 'w' still at work, 'r' resting at the end."""
    rng = np.random.default_rng(len(pattern))
    joints, pose = [], REST.copy()
    for c in pattern:
        if c == "m":
            pose = pose + rng.uniform(0.01, 0.05, size=9)
        elif c == "w":
            pose = WORK.copy()
        elif c == "r":
            pose = REST.copy()
        joints.append(np.array(pose))
    return np.stack(joints), np.zeros((len(pattern), 3))


def _model() -> EndPoseModel:
    segments = [_segment("mmmm" + "w" * 4 + "mmmm" + "rrr"), _segment("mmm" + "w" * 6 + "mmmmm" + "rr"),
                _segment("mmmmmm" + "r")]
    return fit_end_pose_model(segments, 2e-3, 5e-3)


def _frames(poses: list[np.ndarray], start: int = 1) -> list[Frame]:
    return [Frame((start + i) * PERIOD, p, np.zeros(3), NO_IMAGE) for i, p in enumerate(poses)]


def _moving(a: np.ndarray, b: np.ndarray, n: int) -> list[np.ndarray]:
    return [a + (b - a) * (k + 1) / n for k in range(n)]


def _push(seg: ActionSegmenter, frames: list[Frame]) -> list[tuple[int, int, str]]:
    out = []
    for f in frames:
        out += [(s.start_stamp_ns // PERIOD, s.end_stamp_ns // PERIOD, s.closed_by) for s in seg.push(f)]
    return out


def test_the_model_tells_end_poses_from_poses_held_inside_an_action() -> None:
    model = _model()
    assert model.is_end_pose(REST) and model.is_at_rest(REST, REST, np.zeros(3))
    assert not model.is_end_pose(WORK) and not model.is_at_rest(WORK, WORK, np.zeros(3))
    # creeping through the end pose (between two moves of an action) is not resting
    assert not model.is_at_rest(REST, REST + 1e-4, np.zeros(3))
    assert not model.is_at_rest(REST, REST, np.array([0.0, 0.0, 1e-3]))
    assert not model.is_end_pose(REST[:5]) and not model.is_end_pose(np.full(9, np.nan))
    assert model.trained_on["segments"] == 3


def test_fitting_is_deterministic_and_round_trips_through_json() -> None:
    a, b = _model(), _model()
    assert a.to_dict() == b.to_dict()
    back = EndPoseModel.from_dict(a.to_dict())
    assert back.to_dict() == a.to_dict()


@pytest.mark.parametrize(("change", "message"), [
    ({"format": "x"}, "format"), ({"end_var": [0.0] * 9}, "end_var"), ({"end_mean": [1.0] * 3}, "shape"),
    ({"rest_twist": -1.0}, "rest_twist"), ({"end_bound": "big"}, "end_bound"), ({"pause_mean": [True] * 9}, "pause"),
    ({"trained_on": {"segments": 1.5}}, "trained_on"), ({"format_version": 2}, "format_version"),
])
def test_a_malformed_model_is_refused_naming_the_field(change: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=message):
        EndPoseModel.from_dict({**_model().to_dict(), **change})


def test_fitting_needs_segments_with_pauses() -> None:
    with pytest.raises(ValueError, match="none given"):
        fit_end_pose_model([], 2e-3, 5e-3)
    with pytest.raises(ValueError, match="no still frame inside"):
        fit_end_pose_model([_segment("mmmm" + "r")], 2e-3, 5e-3)


def test_moving_flags_follow_the_stillness_rule() -> None:
    joints = np.array([[0.0], [0.0], [0.01], [0.011]])
    twist = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0, 0], [0, 0, 0]], dtype=float)
    assert moving_flags(joints, twist, 2e-3, 5e-3).tolist() == [False, True, True, False]


def test_with_the_model_an_action_ends_after_two_still_frames_in_the_end_pose() -> None:
    seg = ActionSegmenter(BoundaryConfig(), _model())
    frames = _frames([REST] * 12 + _moving(REST, WORK, 5) + [WORK] * 6 + _moving(WORK, REST, 5) + [REST] * 4)
    got = _push(seg, frames)
    # moving from frame 13 to 17, paused at work 1.8 s (not split), back from 24 to 28: closed at frame 30
    assert got == [(13, 28, "end_pose")]
    assert not seg.lost


def test_without_the_model_or_with_end_pose_frames_0_stillness_alone_ends_it() -> None:
    poses = [REST] * 12 + _moving(REST, WORK, 5) + _moving(WORK, REST, 5) + [REST] * 12
    for seg in (ActionSegmenter(BoundaryConfig()), ActionSegmenter(BoundaryConfig(end_pose_frames=0), _model())):
        assert _push(seg, _frames(poses)) == [(13, 22, "hold")]


def test_with_boundary_hints_the_hint_closes_not_the_pose() -> None:
    seg = ActionSegmenter(BoundaryConfig(), _model())
    frames = _frames([REST] * 12 + _moving(REST, WORK, 5) + _moving(WORK, REST, 5) + [REST] * 6)
    seg.boundary(1 * PERIOD)  # an executive publishes hints
    got = _push(seg, frames)
    got += [(s.start_stamp_ns // PERIOD, s.end_stamp_ns // PERIOD, s.closed_by) for s in seg.boundary(24 * PERIOD)]
    assert got == [(13, 24, "boundary")]


def test_joined_with_the_robot_at_rest_it_syncs_at_once_and_keeps_the_first_action() -> None:
    """Three frames at rest, then the first action: without the model that is a partial start (less than a hold
    time of stillness was seen), with it the action is kept."""
    poses = [REST] * 3 + _moving(REST, WORK, 5) + _moving(WORK, REST, 5) + [REST] * 12
    without = ActionSegmenter(BoundaryConfig())
    assert _push(without, _frames(poses)) == []
    assert without.lost == {"partial_start": 1}
    seg = ActionSegmenter(BoundaryConfig(), _model())
    got = _push(seg, _frames(poses))
    assert seg.synced and not seg.lost
    assert got == [(4, 13, "end_pose")]


def test_joined_during_a_pause_inside_an_action_the_rest_of_it_is_still_dropped() -> None:
    seg = ActionSegmenter(BoundaryConfig(), _model())
    poses = [WORK] * 3 + _moving(WORK, REST, 5) + [REST] * 6 + _moving(REST, WORK, 4) + _moving(WORK, REST, 4) \
        + [REST] * 4
    got = _push(seg, _frames(poses))
    assert seg.lost == {"partial_start": 1}
    # the partial action ends at rest (synced after two still frames), the next one is kept whole
    assert got == [(15, 22, "end_pose")]


def test_joined_mid_motion_the_action_is_dropped_and_the_next_kept() -> None:
    seg = ActionSegmenter(BoundaryConfig(), _model())
    poses = _moving(WORK, REST, 6) + [REST] * 3 + _moving(REST, WORK, 4) + _moving(WORK, REST, 4) + [REST] * 3
    got = _push(seg, _frames(poses))
    assert seg.lost == {"partial_start": 1}
    assert got == [(10, 17, "end_pose")]
