"""The whole graph on a robot's own streams: the simulator in robot-like mode (JointState at 50 Hz with extra joints
in shuffled order, Odometry at 50 Hz, a 15 Hz 640x480 bgr8 camera on its own clock with jitter), the segmenter
resampling them (`twist_source:=odometry`), captions judged against the simulator's ground truth. On seed 3
lockstep mode captions the first two of these three actions right and misses the third (a drop right after a
pick-up, the shipped bundle's known weak point), with the same wrong caption robot-like mode gives.)"""

import json
import subprocess
import time
from pathlib import Path

import pytest

from robocap_captioner.live_graph import GraphConfig, LiveGraph
from robocap_data.bags import io as bag_topics
from robocap_data.bags.io import open_bag
from robocap_msgs_py.ros2_run import RunningNode, find_executable, loopback_environment, ros_args
from robocap_testing.captioner import TINY_OPTIONS
from robocap_testing.plugin import node_logs

pytestmark = [pytest.mark.ros]

ACTIONS = 3
SEED = 3
BAG_ACTIONS = 11
"""train needs 10 episodes; the first action may be left out if the recorder joined late."""


@pytest.mark.alone
def test_robot_like_streams_are_captioned_like_lockstep_ones(ros_domain: int, tmp_path: Path, test_model: str) -> None:
    """With the segmenter taking joint states, odometry and images in batches (intake_poll_period_s:=0.1, the
    setting docs/OWN_ROBOT.md gives for a robot's streams), at a robot's own rates (x1: a 640x480 camera at 15 Hz is
    14 MB/s of images through one Python process; at x2, under CI's load, the batched segmenter too lost an action
    once, its image stream broken off: a stream_gap, 396ba26; at x1 beside two other test workers, once too, 49470b7:
    so it runs alone, marker `alone`, after the parallel tests).

    (Not with one executor wake-up per message, intake_poll_period_s:=0: under CI's load, three test workers on two
    cores, that segmenter fell behind even at x1, 29 of the 50 joint states a second handled, and lost an action at
    x2. How each mode keeps up with these streams is measured by `make bench-robot-like`, not tested; the
    per-message path is tested on the lockstep topics and on hostile input, tests/test_robustness.py.)"""
    graph = LiveGraph(GraphConfig(actions=ACTIONS, speed_factor=1.0, seed=SEED, model=test_model,
                                  domain_id=ros_domain, log_dir=tmp_path,
                                  parameters={"sim": {"publish_mode": "robot_like", "robot_like.seed": 5},
                                              "segmenter": {"twist_source": "odometry",
                                                            "intake_poll_period_s": 0.1}}))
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
    # (the nodes' warnings in full in the captured output: an assertion message is cut short)
    print("\n".join(line for line in logs.splitlines() if "[WARN]" in line or "[ERROR]" in line))
    print("segmenter diagnostics:", record.diagnostics.get("robocap_segmenter"))
    assert all(o.caption is not None for o in record.outcomes), (got, logs)
    assert sum(o.correct for o in record.outcomes) >= ACTIONS - 1, (got, logs)
    segmenter = record.diagnostics["robocap_segmenter"]
    assert int(segmenter["accepted//robot/odom"]) > 0 and int(segmenter["frames"]) > 0, segmenter
    assert segmenter.get("missing_joints", "") == "", segmenter
    assert float(segmenter["process_cpu_ms_per_frame"]) > 0, segmenter
    # batched, the node takes the 50 Hz streams itself: every one of them is still counted
    assert int(segmenter["accepted//robot/joint_states"]) > 10 * int(segmenter["frames"]), segmenter
    with_closing = [o.latency_after_closing_frame_s for o in record.outcomes]
    assert all(v is not None and v > 0 for v in with_closing), with_closing


