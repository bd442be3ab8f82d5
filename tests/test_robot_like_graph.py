"""The whole graph on a robot's own streams: the simulator in robot-like mode (JointState at 50 Hz with extra joints
in shuffled order, Odometry at 50 Hz, a 15 Hz 640x480 bgr8 camera on its own clock with jitter), the segmenter
resampling them (`twist_source:=odometry`), captions judged against the simulator's ground truth. On seed 3
lockstep mode captions the first two of these three actions right and misses the third (a drop right after a
pick-up, the shipped bundle's known weak point), with the same wrong caption robot-like mode gives.)"""

from pathlib import Path

import pytest

from robocap_captioner.live_graph import GraphConfig, LiveGraph
from robocap_testing.plugin import node_logs

pytestmark = [pytest.mark.ros]

ACTIONS = 3
SEED = 3


def test_robot_like_streams_are_captioned_like_lockstep_ones(ros_domain: int, tmp_path: Path,
                                                              test_model: str) -> None:
    # x2: a 640x480 camera at 15 Hz is 14 MB/s of images per simulated second through one Python process
    graph = LiveGraph(GraphConfig(actions=ACTIONS, speed_factor=2.0, seed=SEED, model=test_model,
                                  domain_id=ros_domain, log_dir=tmp_path,
                                  parameters={"sim": {"publish_mode": "robot_like", "robot_like.seed": 5},
                                              "segmenter": {"twist_source": "odometry"}}))
    try:
        graph.start_nodes()
        graph.start_sim()
        record = graph.wait()
    finally:
        codes = graph.stop()
    logs = node_logs(tmp_path)
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0}, logs
    assert len(record.outcomes) == ACTIONS, logs
    got = [(o.truth.slots, o.caption.caption if o.caption else None, o.correct) for o in record.outcomes]
    print("robot-like:", got)
    assert all(o.caption is not None for o in record.outcomes), (got, logs)
    assert sum(o.correct for o in record.outcomes) >= ACTIONS - 1, (got, logs)
    segmenter = record.diagnostics["robocap_segmenter"]
    assert int(segmenter["accepted//robot/odom"]) > 0 and int(segmenter["frames"]) > 0, segmenter
    assert segmenter.get("missing_joints", "") == "", segmenter
