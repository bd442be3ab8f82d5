"""Fuzzing the running nodes over real rclpy: generated valid, edge-case and malformed messages on every topic
the segmenter and captioner subscribe to. No node dies or stops reporting, every message is counted on /diagnostics
(accepted or rejected), every message that is invalid in itself is counted rejected, and afterwards a real action
from the simulator is still captioned.

Short mode (CI): 200 messages per topic. Long mode:
    ROBOCAP_FUZZ_MESSAGES=10000 ROBOCAP_FUZZ_SEED=1 pytest -q -s tests/test_fuzz_nodes.py
Messages come from a seeded random.Random (hypothesis cannot draw 10,000 messages in one example); the pure
cores are fuzzed with hypothesis in src/*/test/test_fuzz_*.py.
"""

import json
import math
import os
import random
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, String

from robocap_captioner.live_graph import GraphConfig, LiveGraph
from robocap_captioner.model_bundle import load_bundle
from robocap_data.bundle import default_bundle_path
from robocap_data.stream.intake import MAX_ABS_VALUE
from robocap_msgs_py import topics
from robocap_msgs_py.conversions import (
    MessageRejected,
    check_image,
    joint_state_positions,
    twist_to_array,
)
from robocap_msgs_py.diagnostics import MAX_TEXT
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS, SENSOR_PUBLISHER_QOS
from robocap_msgs_py.wire import MAX_ACTION_FRAMES, CaptionDetail, ClosedAction
from robocap_testing.plugin import node_logs

pytestmark = pytest.mark.ros

MODEL = os.environ.get("ROBOCAP_TEST_MODEL", "")
MESSAGES = int(os.environ.get("ROBOCAP_FUZZ_MESSAGES", "200"))
"""Per topic; 200 in `make test` (about 25 s here)."""
SEED = int(os.environ.get("ROBOCAP_FUZZ_SEED", "0"))
BATCH = 10
BATCH_DEADLINE_S = 120.0
"""A batch is counted in about 1 s here (20 s under load); this bounds a stall with a message saying what."""
S = 1_000_000_000
PERIOD = 300_000_000
FLOATS = [0.0, -0.0, 1e-300, -1e300, 1e308, math.nan, math.inf, -math.inf, 0.5, -3.0]


