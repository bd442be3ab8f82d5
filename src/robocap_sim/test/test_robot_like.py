"""Robot-like publishing: the simulator's observations as a real robot's streams, read back by the segmenter's
resampler (the same code as the live node)."""

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from robocap_data.bags import io as bag_topics
from robocap_data.bags.ingest import load_bag_frames
from robocap_data.bags.io import write_bag
from robocap_data.stream.intake import SensorIntake
from robocap_data.stream.resample import ResampleConfig, Resampler
from robocap_msgs_py import topics
from robocap_msgs_py.config import ConfigError
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, JOINT_NAMES
from robocap_sim.node import robot_like_messages
from robocap_sim.robot_like import EXTRA_JOINTS, CameraSample, JointSample, RobotLikeConfig, RobotLikeStreams

T0 = 1_700_000_000_000_000_000
P = 300_000_000


def _observations(n: int, seed: int = 0) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(T0 + k * P + int(rng.integers(-1, 2)), rng.normal(size=9), rng.normal(size=3),
             rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)) for k in range(n)]


def _bgr_to_model(image: np.ndarray) -> np.ndarray:
    return cv2.resize(np.ascontiguousarray(image[:, :, ::-1]), (160, 120), interpolation=cv2.INTER_AREA)


def test_the_resampler_reads_the_observations_back_with_the_camera_at_most_one_period_behind() -> None:
    observations = _observations(40)
    streams = RobotLikeStreams(P, RobotLikeConfig(seed=3))
    resampler: Resampler[np.ndarray] = Resampler(JOINT_NAMES, _bgr_to_model)
    frames = []
    joint_count = camera_count = 0
    for stamp, joints, twist, image in observations:
        joint_samples, cameras = streams.add(stamp, joints, twist, image)
        events: list[tuple[int, int, JointSample | CameraSample]] = sorted(
            [(s.stamp_ns, 0, s) for s in joint_samples] + [(c.stamp_ns, 1, c) for c in cameras],
            key=lambda e: (e[0], e[1]))
        for when, _, sample in events:
            if isinstance(sample, JointSample):
                assert sorted(sample.names) == sorted([*JOINT_NAMES, *EXTRA_JOINTS])
                positions = dict(zip(sample.names, sample.positions, strict=True))
                frames += resampler.add_joints(when, {n: positions[n] for n in JOINT_NAMES})
                frames += resampler.add_twist(sample.twist, when)
                joint_count += 1
            else:
                assert sample.pixels.shape == (480, 640, 3) and sample.encoding == "bgr8"
                frames += resampler.add_image(when, sample.pixels)
                camera_count += 1
    frames += resampler.flush()
    assert joint_count == 1 + 39 * 15  # 50 Hz
    assert abs(camera_count - 39 * 0.3 * 15) <= 2  # 15 Hz
    by_stamp = {stamp: (joints, twist, image) for stamp, joints, twist, image in observations}
    renders = [image for *_, image in observations]
    assert len(frames) >= 38
    for frame in frames:
        joints, twist, image = by_stamp[frame.stamp_ns]  # every frame falls on an observation
        np.testing.assert_array_equal(frame.joints, joints)
        np.testing.assert_allclose(frame.twist, twist)
        k = next(i for i, (s, *_) in enumerate(observations) if s == frame.stamp_ns)
        assert any(np.array_equal(frame.image, renders[j]) for j in (k, k - 1) if j >= 0)


def test_same_seed_same_streams_and_drops_follow_the_seed() -> None:
    def run(config: RobotLikeConfig) -> tuple[list[int], list[int], list[tuple[str, ...]]]:
        streams = RobotLikeStreams(P, config)
        joints_at, cameras_at, orders = [], [], []
        for stamp, joints, twist, image in _observations(20):
            j, c = streams.add(stamp, joints, twist, image)
            joints_at += [s.stamp_ns for s in j]
            cameras_at += [s.stamp_ns for s in c]
            orders += [s.names for s in j]
        return joints_at, cameras_at, orders

    assert run(RobotLikeConfig(seed=1)) == run(RobotLikeConfig(seed=1))
    assert run(RobotLikeConfig(seed=1))[2] != run(RobotLikeConfig(seed=2))[2]
    full, dropped = run(RobotLikeConfig(seed=1)), run(RobotLikeConfig(seed=1, drop_probability=0.2))
    assert 0.6 * len(full[0]) < len(dropped[0]) < 0.95 * len(full[0])
    assert set(dropped[0]) <= set(full[0])


