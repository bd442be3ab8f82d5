"""Hostile input never crashes a node: it is rejected, counted on /diagnostics, and the next action is captioned.

(A missing or corrupt model bundle stopping a node at start-up with one line: tests/test_faults.py.)
"""

import math
import os
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, String

from robocap_captioner.live_graph import GraphConfig, LiveGraph
from robocap_msgs_py import topics
from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, ns_to_stamp
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS, SENSOR_PUBLISHER_QOS
from robocap_msgs_py.wire import json_msg
from robocap_testing.plugin import node_logs

pytestmark = pytest.mark.ros

MODEL = os.environ.get("ROBOCAP_TEST_MODEL", "")
S = 1_000_000_000
BASE = 1000 * S  # stamps far in the past of the simulator's: they cannot disturb the real action afterwards


def _image(stamp_ns: int, **changes: object) -> Image:
    msg = array_to_image(np.zeros((120, 160, 3), dtype=np.uint8), ns_to_stamp(stamp_ns), "cam")
    for key, value in changes.items():
        setattr(msg, key, value)
    return msg


def _joints(stamp_ns: int, values: list[float] | None = None, names: list[str] | None = None) -> JointState:
    msg = array_to_joint_state(np.zeros(9), ns_to_stamp(stamp_ns))
    if values is not None:
        msg.position = values
    if names is not None:
        msg.name = names
    return msg


@pytest.mark.parametrize("poll_period_s", [0.0, 0.1], ids=["per_message", "batched"])
def test_hostile_messages_are_counted_and_the_next_action_is_still_captioned(ros_domain: int, tmp_path: Path,
                                                                             poll_period_s: float) -> None:
    """Also with the segmenter's intake thread taking the sensor streams in batches (intake_poll_period_s)."""
    graph = LiveGraph(GraphConfig(actions=1, speed_factor=5.0, seed=3, model=MODEL, domain_id=ros_domain,
                                  log_dir=tmp_path,
                                  parameters={"segmenter": {"intake_poll_period_s": poll_period_s}}))

    def _segmenter(key: str) -> int:
        return int(graph.record.diagnostics.get("robocap_segmenter", {}).get(key, "0"))

    def _counted(node: str, topic: str) -> int:
        """Messages on `topic` the node counted, accepted or rejected."""
        diag = graph.record.diagnostics.get(node, {})
        return sum(int(v) for k, v in diag.items()
                   if k == f"accepted/{topics.resolve(topic)}" or k.startswith(f"rejected/{topics.resolve(topic)}/"))

    try:
        graph.start_nodes()
        node = graph.node
        joints = node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_PUBLISHER_QOS)
        twist = node.create_publisher(Twist, topics.BASE_VELOCITY, SENSOR_PUBLISHER_QOS)
        images = node.create_publisher(Image, topics.HAND_CAMERA_IMAGE, SENSOR_PUBLISHER_QOS)
        actions = node.create_publisher(String, topics.CLOSED_ACTION, ACTION_QOS)
        boundary = node.create_publisher(Header, topics.ACTION_BOUNDARY, EVENT_QOS)
        publishers = (joints, twist, images, actions, boundary)
        graph.wait_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers), 300,
                         "the segmenter and captioner to subscribe to every topic")
        # The sensor topics are best effort: probes (rejected, so they change nothing) until one is seen to arrive.
        far = Twist()
        far.linear.x = 1e9
        for pub, probe, reason in ((images, lambda: _image(0), "hand_camera/image_raw/zero_stamp"),
                                   (joints, lambda: _joints(0), "joint_states/zero_stamp"),
                                   (twist, lambda: far, "base_velocity/twist_out_of_range")):
            graph.confirm_delivery(pub, probe, lambda r=reason: _segmenter(f"rejected//robot/{r}") >= 1,  # type: ignore[misc]
                                   "the segmenter")
        graph.wait_reports("robocap_segmenter")  # probes still in flight are counted too
        before = {t: _counted("robocap_segmenter", t) for t in (topics.JOINT_STATES, topics.HAND_CAMERA_IMAGE,
                                                                 topics.BASE_VELOCITY)}

        bad_images = [
            _image(BASE + 1 * S, encoding="yuv422"),  # (mono8, rgba8, bgra8 and any size are read)
            _image(BASE + 2 * S, width=9000),
            _image(BASE + 3 * S, step=100),
            _image(BASE + 4 * S, data=b"\x00" * 99),
            _image(0),
        ]
        bad_joints = [
            _joints(BASE + 5 * S, values=[math.nan] * 9),
            _joints(BASE + 6 * S, values=[0.0] * 8),
            _joints(BASE + 7 * S, names=[f"joint_{i}" for i in range(9)]),
            _joints(BASE + 8 * S, names=[*JOINT_NAMES[:8], JOINT_NAMES[0]]),
            _joints(BASE + 9 * S, values=[math.inf] + [0.0] * 8),
        ]
        bad_twist = Twist()
        bad_twist.linear.x = math.nan
        for msg in bad_images:
            images.publish(msg)
        for msg in bad_joints:
            joints.publish(msg)
        twist.publish(bad_twist)
        # A complete frame, then the same stamp again (duplicate) and an older one (out of order).
        joints.publish(_joints(BASE + 20 * S))
        twist.publish(Twist())
        images.publish(_image(BASE + 20 * S))
        graph.wait_until(lambda: _segmenter("accepted//robot/hand_camera/image_raw") == 1, 300,
                         "the segmenter to accept the one good image")  # before the next joint states
        joints.publish(_joints(BASE + 21 * S))
        joints.publish(_joints(BASE + 21 * S))
        joints.publish(_joints(BASE + 19 * S))
        # A silent camera: joint states with no images.
        for i in range(30, 40):
            joints.publish(_joints(BASE + i * S))
        # Garbage closed actions for the captioner.
        for text in ("not json", "[1, 2]", '{"action_id": 1}'):
            actions.publish(String(data=text))
        actions.publish(json_msg({
            "session": 1, "action_id": 0, "start_stamp_ns": 1, "end_stamp_ns": 2, "closed_by": "hold",
            "cluster_ids": [1], "tokens": [1], "features": [[0.0] * 22], "encoder_sha256": "0" * 64,
        }))
        boundary.publish(Header(stamp=ns_to_stamp(BASE + 50 * S)))
        # Every message sent is counted (accepted or rejected) before the counts are checked.
        graph.wait_until(lambda: _counted("robocap_segmenter", topics.JOINT_STATES) >= before[topics.JOINT_STATES] + 19
                         and _counted("robocap_segmenter", topics.HAND_CAMERA_IMAGE)
                         >= before[topics.HAND_CAMERA_IMAGE] + 6
                         and _counted("robocap_segmenter", topics.BASE_VELOCITY) >= before[topics.BASE_VELOCITY] + 2
                         and _counted("robocap_segmenter", topics.ACTION_BOUNDARY) >= 1
                         and _counted("robocap_captioner", topics.CLOSED_ACTION) >= 4, 300,
                         "the nodes to count every message sent")

        segmenter = graph.record.diagnostics["robocap_segmenter"]
        captioner = graph.record.diagnostics["robocap_captioner"]
        for reason in ("image_encoding", "image_size", "image_step", "image_data_size", "zero_stamp"):
            assert int(segmenter[f"rejected//robot/hand_camera/image_raw/{reason}"]) >= 1, (reason, segmenter)
        for reason in ("joint_not_finite", "joint_lengths", "joint_missing", "joint_duplicate", "duplicate_stamp"):
            assert int(segmenter[f"rejected//robot/joint_states/{reason}"]) >= 1, (reason, segmenter)
        assert int(segmenter["rejected//robot/joint_states/stale_stamp"]) >= 1
        assert int(segmenter["rejected//robot/base_velocity/twist_not_finite"]) == 1
        assert int(segmenter["dropped_frames/image_missing"]) >= 5
        for reason in ("json_invalid", "json_not_object", "json_missing_keys", "encoder_mismatch"):
            assert int(captioner[f"rejected//robot/segmenter/action/{reason}"]) == 1, (reason, captioner)
        assert all(p.poll() is None for p in graph.processes.values())

        graph.start_sim()
        record = graph.wait()
    finally:
        codes = graph.stop()
    logs = node_logs(tmp_path)
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0}, logs
    assert len(record.outcomes) == 1 and record.outcomes[0].caption is not None, logs
    assert record.outcomes[0].correct, (record.outcomes[0].truth, record.outcomes[0].caption)  # seeded: stable
    # Warnings were throttled: far fewer lines than rejected messages.
    assert (tmp_path / "segmenter.log").read_text().count("rejected a message") < 12


