"""The sensor intake's range checks: a value beyond MAX_ABS_VALUE is refused with its reason, in every source."""

import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from robocap_data.stream.intake import MAX_ABS_VALUE, SensorIntake
from robocap_msgs_py.conversions import MessageRejected, ns_to_stamp
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, JOINT_NAMES

T0 = 1_700_000_000_000_000_000


def _joints(value: float, index: int = 3) -> JointState:
    msg = JointState(name=list(JOINT_NAMES), position=[0.1] * len(JOINT_NAMES))
    msg.position[index] = value
    msg.header.stamp = ns_to_stamp(T0)
    return msg


@pytest.mark.parametrize("value", [MAX_ABS_VALUE * 2, -MAX_ABS_VALUE * 2, 1e300])
def test_a_joint_position_beyond_the_physical_range_is_refused(value: float) -> None:
    with pytest.raises(MessageRejected) as e:
        SensorIntake(DEFAULT_LAYOUT).joint_state(_joints(value))
    assert e.value.reason == "joint_out_of_range" and "joint position" in e.value.detail


def test_values_at_the_limit_are_taken() -> None:
    intake = SensorIntake(DEFAULT_LAYOUT)
    assert intake.joint_state(_joints(-MAX_ABS_VALUE)) == []
    twist = Twist()
    twist.angular.z = MAX_ABS_VALUE
    assert intake.twist(twist) == []


def test_a_base_velocity_beyond_the_physical_range_is_refused_from_twist_and_odometry() -> None:
    intake = SensorIntake(DEFAULT_LAYOUT)
    twist = Twist()
    twist.linear.y = -3 * MAX_ABS_VALUE
    with pytest.raises(MessageRejected, match=r"twist_out_of_range: base velocity 3e\+06 is beyond"):
        intake.twist(twist)
    odom = Odometry()
    odom.header.stamp = ns_to_stamp(T0)
    odom.twist.twist.angular.z = 5 * MAX_ABS_VALUE
    with pytest.raises(MessageRejected, match=r"twist_out_of_range: base velocity 5e\+06 is beyond"):
        intake.odometry(odom)
