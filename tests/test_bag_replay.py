"""The real-robot data path as users run it: record a live run into an MCAP bag, replay it into a fresh graph,
turn it into a training set. Real processes over Fast DDS on loopback."""

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_data.bags import io as bag_topics
from robocap_data.bags.ingest import bags_to_dataset
from robocap_data.bags.io import open_bag, write_bag
from robocap_data.dataset import load_dataset
from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, array_to_twist, ns_to_stamp
from robocap_msgs_py.ros2_run import RunningNode, find_executable, loopback_environment, ros_args
from robocap_testing.plugin import node_logs

pytestmark = pytest.mark.ros

MODEL = os.environ.get("ROBOCAP_TEST_MODEL", "")
ACTIONS = 3


def _wait_for_subscribers(graph: LiveGraph, wanted: dict[str, int], timeout_s: float = 300.0) -> None:
    deadline = time.monotonic() + timeout_s
    while any(graph.node.count_subscribers(t) < n for t, n in wanted.items()):
        assert time.monotonic() < deadline, f"subscribers did not appear: {wanted}"
        graph.spin_for(0.1)


def _captions(record: GraphRecord) -> list[tuple[str, tuple[int, ...], int]]:
    """(caption, tokens, number of frames) of each action."""
    out = []
    for o in record.outcomes:
        assert o.caption is not None, f"no caption for {o.truth}"
        frames = o.caption.num_frames
        assert isinstance(frames, int)
        out.append((o.caption.caption, o.caption.tokens, frames))
    return out


def test_replayed_bag_gives_the_live_captions_and_a_training_set(ros_domain: int, tmp_path: Path) -> None:
    bag = tmp_path / "live_bag"
    live_logs, replay_logs = tmp_path / "live", tmp_path / "replay"
    live_logs.mkdir()
    replay_logs.mkdir()
    env = loopback_environment(ros_domain)

    # 1. Live: the recorder and the segmenter both listen before the simulator starts.
    config = GraphConfig(actions=ACTIONS, speed_factor=5.0, seed=11, model=MODEL, domain_id=ros_domain,
                         log_dir=live_logs)
    graph = LiveGraph(config)
    recorder = RunningNode("robocap_sim", "record", ["--out", str(bag), "--actions", str(ACTIONS)], env,
                           live_logs / "record.log")
    try:
        graph.start_nodes()
        _wait_for_subscribers(graph, {bag_topics.JOINT_STATES: 2, bag_topics.HAND_CAMERA_IMAGE: 2,
                                      bag_topics.ACTION_BOUNDARY: 2, bag_topics.GROUND_TRUTH: 2})
        # Like graph.start_sim(), with a longer still start: a publisher starts as soon as it sees a subscriber,
        # and the first best-effort frames can be lost before that subscriber has matched it.
        graph.processes["sim"] = RunningNode("robocap_sim", "node", ros_args(
            {"seed": config.seed, "num_actions": ACTIONS, "speed_factor": config.speed_factor,
             "wait_for_subscribers": 2, "idle_between_actions_s": 4.0}), env, live_logs / "sim.log")
        live = graph.wait()
        recorder.process.wait(timeout=60)
    finally:
        codes = graph.stop()
        codes["record"] = recorder.stop()
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0, "record": 0}, node_logs(live_logs)
    assert [o.truth.index for o in live.outcomes] == list(range(ACTIONS)), node_logs(live_logs)
    live_captions = _captions(live)
    info = open_bag(bag)
    events = (bag_topics.GROUND_TRUTH, bag_topics.ACTION_BOUNDARY)
    assert {t: i.count for t, i in info.topics.items() if t in events} == \
        {bag_topics.GROUND_TRUTH: ACTIONS, bag_topics.ACTION_BOUNDARY: ACTIONS}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary bag left

    # 2. Replay into a fresh segmenter and captioner: the same captions from the same tokens.
    replay_graph = LiveGraph(GraphConfig(actions=ACTIONS, model=MODEL, domain_id=ros_domain, log_dir=replay_logs))
    try:
        replay_graph.start_nodes()
        replay_graph.processes["sim"] = RunningNode(
            "robocap_sim", "replay", ros_args({"bag": str(bag), "wait_for_subscribers": 1}), env,
            replay_logs / "replay.log")
        replayed = replay_graph.wait()
    finally:
        codes = replay_graph.stop()
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0}, node_logs(replay_logs)
    assert [o.truth for o in replayed.outcomes] == [o.truth for o in live.outcomes]
    # Same text; same tokens from the same frames, unless one graph paired a twist with the next frame (see below).
    for (text, tokens, frames), (live_text, live_tokens, live_frames) in zip(_captions(replayed), live_captions,
                                                                            strict=True):
        assert text == live_text and abs(frames - live_frames) <= 1, node_logs(replay_logs)
        assert tokens == live_tokens or frames != live_frames, node_logs(replay_logs)
    assert replayed.unmatched_captions == []

    # 3. The bag as training data: one episode per action found, slots from the bag's ground truth.
    csv = tmp_path / "captions.csv"
    rows = [f"live_bag,auto:{i},auto:{i},{c[0]}" for i, c in enumerate(live_captions)]
    csv.write_text("bag,start,end,caption\n" + "\n".join(rows) + "\n")
    report = bags_to_dataset([str(bag)], csv, tmp_path / "dataset")
    dataset = load_dataset(report.path)
    assert len(dataset) == ACTIONS
    for episode, outcome, caption in zip(dataset.episodes, live.outcomes, live_captions, strict=True):
        assert (episode.ground_truth.kind.value, episode.ground_truth.object_name, episode.ground_truth.place) == \
            (outcome.truth.kind, outcome.truth.object_name, outcome.truth.place)
        # geometry_msgs/Twist has no stamp: a twist that reaches the live segmenter after the next JointState (the
        # node busy, e.g. on a slow CPU) goes to the next frame, and an action can start one frame later than the
        # bag, read in recorded order, says. The captions above come from those frames; the episode is the bag's.
        assert abs(episode.frames - caption[2]) <= 1, (episode.frames, caption[2])
        assert episode.captions == (caption[0],)