def test_a_robot_that_never_names_a_model_joint_gets_one_error_line_naming_it(ros_domain: int,
                                                                              tmp_path: Path) -> None:
    """Joint states from a robot that calls one of the model's joints otherwise: no frame can be formed, and after
    missing_joint_after_s of joint states the segmenter says which joint, once, with the fix (joint_map); the
    /diagnostics report turns ERROR. Once a joint state names it, the error clears."""
    missing = JOINT_NAMES[-1]
    # (and its base velocity comes from Odometry, while the shipped bundle was trained on commanded Twists: a
    # warning at start says so)
    graph = LiveGraph(GraphConfig(actions=1, model=MODEL, domain_id=ros_domain, log_dir=tmp_path,
                                  parameters={"segmenter": {"diagnostics_period_s": 0.2,
                                                            "twist_source": "odometry"}}))
    try:
        graph.start_node("segmenter")
        joints = graph.node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_PUBLISHER_QOS)
        graph.wait_until(lambda: joints.get_subscription_count() >= 1, 300, "the segmenter to subscribe")
        names = [*JOINT_NAMES[:-1], "my_wrist_roll", "left_wheel"]
        stamp = iter(range(BASE, BASE + 10**6 * S, S // 10))  # 10 Hz of message time
        graph.confirm_delivery(joints, lambda: _joints(next(stamp), [0.0] * 10, names),
                               lambda: "accepted//robot/joint_states" in graph.record.diagnostics.get(
                                   "robocap_segmenter", {}), "the segmenter")
        for _ in range(30):  # 3 s of joint states, more than missing_joint_after_s (2 s)
            joints.publish(_joints(next(stamp), [0.0] * 10, names))
        graph.wait_until(lambda: graph.record.diagnostics.get("robocap_segmenter", {}).get("missing_joints")
                         == missing, 300, f"missing_joints: {missing} on /diagnostics")
        joints.publish(_joints(next(stamp), [0.0], [missing]))  # a partial JointState that names it
        graph.wait_until(lambda: graph.record.diagnostics.get("robocap_segmenter", {}).get("missing_joints") == "",
                         300, "missing_joints to clear")
    finally:
        codes = graph.stop()
    log = (tmp_path / "segmenter.log").read_text()
    assert codes == {"segmenter": 0}, log
    errors = [line for line in log.splitlines() if "never name the model joint" in line]
    assert len(errors) == 1 and f"['{missing}']" in errors[0] and f'ITS_NAME:={missing}' in errors[0], log
    assert "my_wrist_roll" in errors[0] and "now name every model joint" in log, log
    assert "twist_source is odometry but the bundle was trained on base velocity from twist" in log, log
