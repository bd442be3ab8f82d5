"""Node parameters per ROS conventions, through the real parameter service of real node processes (started with the
shipped, generated params files): start-up parameters are read-only and refused by rclpy; live ones are validated
like at start-up (a refusal says why) and change the running node at once; an integer is accepted for a float; a bad
value at start-up is one line and exit code 2."""

import time
from collections.abc import Callable, Iterator
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import Twist
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String

from robocap_captioner.experiment import golden_input
from robocap_captioner.model_bundle import load_bundle
from robocap_data.bundle import default_bundle_path
from robocap_msgs_py import topics
from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, array_to_twist, ns_to_stamp, stamp_to_ns
from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS, SENSOR_PUBLISHER_QOS, SENSOR_QOS
from robocap_msgs_py.ros2_run import RunningNode, loopback_environment, ros_args
from robocap_msgs_py.wire import ActionRecord, CaptionDetail, ClosedAction
from robocap_testing.plugin import node_logs

pytestmark = pytest.mark.ros

TIMEOUT_S = 300.0
"""Deadlines, not waits: start-up takes seconds on a normal day."""
PERIOD_NS = 300_000_000


def _params_file(package: str, name: str) -> str:
    path = Path(get_package_share_directory(package)) / "config" / name
    assert path.is_file(), path
    return str(path)


def _start(package: str, log: Path, domain: int, params_file: str, overrides: dict[str, object]) -> RunningNode:
    args = ["--ros-args", "--params-file", params_file, *ros_args(overrides)[1:]]
    node = RunningNode(package, "node", args, loopback_environment(domain), log_path=log)
    node.wait_ready(TIMEOUT_S)
    return node


@pytest.fixture
def ros(ros_domain: int) -> Iterator[Node]:
    rclpy.init(domain_id=ros_domain)
    node = Node("live_parameters_test", namespace=topics.DEFAULT_NAMESPACE)
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def _call(node: Node, srv: Any, service: str, request: Any) -> Any:
    client = node.create_client(srv, service)
    try:
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), service
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=TIMEOUT_S)
        assert future.done(), service
        return future.result()
    finally:
        node.destroy_client(client)


def set_parameter(node: Node, target: str, name: str, value: object) -> SetParametersResult:
    """`ros2 param set /robot/target name value` (the value typed as the CLI types it: 2 is an INTEGER)."""
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    results = _call(node, SetParameters, topics.resolve(f"{target}/set_parameters"), request).results
    assert len(results) == 1
    return results[0]


def get_parameter(node: Node, target: str, name: str) -> Any:
    """`ros2 param get /robot/target name`: (type, value)."""
    service = topics.resolve(f"{target}/get_parameters")
    value = _call(node, GetParameters, service, GetParameters.Request(names=[name])).values[0]
    return value.type, parameter_value_to_python(value)


def _refused(result: SetParametersResult, *needles: str) -> None:
    assert not result.successful and result.reason, result
    for needle in needles:
        assert needle in result.reason, result.reason


