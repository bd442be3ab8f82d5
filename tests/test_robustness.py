"""Hostile input never crashes a node: it is rejected, counted on /diagnostics, and the next action is captioned.

Also: a missing or corrupt model bundle stops a node at start-up with one clear line and exit code 2.
"""

import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from robocap_captioner.live_graph import GraphConfig, LiveGraph
from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, dict_to_json_string, ns_to_stamp
from robocap_msgs_py.joints import JOINT_NAMES
from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS, SENSOR_PUBLISHER_QOS
from robocap_msgs_py.ros2_run import find_executable, loopback_environment, ros_args
from robocap_segmenter.default_bundle import default_bundle_path
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, String

from robocap_msgs_py import topics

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


def test_hostile_messages_are_counted_and_the_next_action_is_still_captioned(ros_domain: int, tmp_path: Path) -> None:
    graph = LiveGraph(GraphConfig(actions=1, speed_factor=5.0, seed=3, model=MODEL, domain_id=ros_domain,
                                  log_dir=tmp_path))
    try:
        graph.start_nodes()
        node = graph.node
        joints = node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_PUBLISHER_QOS)
        twist = node.create_publisher(Twist, topics.BASE_VELOCITY, SENSOR_PUBLISHER_QOS)
        images = node.create_publisher(Image, topics.HAND_CAMERA_IMAGE, SENSOR_PUBLISHER_QOS)
        actions = node.create_publisher(String, topics.CLOSED_ACTION, ACTION_QOS)
        boundary = node.create_publisher(Header, topics.ACTION_BOUNDARY, EVENT_QOS)
        graph.spin_for(2.0)  # discovery

        bad_images = [
            _image(BASE + 1 * S, encoding="mono8"),
            _image(BASE + 2 * S, width=320),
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
        graph.spin_for(0.5)
        joints.publish(_joints(BASE + 21 * S))
        joints.publish(_joints(BASE + 21 * S))
        joints.publish(_joints(BASE + 19 * S))
        # A silent camera: joint states with no images.
        for i in range(30, 40):
            joints.publish(_joints(BASE + i * S))
        # Garbage closed actions for the captioner.
        for text in ("not json", "[1, 2]", '{"action_id": 1}'):
            actions.publish(String(data=text))
        actions.publish(dict_to_json_string({
            "session": 1, "action_id": 0, "start_stamp_ns": 1, "end_stamp_ns": 2, "closed_by": "hold",
            "cluster_ids": [1], "tokens": [1], "features": [[0.0] * 22], "encoder_sha256": "0" * 64,
        }))
        boundary.publish(Header(stamp=ns_to_stamp(BASE + 50 * S)))
        graph.spin_for(3.0)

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
    logs = "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(tmp_path.glob("*.log")))
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0}, logs
    assert len(record.outcomes) == 1 and record.outcomes[0].caption is not None, logs
    assert record.outcomes[0].correct, (record.outcomes[0].truth, record.outcomes[0].caption)  # seeded: stable
    # Warnings were throttled: far fewer lines than rejected messages.
    assert (tmp_path / "segmenter.log").read_text().count("rejected a message") < 12


def _start_failure(package: str, model: Path, domain: int) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(find_executable(package, "node")), *ros_args({"model": str(model)})],
                          env=loopback_environment(domain), capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("package", ["robocap_segmenter", "robocap_captioner"])
def test_missing_or_corrupt_bundle_stops_the_node_with_one_clear_line(
    package: str, ros_domain: int, tmp_path: Path
) -> None:
    missing = _start_failure(package, tmp_path / "nowhere", ros_domain)
    assert missing.returncode == 2
    assert "nowhere" in missing.stderr and "Traceback" not in missing.stderr + missing.stdout

    corrupt = tmp_path / "corrupt"
    shutil.copytree(Path(MODEL) if MODEL else default_bundle_path(), corrupt)
    target = corrupt / "frame_encoder.safetensors"
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0xFF
    target.write_bytes(bytes(data))
    result = _start_failure(package, corrupt, ros_domain)
    assert result.returncode == 2
    assert "frame_encoder.safetensors" in result.stderr and "sha256" in result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
