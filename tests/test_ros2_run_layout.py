"""After `colcon build`, every executable is where `ros2 run` looks for it (ament index) and starts."""

import subprocess
import time
from importlib import metadata
from pathlib import Path

import pytest

from robocap_msgs_py.ros2_run import RunningNode, find_executable, loopback_environment

PACKAGES = ("robocap_msgs_py", "robocap_sim", "robocap_segmenter", "robocap_captioner")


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


@pytest.mark.ros
@pytest.mark.parametrize(("package", "script"), [s for s in _all_scripts() if s[1] == "node"])
def test_nodes_start_and_stop_on_ctrl_c(package: str, script: str, ros_domain: int, tmp_path: Path) -> None:
    log = tmp_path / "node.log"
    node = RunningNode(package, script, [], loopback_environment(ros_domain), log_path=log)
    try:
        try:
            node.wait_ready(120.0)  # importing torch alone can take 10 s on a slow machine
        except (RuntimeError, TimeoutError) as exc:
            pytest.fail(f"{exc}:\n{log.read_text()}")
        time.sleep(2.0)  # running, not just constructed
        assert node.poll() is None, f"{package}/{script} exited early:\n{log.read_text()}"
    finally:
        code = node.stop()
    assert code == 0, f"{package}/{script} did not shut down cleanly on SIGINT ({code}):\n{log.read_text()}"