def _run_replay(parameters: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    command = [str(find_executable("robocap_sim", "replay")), "--ros-args", *parameters]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=60, check=False)


def test_replay_rejects_bad_bags_with_one_line_and_exit_2(ros_domain: int, tmp_path: Path) -> None:
    env = loopback_environment(ros_domain)
    t0 = 1_700_000_000_000_000_000
    stamp = ns_to_stamp(t0)
    pixels = np.zeros((120, 160, 3), dtype=np.uint8)
    no_image = write_bag(tmp_path / "no_image", [
        (bag_topics.JOINT_STATES, t0, array_to_joint_state(np.zeros(9), stamp)),
        (bag_topics.BASE_VELOCITY, t0 + 1, array_to_twist(np.zeros(3)))])
    foreign = write_bag(tmp_path / "foreign", [
        ("/hsr/joint_states", t0, array_to_joint_state(np.zeros(9), stamp, [f"j{i}" for i in range(9)])),
        (bag_topics.BASE_VELOCITY, t0 + 1, array_to_twist(np.zeros(3))),
        (bag_topics.HAND_CAMERA_IMAGE, t0 + 2, array_to_image(pixels, stamp, "cam"))])
    cases = [
        ([f"bag:={tmp_path / 'nothing'}"], "does not exist"),
        ([f"bag:={no_image}"], "no topic for camera (/robot/hand_camera/image_raw or"),
        ([f"bag:={foreign}"], "no topic for joint states (/robot/joint_states)"),
        ([f"bag:={foreign}", "-p", 'topic_map:=["/hsr/joint_states:=/robot/joint_states"]'], "model joints"),
        ([f"bag:={foreign}", "-p", "rate:=0.0"], "rate"),
    ]
    for parameters, expected in cases:
        result = _run_replay(["-p", *parameters], env)
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert result.returncode == 2, (parameters, result.stderr)
        assert len(lines) == 1 and expected in lines[0] and "Traceback" not in result.stderr, (parameters, lines)
    # With the joints mapped, the same bag plays through.
    joint_map = json.dumps([f"j{i}:={n}" for i, n in enumerate(
        ("torso_lift_joint", "arm_lift_joint", "arm_flex_joint", "arm_roll_joint", "wrist_flex_joint",
         "wrist_roll_joint", "head_pan_joint", "head_tilt_joint", "hand_motor_joint"))])
    result = _run_replay(["-p", f"bag:={foreign}", "-p", 'topic_map:=["/hsr/joint_states:=/robot/joint_states"]',
                          "-p", f"joint_map:={joint_map}", "-p", "linger_s:=0.0"], env)
    assert result.returncode == 0, result.stderr