def _spin_until(node: Node, done: Callable[[], bool], timeout_s: float = TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, "timed out"
        rclpy.spin_once(node, timeout_sec=0.05)


def _spin_for(node: Node, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


# Captioner ---------------------------------------------------------------------------------------------------------


def test_captioner_decoding_changes_live_and_start_up_parameters_are_read_only(
        ros: Node, ros_domain: int, tmp_path: Path, test_model: str) -> None:
    bundle = load_bundle(test_model or default_bundle_path())
    encoder = bundle.frame_encoder
    features = encoder.features(*golden_input(seed=0))
    ids = encoder.cluster_ids(features)
    tokens = tuple(int(t) for t in encoder.tokens(ids))
    inputs = np.asarray(tokens, dtype=np.int64) if bundle.uses_tokens else features

    details: list[CaptionDetail] = []
    ros.create_subscription(String, topics.CAPTION_DETAIL, lambda m: details.append(CaptionDetail.from_msg(m)),
                            EVENT_QOS)
    actions = ros.create_publisher(String, topics.CLOSED_ACTION, ACTION_QOS)
    captioner = _start("robocap_captioner", tmp_path / "captioner.log", ros_domain,
                       _params_file("robocap_captioner", "robocap_params.yaml"),
                       {"model": test_model} if test_model else {})
    try:
        _spin_until(ros, lambda: actions.get_subscription_count() >= 1)
        _spin_for(ros, 1.0)

        def caption(action_id: int) -> CaptionDetail:
            actions.publish(ClosedAction(
                session=7, action_id=action_id, start_stamp_ns=1, end_stamp_ns=2, closed_by="hold",
                cluster_ids=tuple(int(i) for i in ids), tokens=tokens, features=features.astype(np.float32),
                encoder_sha256=bundle.encoder_sha256).to_msg())
            _spin_until(ros, lambda: any(d.action_id == action_id for d in details))
            return next(d for d in details if d.action_id == action_id)

        assert caption(0).beam_size == 5
        name = "robocap_captioner"
        _refused(set_parameter(ros, name, "beam_size", 0), "beam_size")
        _refused(set_parameter(ros, name, "beam_size", 21), "beam_size")
        _refused(set_parameter(ros, name, "length_penalty", 7.5), "length_penalty")
        _refused(set_parameter(ros, name, "beam_size", "five"), "Wrong parameter type, expected 'Type.INTEGER'")
        _refused(set_parameter(ros, name, "model", "/nonexistent"), "read-only parameter: model")
        _refused(set_parameter(ros, name, "diagnostics_period_s", 2.0), "read-only parameter: diagnostics_period_s")
        assert get_parameter(ros, name, "beam_size") == (ParameterType.PARAMETER_INTEGER, 5)
        assert get_parameter(ros, name, "model")[1] == (test_model or "")
        assert caption(1).beam_size == 5  # the refused values changed nothing

        assert set_parameter(ros, name, "beam_size", 1).successful
        assert set_parameter(ros, name, "length_penalty", 2).successful  # an integer for a float
        assert get_parameter(ros, name, "length_penalty") == (ParameterType.PARAMETER_DOUBLE, 2.0)
        greedy = caption(2)
        assert greedy.beam_size == 1
        assert greedy.caption == bundle.caption(inputs, beam_size=1).text
        assert set_parameter(ros, name, "beam_size", 3).successful
        detail = caption(3)
        assert detail.beam_size == 3
        assert detail.caption == bundle.caption(inputs, beam_size=3, length_penalty=2.0).text
    finally:
        code = captioner.stop()
    assert code == 0, node_logs(tmp_path)


# Segmenter ---------------------------------------------------------------------------------------------------------


class _Robot:
    """Publishes frames (joint state, twist, image with one stamp) the way the simulator does, 0.3 s apart."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.joints = node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_PUBLISHER_QOS)
        self.twist = node.create_publisher(Twist, topics.BASE_VELOCITY, SENSOR_PUBLISHER_QOS)
        self.image = node.create_publisher(Image, topics.HAND_CAMERA_IMAGE, SENSOR_PUBLISHER_QOS)
        self.stamp_ns = 1_000 * 1_000_000_000
        self.pose = np.zeros(9)
        self.picture = np.zeros((120, 160, 3), np.uint8)
        self.picture[40:80, 60:100] = (200, 40, 40)

    def frames(self, count: int, moving: bool) -> list[int]:
        """Publish `count` frames, the arm moving 0.05 rad per frame or still; returns their stamps."""
        stamps = []
        for _ in range(count):
            self.stamp_ns += PERIOD_NS
            if moving:
                self.pose = self.pose + 0.05
            stamp = ns_to_stamp(self.stamp_ns)
            self.joints.publish(array_to_joint_state(self.pose, stamp))
            self.twist.publish(array_to_twist(np.zeros(3)))
            self.image.publish(array_to_image(self.picture, stamp, "hand_camera_frame"))
            stamps.append(self.stamp_ns)
            _spin_for(self.node, 0.03)  # the segmenter subscribes best effort: do not flood it
        return stamps


def test_segmenter_thresholds_change_live_and_keep_the_open_action(
        ros: Node, ros_domain: int, tmp_path: Path, test_model: str) -> None:
    closed: list[ClosedAction] = []
    ros.create_subscription(String, topics.CLOSED_ACTION, lambda m: closed.append(ClosedAction.from_msg(m)),
                            ACTION_QOS)
    robot = _Robot(ros)
    segmenter = _start("robocap_segmenter", tmp_path / "segmenter.log", ros_domain,
                       _params_file("robocap_captioner", "robocap_params.yaml"),
                       {"model": test_model} if test_model else {})
    name = "robocap_segmenter"
    try:
        _spin_until(ros, lambda: robot.image.get_subscription_count() >= 1 and robot.joints.get_subscription_count()
                    >= 1 and ros.count_publishers(topics.CLOSED_ACTION) >= 1)
        _spin_for(ros, 1.0)
        # Refused: out of the descriptor's range (rclpy), out of the config's range (the config's reason), read-only.
        _refused(set_parameter(ros, name, "hold_time_s", -1.0), "hold_time_s")
        _refused(set_parameter(ros, name, "joint_tolerance", -1.0), "joint_tolerance: must be a number > 0, got -1.0")
        _refused(set_parameter(ros, name, "min_action_frames", 0), "min_action_frames: must be an integer >= 1, got 0")
        _refused(set_parameter(ros, name, "max_action_s", 10.0), "read-only parameter: max_action_s")
        _refused(set_parameter(ros, name, "model", "/nonexistent"), "read-only parameter: model")
        assert get_parameter(ros, name, "hold_time_s") == (ParameterType.PARAMETER_DOUBLE, 3.0)

        robot.frames(12, moving=False)  # still for more than hold_time_s: in sync
        first = robot.frames(8, moving=True)
        robot.frames(13, moving=False)  # hold_time_s 3.0: closes after 10 still frames
        _spin_until(ros, lambda: len(closed) >= 1)
        assert closed[0].closed_by == "hold" and closed[0].end_stamp_ns == first[-1]

        # A new hold time while an action is open: the action keeps its frames and closes by the new rule.
        second = robot.frames(8, moving=True)
        _spin_for(ros, 1.0)
        assert not closed[1:]
        assert set_parameter(ros, name, "hold_time_s", 1).successful  # an integer for a float
        assert get_parameter(ros, name, "hold_time_s") == (ParameterType.PARAMETER_DOUBLE, 1.0)
        robot.frames(5, moving=False)  # 1.5 s still: enough for 1.0 s, not for 3.0 s
        _spin_until(ros, lambda: len(closed) >= 2)
        assert closed[1].closed_by == "hold"
        assert closed[1].start_stamp_ns <= second[0] and closed[1].end_stamp_ns == second[-1]

        # A tolerance so large that the arm's motion counts as stillness: no action at all.
        assert set_parameter(ros, name, "joint_tolerance", 1.0).successful
        robot.frames(8, moving=True)
        robot.frames(6, moving=False)
        _spin_for(ros, 3.0)
        assert len(closed) == 2
    finally:
        code = segmenter.stop()
    assert code == 0, node_logs(tmp_path)
    assert "boundary thresholds now" in (tmp_path / "segmenter.log").read_text()


# Simulator ---------------------------------------------------------------------------------------------------------


def test_simulator_speed_and_idle_time_change_live(ros: Node, ros_domain: int, tmp_path: Path) -> None:
    arrivals: list[tuple[float, int]] = []
    truths: list[ActionRecord] = []

    def on_joints(msg: JointState) -> None:
        arrivals.append((time.monotonic(), stamp_to_ns(msg.header.stamp)))

    ros.create_subscription(JointState, topics.JOINT_STATES, on_joints, SENSOR_QOS)
    ros.create_subscription(String, topics.GROUND_TRUTH, lambda m: truths.append(ActionRecord.from_msg(m)), EVENT_QOS)
    # the sim waits for a subscriber on each of its three sensor streams
    ros.create_subscription(Image, topics.HAND_CAMERA_IMAGE, lambda m: None, SENSOR_QOS)
    ros.create_subscription(Twist, topics.BASE_VELOCITY, lambda m: None, SENSOR_QOS)
    # speed_factor:=1 is an INTEGER override of a float parameter.
    sim = _start("robocap_sim", tmp_path / "sim.log", ros_domain, _params_file("robocap_sim", "sim_params.yaml"),
                 {"seed": 3, "speed_factor": 1, "wait_for_subscribers": 1, "settle_s": 1.0})
    name = "robocap_sim"
    try:
        assert get_parameter(ros, name, "speed_factor") == (ParameterType.PARAMETER_DOUBLE, 1.0)
        _refused(set_parameter(ros, name, "speed_factor", -5.0), "speed_factor")
        _refused(set_parameter(ros, name, "speed_factor", 0), "speed_factor")
        _refused(set_parameter(ros, name, "idle_between_actions_s", -1.0), "idle_between_actions_s")
        _refused(set_parameter(ros, name, "period_s", 0.0), "read-only parameter: period_s")
        _refused(set_parameter(ros, name, "seed", 4), "read-only parameter: seed")

        def median_interval(seconds: float) -> float:
            start = len(arrivals)
            _spin_for(ros, seconds)
            times = [t for t, _ in arrivals[start:]]
            assert len(times) >= 5, len(times)
            return float(np.median(np.diff(times)))

        _spin_until(ros, lambda: len(arrivals) >= 3)
        slow = median_interval(3.0)
        assert slow > 0.2, slow  # 0.3 s per observation at x1
        assert set_parameter(ros, name, "speed_factor", 4).successful  # an integer for a float
        fast = median_interval(3.0)
        assert fast < 0.6 * slow, (slow, fast)  # x4 asks for 0.075 s; a loaded machine may lag, never x1 again
        stamps = [s for _, s in arrivals[-10:]]
        assert all((b - a) % PERIOD_NS == 0 for a, b in pairwise(stamps))  # simulated time

        # A longer pause between actions applies from the next pause on.
        _spin_until(ros, lambda: len(truths) >= 1)
        _spin_until(ros, lambda: arrivals[-1][1] > truths[0].end_stamp_ns + 8 * 1_000_000_000)  # into action 1
        assert set_parameter(ros, name, "idle_between_actions_s", 30.0).successful
        _spin_until(ros, lambda: len(truths) >= 3)
        gap_before = truths[1].start_time - truths[0].end_time
        gap_after = truths[2].start_time - truths[1].end_time
        assert gap_before < 15.0 and gap_after >= 30.0, (gap_before, gap_after)
    finally:
        code = sim.stop()
    assert code == 0, node_logs(tmp_path)


# Start-up ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("package", "executable", "parameters", "needle"), [
    ("robocap_captioner", "node", {"beam_size": 0}, "beam_size: must be an integer in [1, 20], got 0"),
    ("robocap_captioner", "node", {"length_penalty": "high"}, "length_penalty"),
    ("robocap_segmenter", "node", {"hold_time_s": -1.0}, "hold_time_s: must be a number in [0.1, 60], got -1.0"),
    ("robocap_segmenter", "node", {"clock_jump_s": 0.5}, "clock_jump_s: must be larger than reorder_window_s (1)"),
    ("robocap_sim", "node", {"period_s": 0.0}, "period_s: must be a number in (0, 10], got 0.0"),
    ("robocap_sim", "node", {"action_mix": [0.0, 0.0, 0.0, 0.0, 0.0]}, "action_mix: at least one weight"),
    ("robocap_data", "replay", {"rate": 0}, "rate: must be a number in [0.01, 100], got 0.0"),
])
def test_a_bad_parameter_at_start_up_is_one_line_and_exit_2(package: str, executable: str,
                                                            parameters: dict[str, object], needle: str,
                                                            ros_domain: int, tmp_path: Path) -> None:
    log = tmp_path / "node.log"
    node = RunningNode(package, executable, ros_args(parameters), loopback_environment(ros_domain), log_path=log)
    node.process.wait(timeout=TIMEOUT_S)
    assert node.stop() == 2
    lines = [line for line in log.read_text().splitlines() if line.strip() and "pybullet build time" not in line]
    assert len(lines) == 1 and needle in lines[0] and "invalid parameter" in lines[0], lines
