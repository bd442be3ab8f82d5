"""The shared QoS profiles: a sensor queue of another depth keeps every other policy of SENSOR_QOS."""

from robocap_msgs_py.qos import SENSOR_QOS, sensor_qos


def test_a_sensor_queue_of_another_depth_keeps_the_sensor_policies() -> None:
    deep = sensor_qos(200)
    assert deep.depth == 200 and SENSOR_QOS.depth == 50
    assert (deep.history, deep.reliability, deep.durability) == \
        (SENSOR_QOS.history, SENSOR_QOS.reliability, SENSOR_QOS.durability)
