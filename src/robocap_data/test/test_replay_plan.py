"""replay's check of a bag before it publishes: a robot may split its joints over several JointState messages."""

from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from robocap_data.bags import io as bag_topics
from robocap_data.bags.io import UnknownJoints, write_bag
from robocap_data.bags.replay import ReplayConfig, check_joint_state, plan_replay
from robocap_msgs_py.conversions import array_to_image, array_to_twist, ns_to_stamp
from robocap_msgs_py.frame_layout import JOINT_NAMES

T0 = 1_700_000_000_000_000_000
ARM, REST = JOINT_NAMES[:5], JOINT_NAMES[5:]


def _split_bag(path: Path, groups: list[tuple[str, ...]], seconds: float = 1.0) -> Path:
    """Joint states at 50 Hz, each message one of `groups` in turn (with a wheel joint), twist and camera."""
    messages: list[tuple[str, int, object]] = []
    pixels = np.zeros((120, 160, 3), dtype=np.uint8)
    for i in range(int(seconds * 50)):
        t = T0 + i * 20_000_000
        names = [*groups[i % len(groups)], "wheel_l"]
        msg = JointState(name=names, position=[0.1] * len(names))
        msg.header.stamp = ns_to_stamp(t)
        messages.append((bag_topics.JOINT_STATES, t, msg))
        messages.append((bag_topics.BASE_VELOCITY, t + 1, array_to_twist(np.zeros(3))))
        if i % 3 == 0:
            messages.append((bag_topics.HAND_CAMERA_IMAGE, t + 2, array_to_image(pixels, ns_to_stamp(t), "cam")))
    return write_bag(path, messages)


def test_joints_split_over_two_messages_replay_each_as_recorded(tmp_path: Path) -> None:
    bag = _split_bag(tmp_path / "split", [ARM, REST])
    plan = plan_replay(ReplayConfig(bag=str(bag)))
    first = next(iter(bag_topics.read_messages(str(bag), [bag_topics.JOINT_STATES])))
    msg = check_joint_state(first, plan.joint_map, plan.info)
    assert list(msg.name) == [*ARM, "wheel_l"]  # some of the model's joints, renamed, the model's first


def test_a_joint_no_message_names_stops_the_replay_naming_it_and_the_fix(tmp_path: Path) -> None:
    bag = _split_bag(tmp_path / "arm_only", [ARM])
    with pytest.raises(UnknownJoints) as e:
        plan_replay(ReplayConfig(bag=str(bag)))
    text = str(e.value)
    assert f"model joints {list(REST)} are missing" in text and "first 2 s name" in text
    assert 'joint_map ["wheel_l:=' in text and "/robot/joint_states" in text