class Fuzzer:
    """Seeded generators of messages, from valid to absurd."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.stamp = 2_000 * S
        self.recent: list[int] = []

    def next_stamp(self) -> int:
        r = self.rng.random()
        if r < 0.55:
            self.stamp += PERIOD
            stamp = self.stamp
        elif r < 0.65 and self.recent:
            stamp = self.rng.choice(self.recent)  # duplicate
        elif r < 0.75:
            stamp = max(self.stamp - self.rng.randint(1, 40) * PERIOD, 1)  # out of order
        elif r < 0.8:
            stamp = 0
        elif r < 0.83:
            stamp = self.rng.randint(1, 2**31 - 1) * S + self.rng.randint(0, S - 1)  # anywhere
        else:
            self.stamp += self.rng.randint(2, 60) * PERIOD  # a gap
            stamp = self.stamp
        self.recent = [*self.recent[-5:], stamp]
        return stamp

    def _float(self) -> float:
        return self.rng.choice(FLOATS) if self.rng.random() < 0.1 else self.rng.uniform(-2, 2)

    def joints(self) -> JointState:
        msg = JointState()
        stamp = self.next_stamp()
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // S, stamp % S
        names = list(JOINT_NAMES)
        r = self.rng.random()
        if r < 0.005:  # huge: its error must still be a capped line on /diagnostics
            names = [f"joint_{i}" for i in range(100_000)]
        elif r < 0.1:
            names = [f"joint_{i}" for i in range(self.rng.randint(0, 12))]
        elif r < 0.15:
            names[self.rng.randrange(9)] = names[0]
        elif r < 0.25:
            self.rng.shuffle(names)
            names += ["extra_joint"]
        msg.name = names
        n = len(names) + (self.rng.choice([-1, 1, 3]) if self.rng.random() < 0.08 else 0)
        msg.position = [self._float() for _ in range(max(n, 0))]
        return msg

    def twist(self) -> Twist:
        msg = Twist()
        values = [self._float() if self.rng.random() < 0.5 else 0.0 for _ in range(6)]
        msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y, msg.angular.z = values
        return msg

    def image(self) -> Image:
        msg = Image()
        # Mostly the stamp of the joint state just sent, so that frames pair up and reach the segmenter's core.
        stamp = self.recent[-1] if self.recent and self.rng.random() < 0.8 else self.next_stamp()
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // S, stamp % S
        rng = self.rng
        ok = rng.random() < 0.6
        msg.encoding = rng.choice(["rgb8", "bgr8"]) if ok else rng.choice(["mono8", "rgba8", "", "rgb16", "rgb8"])
        msg.height = 120 if ok or rng.random() < 0.5 else rng.choice([0, 1, 119, 121, 240])
        msg.width = 160 if ok or rng.random() < 0.5 else rng.choice([0, 1, 159, 161, 320])
        msg.step = msg.width * 3 + (rng.choice([0, 0, 4]) if ok else rng.choice([-1, 0, 8, -480]))
        msg.step = max(msg.step, 0)
        size = msg.step * msg.height + (0 if ok or rng.random() < 0.5 else rng.choice([-1, 1, -1000]))
        msg.data = rng.randbytes(max(min(size, 80_000), 0))
        return msg

    def boundary(self) -> Header:
        stamp = self.next_stamp()
        return Header(stamp=Time(sec=stamp // S, nanosec=stamp % S), frame_id=str(self.rng.randint(-5, 100)))

    def _json_value(self, depth: int = 0) -> Any:
        rng = self.rng
        kind = rng.randrange(8 if depth < 2 else 5)
        if kind == 0:
            return None
        if kind == 1:
            return rng.choice([True, False])
        if kind == 2:
            return rng.choice([0, 1, -1, 2**63, 2**70, -(2**70), rng.randint(-1000, 1000)])
        if kind == 3:
            return rng.choice(FLOATS)
        if kind == 4:
            return "".join(rng.choice("ab{}[]\"\\é\x00 ") for _ in range(rng.randint(0, 6)))
        if kind < 7:
            return [self._json_value(depth + 1) for _ in range(rng.randint(0, 4))]
        return {str(self._json_value(depth + 1)): self._json_value(depth + 1) for _ in range(rng.randint(0, 4))}

    def closed_action(self, sha: str, vocab: int) -> String:
        rng = self.rng
        r = rng.random()
        if r < 0.1:
            return String(data=rng.choice(["", "not json", "[1,2]", "{", "null", '{"a": NaN}', *HOSTILE_JSON]))
        if r < 0.2:
            return String(data=json.dumps(self._json_value()))
        frames = rng.randint(0, 6) if rng.random() > 0.01 else MAX_ACTION_FRAMES + 1  # rarely, beyond the bound
        record: dict[str, Any] = {
            "session": rng.choice([1, 2**64, "x", None]) if rng.random() < 0.1 else 7,
            "action_id": rng.randint(0, 10**6),
            "start_stamp_ns": rng.randint(0, 10**12), "end_stamp_ns": rng.randint(0, 10**12) + 10**12,
            "closed_by": rng.choice(["hold", "boundary", "", "x" * 50]),
            "cluster_ids": [rng.randint(0, 50) for _ in range(frames)],
            "tokens": [rng.choice([rng.randint(0, vocab - 1), vocab, -1, 2**70]) if rng.random() < 0.1
                       else rng.randint(0, vocab - 1) for _ in range(rng.randint(0, 8))],
            "features": [[self._float() if rng.random() < 0.05 else rng.uniform(-3, 3) for _ in range(22)]
                         for _ in range(frames)],
            "encoder_sha256": sha if rng.random() < 0.8 else "0" * 64,
        }
        if rng.random() < 0.1:
            record[rng.choice(sorted(record))] = self._json_value()
        if rng.random() < 0.05:
            record.pop(rng.choice(sorted(record)))
        features = record.get("features")
        if rng.random() < 0.05 and isinstance(features, list) and features and isinstance(features[0], list):
            features[0] = features[0][:21]
        text = json.dumps(record)
        if rng.random() < 0.03 and isinstance(features, list) and features and isinstance(features[0], list) \
                and features[0] and isinstance(features[0][0], float):
            text = text.replace(json.dumps(features[0][0]), "1" + "0" * 400, 1)  # a number beyond float range
        return String(data=text)

    def detail(self) -> String:
        rng = self.rng
        r = rng.random()
        if r < 0.05:
            return String(data=rng.choice(HOSTILE_JSON))
        if r < 0.4:  # a well-formed record, of another session or action
            return CaptionDetail(session=rng.randint(0, 10), action_id=rng.randint(0, 100), start_stamp_ns=1,
                                 end_stamp_ns=2, closed_by="hold", caption="bring the cup", variant="implicit",
                                 beam_size=5, score=-0.1, finished=True, num_frames=3, tokens=(1, 2), attention=None,
                                 caption_ms=1.0).to_msg()
        if r < 0.7:
            return String(data=json.dumps({"session": self._json_value(), "action_id": self._json_value()}))
        return String(data=json.dumps(self._json_value()))


def _invalid_in_itself(topic: str, msg: Any, bundle: Any, sha: str) -> bool:
    """Whether the node must reject this message whatever came before (its content alone is bad)."""
    try:
        if topic == topics.JOINT_STATES:
            # any subset of the model's joints is read (a robot may split them over several messages)
            return bool(max(abs(v) for v in joint_state_positions(msg).values()) > MAX_ABS_VALUE)
        elif topic == topics.BASE_VELOCITY:
            return bool(np.max(np.abs(twist_to_array(msg))) > MAX_ABS_VALUE)
        elif topic == topics.HAND_CAMERA_IMAGE:
            check_image(msg)  # any supported encoding and size (resized when a frame uses it)
        elif topic == topics.CAPTION_DETAIL:
            CaptionDetail.from_msg(msg)
        elif topic == topics.CLOSED_ACTION:
            action = ClosedAction.from_msg(msg)
            if action.encoder_sha256 != sha:
                return True
            try:
                inputs = np.asarray(action.tokens, dtype=np.int64) if bundle.uses_tokens else action.features
                bundle.check_inputs(inputs)
            except (ValueError, OverflowError):
                return True
    except MessageRejected:
        return True
    return False


HOSTILE_JSON = ("[" * 100000, '{"session":' + "9" * 5000 + "}", '{"a":' * 40 + "1" + "}" * 40, '{"x": 1e400}')
"""Texts that ended a node with a traceback before the JSON guard (RecursionError, int digits, overflow)."""
BEST_EFFORT = (topics.JOINT_STATES, topics.BASE_VELOCITY, topics.HAND_CAMERA_IMAGE)
CONTENT_REASONS = ("image_", "joint_", "twist_", "zero_stamp", "json_", "action_", "encoder_mismatch")


def _counts(diag: dict[str, str], topic: str) -> tuple[int, int, int]:
    """(accepted, rejected, rejected for the content of the message alone) on `topic`."""
    topic = topics.resolve(topic)  # the nodes count by the resolved name
    accepted = int(diag.get(f"accepted/{topic}", "0"))
    rejected = content = 0
    for key, value in diag.items():
        if key.startswith(f"rejected/{topic}/"):
            rejected += int(value)
            if key[len(f"rejected/{topic}/"):].startswith(CONTENT_REASONS):
                content += int(value)
    return accepted, rejected, content


def test_fuzzed_messages_on_every_topic_never_break_a_node(ros_domain: int, tmp_path: Path) -> None:
    bundle = load_bundle(MODEL or default_bundle_path())
    sha = str(bundle.manifest["files"]["frame_encoder.safetensors"]["sha256"])
    vocab = bundle.config.token_vocab_size if bundle.uses_tokens else 50
    diag_fast = {"diagnostics_period_s": 0.2, "warn_throttle_s": 5.0}
    # The fuzzed boundary hints leave the segmenter with hints in use and out of sync (the fuzz ends on a clock
    # reset or a gap), and a joiner with hints in use syncs after hold_time_s x boundary_fallback_factor of
    # stillness (3 s x 4), not 3 s: the simulator holds still for longer than that before its one real action.
    sim = {"start_still_s": 14.0}
    graph = LiveGraph(GraphConfig(actions=1, speed_factor=5.0, seed=4, model=MODEL, domain_id=ros_domain,
                                  log_dir=tmp_path, parameters={"segmenter": diag_fast, "captioner": diag_fast,
                                                                "sim": sim}))
    fuzzer = Fuzzer(SEED)
    sent: Counter[str] = Counter()
    invalid: Counter[str] = Counter()
    started = time.monotonic()
    try:
        graph.start_nodes()
        node = graph.node
        pubs = {
            topics.JOINT_STATES: (node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_PUBLISHER_QOS),
                                  fuzzer.joints),
            topics.BASE_VELOCITY: (node.create_publisher(Twist, topics.BASE_VELOCITY, SENSOR_PUBLISHER_QOS),
                                   fuzzer.twist),
            topics.HAND_CAMERA_IMAGE: (node.create_publisher(Image, topics.HAND_CAMERA_IMAGE,
                                                             SENSOR_PUBLISHER_QOS), fuzzer.image),
            topics.ACTION_BOUNDARY: (node.create_publisher(Header, topics.ACTION_BOUNDARY, EVENT_QOS),
                                     fuzzer.boundary),
            topics.CAPTION_DETAIL: (node.create_publisher(String, topics.CAPTION_DETAIL, EVENT_QOS), fuzzer.detail),
            topics.CLOSED_ACTION: (node.create_publisher(String, topics.CLOSED_ACTION, ACTION_QOS),
                                   lambda: fuzzer.closed_action(sha, vocab)),
        }
        deadline = time.monotonic() + 300
        while any(p.get_subscription_count() < 1 for p, _ in pubs.values()):
            assert time.monotonic() < deadline, "the nodes did not subscribe to every topic"
            graph.spin_for(0.1)
        graph.spin_for(1.0)

        def missing() -> dict[str, int]:
            """Per topic, messages sent but not (yet) counted by the node."""
            seg = graph.record.diagnostics.get("robocap_segmenter", {})
            cap = graph.record.diagnostics.get("robocap_captioner", {})
            out = {}
            for topic in pubs:
                if topic == topics.CLOSED_ACTION:
                    acc, rej, _ = _counts(cap, topic)
                    extra = int(seg.get("actions_closed", "0"))  # the segmenter closes actions of fuzzed frames
                elif topic == topics.CAPTION_DETAIL:
                    acc, rej, _ = _counts(seg, topic)
                    extra = int(cap.get("captions", "0"))  # and the captioner captions them
                else:
                    acc, rej, _ = _counts(seg, topic)
                    extra = 0
                out[topic] = sent[topic] + extra - (acc + rej)
            return out

        def report_counts() -> tuple[int, int]:
            """Reports received so far from the segmenter and from the captioner."""
            reports = graph.record.reports
            return reports.get("robocap_segmenter", 0), reports.get("robocap_captioner", 0)

        diagnostics_seen = []
        lost: Counter[str] = Counter()  # lost in transport (best effort)
        for start in range(0, MESSAGES, BATCH):
            for _ in range(min(BATCH, MESSAGES - start)):
                for topic, (pub, make) in pubs.items():
                    msg = make()
                    sent[topic] += 1
                    invalid[topic] += _invalid_in_itself(topic, msg, bundle, sha)
                    pub.publish(msg)
            before = graph.record.diagnostics_received
            # Flow control: every message counted before the next batch. The sensor subscriptions are best effort,
            # so a message may be lost in transport: a count that stays short for 3 s while both nodes keep
            # reporting (each sent 3 reports with unchanged counts, so it is idle, its queues empty) is taken as
            # such a loss (allowed on best-effort topics only, and bounded below). `missing()` is cumulative.
            last, stuck_since, reports_then = missing(), time.monotonic(), report_counts()
            batch_deadline = time.monotonic() + BATCH_DEADLINE_S
            while any(n != lost[t] for t, n in last.items()) or graph.record.diagnostics_received <= before:
                for name in ("segmenter", "captioner"):
                    assert graph.processes[name].poll() is None, f"the {name} died"
                assert time.monotonic() < batch_deadline, (
                    f"batch {start // BATCH}: waited {BATCH_DEADLINE_S:.0f} s for every message to be counted; "
                    f"still missing {last} (lost so far {dict(lost)}), reports {report_counts()} "
                    f"(at the last change {reports_then}); diagnostics {graph.record.diagnostics}")
                graph.spin_for(0.05)
                now = missing()
                if now != last:
                    last, stuck_since, reports_then = now, time.monotonic(), report_counts()
                elif time.monotonic() - stuck_since > 3.0 and all(
                    n - m >= 3 for n, m in zip(report_counts(), reports_then, strict=True)
                ):
                    assert all(n == lost[t] or t in BEST_EFFORT for t, n in now.items()), (
                        f"messages on reliable topics not counted: {now}; diagnostics {graph.record.diagnostics}")
                    assert all(n >= lost[t] for t, n in now.items()), (now, dict(lost), "counted twice?")
                    lost = Counter(now)
            diagnostics_seen.append(graph.record.diagnostics_received)
        fuzz_s = time.monotonic() - started
        seg = graph.record.diagnostics["robocap_segmenter"]
        cap = graph.record.diagnostics["robocap_captioner"]
        for topic in pubs:
            _, rejected, content = _counts(cap if topic == topics.CLOSED_ACTION else seg, topic)
            # Exact unless messages were lost in transport; then off by at most the number lost.
            assert invalid[topic] - lost[topic] <= content <= invalid[topic], (topic, content, invalid[topic], seg)
            if topic == topics.CLOSED_ACTION:
                assert rejected == invalid[topic], (topic, rejected, invalid[topic], cap)
        assert diagnostics_seen == sorted(set(diagnostics_seen))  # diagnostics kept coming
        for name, values in (("segmenter", seg), ("captioner", cap)):
            longest = max(values.values(), key=len)
            assert len(longest) <= MAX_TEXT, f"{name}: a /diagnostics value of {len(longest)} characters"
        assert sum(lost.values()) <= 0.05 * sum(sent.values()), dict(lost)
        print(f"fuzzed {MESSAGES} messages per topic ({sum(sent.values())} in all) in {fuzz_s:.0f} s; "
              f"invalid in themselves {dict(invalid)}; lost in transport (best effort) {dict(lost)}; "
              f"segmenter {seg}; captioner {cap}")

        graph.start_sim()  # a real action afterwards is still captioned
        record = graph.wait()
    finally:
        codes = graph.stop()
    logs = node_logs(tmp_path)
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0}, logs
    assert len(record.outcomes) == 1 and record.outcomes[0].caption is not None, (
        logs + f"\nsegmenter diagnostics after the real action: {record.diagnostics.get('robocap_segmenter')}")
    outcome = record.outcomes[0]
    assert outcome.caption is not None
    print(f"afterwards: {outcome.truth.kind} {outcome.truth.object_name} {outcome.truth.place} -> "
          f"{outcome.caption.caption!r} (grade {outcome.grade})")
    assert outcome.correct, (outcome.truth, outcome.caption)  # the simulated action and the model are seeded
