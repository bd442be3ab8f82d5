"""Two robots captioned side by side in one ROS domain: two simulators and two graphs, namespaces /robot and
/robot2 (`-r __ns:=`), every topic relative. Each robot's captions land on its own `caption` topic, none on the
other's."""

import contextlib
from collections.abc import Callable
from pathlib import Path

import pytest
from std_msgs.msg import String

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_msgs_py import topics
from robocap_msgs_py.qos import EVENT_QOS
from robocap_testing.plugin import node_logs

pytestmark = [pytest.mark.ros]

ACTIONS = 4
ROBOTS = {"/robot": 3, "/robot2": 8}
"""Namespace -> simulator seed (different seeds: different actions on each robot)."""


def texts_appender(texts: list[str]) -> Callable[[String], None]:
    return lambda msg: texts.append(msg.data)


def test_two_robots_in_one_domain_each_get_their_own_captions(ros_domain: int, tmp_path: Path,
                                                               test_model: str) -> None:
    graphs: dict[str, LiveGraph] = {}
    plain: dict[str, list[str]] = {}
    records: dict[str, GraphRecord] = {}
    try:
        for namespace, seed in ROBOTS.items():
            logs = tmp_path / namespace.strip("/")
            logs.mkdir()
            graph = LiveGraph(GraphConfig(actions=ACTIONS, speed_factor=5.0, seed=seed, model=test_model,
                                          domain_id=ros_domain, log_dir=logs, namespace=namespace))
            graphs[namespace] = graph
            texts: list[str] = []
            plain[namespace] = texts
            # the observer is in `namespace` too: the relative name is this robot's caption topic
            graph.node.create_subscription(String, topics.CAPTION, texts_appender(texts), EVENT_QOS)
            graph.start_nodes()
        for graph in graphs.values():
            graph.start_sim()
        # Both observers spin while both simulators run (graph.wait() spins only its own).
        while any(g.processes["sim"].poll() is None for g in graphs.values()):
            for graph in graphs.values():
                graph.spin_for(0.05)
        for namespace, graph in graphs.items():
            records[namespace] = graph.wait()
    finally:
        codes = {}
        for namespace, graph in graphs.items():
            with contextlib.suppress(Exception):
                codes[namespace] = graph.stop()
    logs_text = "\n".join(node_logs(tmp_path / ns.strip("/")) for ns in ROBOTS)
    assert all(c == {"sim": 0, "captioner": 0, "segmenter": 0} for c in codes.values()), (codes, logs_text)
    truths = {ns: [o.truth.slots for o in r.outcomes] for ns, r in records.items()}
    assert truths["/robot"] != truths["/robot2"], "the two robots did the same actions: the test would prove nothing"
    sessions = {ns: records[ns].diagnostics["robocap_segmenter"]["session"] for ns in ROBOTS}
    assert sessions["/robot"] != sessions["/robot2"], sessions  # each observer sees its own robot's segmenter
    for namespace, record in records.items():
        assert [o.truth.index for o in record.outcomes] == list(range(ACTIONS)), (namespace, logs_text)
        captions = [o.caption for o in record.outcomes]
        assert all(c is not None for c in captions), (namespace, logs_text)
        assert record.unmatched_captions == [], (namespace, record.unmatched_captions)
        # every caption detail on this robot's topic came from this robot's segmenter, one per action, in order
        assert [str(c.session) for c in captions if c] == [sessions[namespace]] * ACTIONS
        assert [c.action_id for c in captions if c] == list(range(ACTIONS))
        # the plain caption topic carries exactly this robot's captions, none of the other robot's
        assert plain[namespace] == [c.caption for c in captions if c], (namespace, plain)
        right = sum(o.correct for o in record.outcomes)
        print(f"{namespace}: {right}/{ACTIONS} captions fully right against its own simulator's ground truth")
        assert right >= ACTIONS // 2, [(o.caption.caption if o.caption else None, o.truth.slots)
                                      for o in record.outcomes]
