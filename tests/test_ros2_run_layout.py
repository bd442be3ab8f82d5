"""After `colcon build`, every executable is where `ros2 run` looks for it (ament index) and starts."""

import os
import signal
import subprocess
import time
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from robocap_msgs_py.entry import TRACE_STARTUP_ENV
from robocap_msgs_py.ros2_run import RunningNode, find_executable, loopback_environment

PACKAGES = ("robocap_msgs_py", "robocap_data", "robocap_sim", "robocap_segmenter", "robocap_captioner")


def _console_scripts(package: str) -> list[str]:
    return sorted(ep.name for ep in metadata.distribution(package).entry_points if ep.group == "console_scripts")


def _all_scripts() -> list[tuple[str, str]]:
    return [(p, s) for p in PACKAGES for s in _console_scripts(p)]


def test_every_package_is_in_the_ament_index() -> None:
    from ament_index_python.packages import get_package_share_directory

    for package in PACKAGES:
        share = get_package_share_directory(package)
        assert (share + "/package.xml").replace("//", "/")


def test_sim_node_is_installed() -> None:
    assert ("robocap_sim", "node") in _all_scripts()


@pytest.mark.parametrize(("package", "script"), [s for s in _all_scripts() if s[1] != "node"])
def test_command_line_tools_start(package: str, script: str) -> None:
    path = find_executable(package, script)
    result = subprocess.run([str(path), "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout.lower()


NODES = [s for s in _all_scripts() if s[1] == "node"] + [("robocap_data", "replay")]
EXIT_BOUND_S = 2.0
"""A node must end within 2 s of SIGINT or SIGTERM: `ros2 launch` escalates to SIGTERM after 5 s and to SIGKILL after
10 s. The nodes need 0.2 s here (0.6 s on a slow day); the bound is that contract, not a measurement."""


def _stop_timed(node: RunningNode, sig: int) -> tuple[int, float]:
    started = time.monotonic()
    os.killpg(node.process.pid, sig)
    try:
        code = node.process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        node.stop()
        pytest.fail(f"{node.name} did not exit within 60 s of {signal.Signals(sig).name}")
    return code, time.monotonic() - started


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize(("package", "script"), NODES)
def test_nodes_start_and_stop_promptly_on_sigint_and_sigterm(package: str, script: str, sig: int, ros_domain: int,
                                                             tmp_path: Path) -> None:
    log = tmp_path / "node.log"
    args = ["--ros-args", "-p", f"bag:={_bag(tmp_path)}", "-p", "wait_for_subscribers:=1"] if script == "replay" else []
    node = RunningNode(package, script, args, loopback_environment(ros_domain), log_path=log)
    try:
        try:
            node.wait_ready(300.0)  # importing torch alone can take 10 s on a slow machine
        except (RuntimeError, TimeoutError) as exc:
            pytest.fail(f"{exc}:\n{log.read_text()}")
        time.sleep(1.0)  # running, not just constructed
        assert node.poll() is None, f"{package}/{script} exited early:\n{log.read_text()}"
        code, seconds = _stop_timed(node, sig)
    finally:
        node.stop()
    assert code == 0, f"{package}/{script} did not shut down cleanly ({code}):\n{log.read_text()}"
    assert seconds < EXIT_BOUND_S, f"{package}/{script} took {seconds:.2f} s to exit"
    assert "Traceback" not in log.read_text()


@pytest.mark.ros
@pytest.mark.parametrize(("package", "script"), [("robocap_segmenter", "node"), ("robocap_captioner", "node")])
def test_a_ctrl_c_while_a_node_is_still_importing_is_one_line(package: str, script: str, ros_domain: int,
                                                              tmp_path: Path) -> None:
    log = tmp_path / "node.log"
    env = {**loopback_environment(ros_domain), TRACE_STARTUP_ENV: "1"}
    node = RunningNode(package, script, [], env, log_path=log)
    try:
        # Sent once robocap's start-up handling has begun (before that, only setuptools' wrapper script runs): rclpy,
        # the node module and torch are then importing. On a fast machine the import may be done already.
        deadline = time.monotonic() + 300.0
        while "importing" not in (log.read_text() if log.exists() else ""):
            assert node.poll() is None, log.read_text()
            assert time.monotonic() < deadline, f"the node never said it was importing:\n{log.read_text()}"
            time.sleep(0.02)
        code, _ = _stop_timed(node, signal.SIGINT)
    finally:
        node.stop()
    text = log.read_text()
    assert "Traceback" not in text, text
    # 0 and one line when the import was interrupted; 0 and nothing if it came before Python had started.
    assert code in (0, -signal.SIGINT), (code, text)
    assert len([line for line in text.splitlines() if line.strip() and ": importing " not in line]) <= 2, text


def _bag(tmp_path: Path) -> Path:
    from robocap_data.bags import io as bag_topics
    from robocap_data.bags.io import write_bag
    from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, array_to_twist, ns_to_stamp

    t0 = 1_700_000_000_000_000_000
    messages: list[tuple[str, int, object]] = []
    for i in range(3):
        stamp = ns_to_stamp(t0 + i * 300_000_000)
        messages += [(bag_topics.JOINT_STATES, t0 + i, array_to_joint_state(np.zeros(9), stamp)),
                     (bag_topics.BASE_VELOCITY, t0 + i + 1, array_to_twist(np.zeros(3))),
                     (bag_topics.HAND_CAMERA_IMAGE, t0 + i + 2,
                      array_to_image(np.zeros((120, 160, 3), dtype=np.uint8), stamp, "cam"))]
    return write_bag(tmp_path / "bag", messages)