def test_a_fixed_joint_order_is_one_shuffled_order_for_the_whole_run() -> None:
    def orders(config: RobotLikeConfig) -> list[tuple[str, ...]]:
        streams = RobotLikeStreams(P, config)
        return [s.names for stamp, joints, twist, image in _observations(5)
                for s in streams.add(stamp, joints, twist, image)[0]]

    fixed = orders(RobotLikeConfig(seed=3, joint_order="fixed"))
    assert len(fixed) > 10 and set(fixed) == {fixed[0]}
    assert sorted(fixed[0]) == sorted([*JOINT_NAMES, *EXTRA_JOINTS]) and list(fixed[0][:9]) != list(JOINT_NAMES)
    assert len(set(orders(RobotLikeConfig(seed=3)))) > 10  # (the default: afresh in every message)
    with pytest.raises(ConfigError, match="joint_order"):
        RobotLikeConfig(joint_order="sorted")


def test_bad_robot_like_configs_are_refused() -> None:
    with pytest.raises(ConfigError, match="image_width"):
        RobotLikeConfig(image_width=600, image_height=480)
    with pytest.raises(ConfigError, match="joint_rate_hz"):
        RobotLikeStreams(P, RobotLikeConfig(joint_rate_hz=47.0))


@pytest.mark.parametrize("transport", ["raw", "compressed"])
def test_a_bag_of_robot_like_streams_gives_the_frames_the_live_intake_forms(tmp_path: Path, transport: str) -> None:
    """bag_to_dataset's reading (load_bag_frames) and the live segmenter's intake form the same frames from the same
    messages, and those frames are the observations (joints and twist exactly, the camera at most one period
    behind; a JPEG camera close to the render)."""
    observations = _observations(30, seed=5)
    streams = RobotLikeStreams(P, RobotLikeConfig(seed=4, image_transport=transport))
    messages: list[tuple[str, int, object]] = []
    for stamp, joints, twist, image in observations:
        joint_samples, cameras = streams.add(stamp, joints, twist, image)
        samples: list[JointSample | CameraSample] = [*joint_samples, *cameras]
        for sample in sorted(samples, key=lambda s: s.stamp_ns):
            for topic, msg in robot_like_messages(sample, "hand_camera_frame", transport):
                messages.append((topics.resolve(topic), sample.stamp_ns + 1_000_000, msg))  # received 1 ms later
    bag = load_bag_frames(write_bag(tmp_path / "robot", messages))

    intake = SensorIntake(dataclasses.replace(DEFAULT_LAYOUT, twist_source="odometry"),
                          ResampleConfig(twist_source="odometry", image_transport=transport))
    handlers = {bag_topics.JOINT_STATES: intake.joint_state, bag_topics.ODOMETRY: intake.odometry,
                bag_topics.HAND_CAMERA_IMAGE: intake.image, bag_topics.HAND_CAMERA_COMPRESSED: intake.compressed_image}
    live = [frame for topic, _, msg in messages for frame in handlers[topic](msg)] + intake.flush()

    assert (bag.twist_source, bag.image_transport, bag.missing_topics) == ("odometry", transport, [])
    assert len(bag.frames) >= 28 and [f.stamp_ns for f in bag.frames] == [f.stamp_ns for f in live]
    stamps = [s for s, *_ in observations]
    for frame, other in zip(bag.frames, live, strict=True):
        np.testing.assert_array_equal(frame.image, other.image)
        np.testing.assert_array_equal(frame.joints, other.joints)
        k = stamps.index(frame.stamp_ns)
        np.testing.assert_array_equal(frame.joints, observations[k][1])
        np.testing.assert_allclose(frame.twist, observations[k][2])
        errors = [float(np.mean(np.abs(frame.image.astype(int) - observations[j][3].astype(int))))
                  for j in (k, k - 1) if j >= 0]
        assert min(errors) == 0 if transport == "raw" else min(errors) < 30, errors  # unrelated noise: ~85