def test_a_robot_like_bag_trains_a_bundle_that_captions_robot_like_streams_live(ros_domain: int,
                                                                              tmp_path: Path) -> None:
    """The bag round trip of docs/OWN_ROBOT.md: record the simulator's robot-like topics (JPEG camera), write the
    captions CSV, `train --bag` (a tiny recipe: this checks the path, `make bench-bag-round-trip` the accuracy), then
    run the graph on robot-like streams with the new bundle."""
    env = loopback_environment(ros_domain)
    started, seconds = time.monotonic(), {}
    bag, csv, model = tmp_path / "robot_bag", tmp_path / "captions.csv", tmp_path / "bundle"
    # a 320x240 JPEG camera here (the other test and the benchmarks run 640x480): this test is about the path
    sim_params = {"publish_mode": "robot_like", "robot_like.image_transport": "compressed", "robot_like.seed": 2,
                  "robot_like.image_width": 320, "robot_like.image_height": 240}
    recorder = RunningNode("robocap_data", "record", ["--out", str(bag), "--actions", str(BAG_ACTIONS)], env,
                           tmp_path / "record.log")
    sim = RunningNode("robocap_sim", "node", ros_args({**sim_params, "seed": 21, "num_actions": BAG_ACTIONS,
                                                       "speed_factor": 10.0, "wait_for_subscribers": 1,
                                                       "settle_s": 2.0}), env, tmp_path / "sim.log")
    try:
        recorder.process.wait(timeout=600)
    finally:
        sim_code, record_code = sim.stop(), recorder.stop()
    assert (sim_code, record_code) == (0, 0), node_logs(tmp_path)
    seconds["record"] = time.monotonic() - started
    # the topics as the robot published them: JointState and Odometry at 50 Hz, the camera at 15 Hz
    info = open_bag(bag)
    counts = {t: i.count for t, i in info.topics.items()}
    assert bag_topics.HAND_CAMERA_IMAGE not in counts and bag_topics.BASE_VELOCITY not in counts, counts
    joints, odometry = counts[bag_topics.JOINT_STATES], counts[bag_topics.ODOMETRY]
    assert abs(joints - odometry) <= joints / 100 and joints > 2.5 * counts[bag_topics.HAND_CAMERA_COMPRESSED], counts

    subprocess.run([str(find_executable("robocap_sim", "captions_csv")), "--bag", str(bag), "--out", str(csv),
                    "--captions-per-action", "2"], env=env, check=True, timeout=600)
    rows = csv.read_text().splitlines()[1:]
    seconds["captions_csv"] = time.monotonic() - started - sum(seconds.values())
    assert len(rows) >= 2 * (BAG_ACTIONS - 1), rows  # every action but maybe the first is found, with its truth
    trained = subprocess.run([str(find_executable("robocap_captioner", "train")), "--bag", str(bag), "--captions",
                              str(csv), "--twist-source", "odometry", "--out", str(model), "--variant", "implicit",
                              "--quiet", *TINY_OPTIONS], env=env, capture_output=True, text=True, timeout=900)
    assert trained.returncode == 0, trained.stdout + trained.stderr
    seconds["train"] = time.monotonic() - started - sum(seconds.values())
    layout = json.loads((model / "manifest.json").read_text())["frame_layout"]
    assert layout["twist_source"] == "odometry" and (layout["image_height"], layout["image_width"]) == (120, 160)

    live_logs = tmp_path / "live"
    live_logs.mkdir()
    graph = LiveGraph(GraphConfig(actions=2, speed_factor=8.0, seed=22, model=str(model), domain_id=ros_domain,
                                  log_dir=live_logs,
                                  parameters={"sim": sim_params,
                                              "segmenter": {"twist_source": "odometry",
                                                            "image_transport": "compressed"}}))
    try:
        graph.start_nodes()
        graph.start_sim()
        record = graph.wait()
    finally:
        codes = graph.stop()
    logs = node_logs(live_logs)
    seconds["live"] = time.monotonic() - started - sum(seconds.values())
    print("round trip, wall s:", {k: round(v) for k, v in seconds.items()})
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0}, logs
    assert len(record.outcomes) == 2 and all(o.caption is not None for o in record.outcomes), logs
    assert "twist_source is odometry but the bundle" not in logs  # the bundle knows its data had Odometry
