"""Nothing is lost at start: the three nodes started by hand in any order, the simulator not waiting for anyone.

The simulator starts at once (wait_for_subscribers 0, wait_for_captioner false) with the robot at rest; the other
nodes join while it still rests. The segmenter must then sync at once (with the bundle's end-pose model a robot
found at rest in an end pose is known to be between actions), so action 0 is captioned and nothing is reported lost.
Without the model a joining segmenter waits a hold time of stillness: the test sets hold_time_s to 60 s so that only
the at-rest sync can catch action 0. The shipped bundle has the model; a test bundle without one (ROBOCAP_TEST_MODEL)
gets one fitted on a small generated dataset, as `check_bundle add-end-pose` does.

Stillness alone cannot stand in for the model: inside an action the simulated robot also pauses with joint changes
as small as at rest (about 1e-14), so only the pose tells an inner pause from the end of an action.
"""

import json
import subprocess
from pathlib import Path

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_data.bundle import default_bundle_path
from robocap_msgs_py.ros2_run import find_executable
from robocap_testing.plugin import node_logs

pytestmark = pytest.mark.ros

EVENT_TIMEOUT_S = 300.0
"""Deadlines for events (a node starts in 3 s on a normal day, 40 s on a loaded machine), never verdicts."""
HELD_STILL_S = 600.0
"""The simulator's start_still_s until every node has joined; then it is set to 0 through its parameter service, so
the first action starts at the next tick however long the joining took."""
WAITING_SPEED = 0.2
"""The simulator's speed factor until then (a frame every 1.5 s): a segmenter without the at-rest sync would need
200 frames (5 min) of stillness to sync by its 60 s hold time, so it cannot catch action 0; x5 from the release."""


@pytest.fixture(scope="module")
def end_pose_bundle(tmp_path_factory: pytest.TempPathFactory, test_model: str) -> Path:
    """The test bundle if it has an end-pose model; else a copy with one fitted on 5 freshly generated episodes (one
    per action kind)."""
    given = Path(test_model) if test_model else default_bundle_path()
    if "end_pose_model" in json.loads((given / "manifest.json").read_text()):
        return given
    folder = tmp_path_factory.mktemp("end_pose_bundle")
    dataset, bundle = folder / "dataset", folder / "bundle"
    subprocess.run([str(find_executable("robocap_sim", "generate_dataset")), "--episodes", "5", "--seed", "13",
                    "--workers", "1", "--captions-per-episode", "1", "--quiet", "--out", str(dataset)],
                   check=True, capture_output=True, timeout=EVENT_TIMEOUT_S)
    result = subprocess.run([str(find_executable("robocap_captioner", "check_bundle")), "add-end-pose",
                             str(given), "--dataset", str(dataset), "--out",
                             str(bundle)], capture_output=True, text=True, timeout=EVENT_TIMEOUT_S)
    assert result.returncode == 0, result.stderr
    return bundle


def _segmenter(graph: LiveGraph) -> dict[str, str]:
    return graph.record.diagnostics.get("robocap_segmenter", {})


def _release_first_action(graph: LiveGraph) -> None:
    """`ros2 param set /robot/robocap_sim start_still_s 0.0` (and speed_factor 5.0): the robot, at rest so far,
    starts its first action."""
    client = graph.node.create_client(SetParameters, "robocap_sim/set_parameters")  # in the graph's namespace
    try:
        graph.wait_until(lambda: client.service_is_ready(), EVENT_TIMEOUT_S, "the simulator's parameter service")
        request = SetParameters.Request(parameters=[Parameter("speed_factor", value=5.0).to_parameter_msg(),
                                                    Parameter("start_still_s", value=0.0).to_parameter_msg()])
        future = client.call_async(request)
        graph.wait_until(future.done, EVENT_TIMEOUT_S, "the simulator to take the new parameters")
        results = future.result().results  # type: ignore[union-attr]
        assert all(r.successful for r in results), [r.reason for r in results]
    finally:
        graph.node.destroy_client(client)


ORDERS = {
    "sim_segmenter_captioner": ("sim", "segmenter", "captioner"),
    "sim_captioner_segmenter": ("sim", "captioner", "segmenter"),
    "segmenter_sim_captioner": ("segmenter", "sim", "captioner"),
}


@pytest.mark.parametrize("order", list(ORDERS.values()), ids=list(ORDERS))
def test_started_in_any_order_the_first_action_is_captioned_and_nothing_lost(
    order: tuple[str, ...], end_pose_bundle: Path, ros_domain: int, tmp_path: Path
) -> None:
    sim = {"wait_for_subscribers": 0, "wait_for_captioner": False, "start_still_s": HELD_STILL_S}
    graph = LiveGraph(GraphConfig(actions=2, speed_factor=WAITING_SPEED, seed=17, model=str(end_pose_bundle),
                                  domain_id=ros_domain, log_dir=tmp_path, drain_timeout_s=60.0,
                                  parameters={"sim": sim, "segmenter": {"hold_time_s": 60.0}}))
    record: GraphRecord | None = None
    try:
        for name in order:
            graph.start_node(name)
            graph.wait_ready(name)
        graph.wait_connected()
        # The segmenter has received frames of the robot at rest (the simulator published from its start), enough
        # to see it still (end_pose_frames 2).
        graph.wait_until(lambda: int(_segmenter(graph).get("frames", "0")) >= 3, EVENT_TIMEOUT_S,
                         "the segmenter to receive 3 frames")
        joined = dict(_segmenter(graph))
        _release_first_action(graph)
        record = graph.wait()
    finally:
        codes = graph.stop()
    logs = node_logs(tmp_path)
    seg = record.diagnostics["robocap_segmenter"] if record else {}
    print(order, [(o.truth.index, o.grade) for o in (record.outcomes if record else [])], seg)
    assert codes == {"sim": 0, "segmenter": 0, "captioner": 0}, logs
    assert record is not None and joined["end_pose_model"] == "true", (joined, logs)
    assert [o.truth.index for o in record.outcomes] == [0, 1], logs
    assert all(o.caption is not None for o in record.outcomes), logs
    assert record.unmatched_captions == [], logs
    assert not [k for k, v in seg.items() if k.startswith("lost_actions/") and v != "0"], (seg, logs)
    assert seg["uncaptioned_actions"] == "0" and seg["actions_closed"] == "2", (seg, logs)
