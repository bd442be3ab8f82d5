"""Running the whole graph (simulator, segmenter, captioner) as three processes on loopback, and scoring it.

Used by `ros2 run robocap_captioner demo` (`make demo`), the latency benchmark and the integration tests, so all
three start and judge the graph the same way: each node is started as `ros2 run` would, the simulator holds
still until the segmenter listens, and every caption is paired with the simulator's ground truth by stamps.
"""

import contextlib
import os
import signal
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String

from robocap_data.language.grading import grade_caption
from robocap_data.stream.frames import Frame, FrameAssembler
from robocap_msgs_py import topics
from robocap_msgs_py.config import ConfigError, attached, setting, validate
from robocap_msgs_py.conversions import (
    MessageRejected,
    image_to_array,
    joint_state_to_array,
    stamp_to_ns,
    twist_to_array,
)
from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS
from robocap_msgs_py.ros2_run import RunningNode, loopback_environment, ros_args
from robocap_msgs_py.wire import ActionRecord, CaptionDetail, ClosedAction, FrameTokens

TOKEN_ARRIVALS_KEPT = 2000
"""Frames whose tokens' arrival the observer remembers (10 min at 0.3 s): enough for any action to be captioned."""


@dataclass(frozen=True)
class GraphConfig:
    """One run of the live graph. The nodes validate what they are given (ranges live in their configs); this
    checks what the harness itself needs."""

    actions: int = setting(10, "Actions the simulator performs, then exits (0 = endless; stop it with stop_sim)",
                           range=(0, None))
    speed_factor: float = setting(5.0, "Simulated seconds per wall second (the simulator's speed_factor)",
                                  range=(0.0, None), open=(True, False))
    seed: int = setting(0, "Simulator seed", range=(0, None))
    model: str = setting("", "Bundle for segmenter and captioner; empty = the shipped default")
    beam_size: int = setting(5, "Beam width of the captioner", range=(1, None))
    use_boundary_topic: bool = setting(True, "The segmenter closes actions on the simulator's boundary hints")
    namespace: str = setting(topics.DEFAULT_NAMESPACE, "Namespace of the three nodes and of the observer: one per "
                                                       "robot (two graphs in one domain need two)")
    domain_id: int = setting(21, "ROS_DOMAIN_ID of the three nodes (discovery stays on loopback)", range=(0, 232))
    log_dir: Path | None = attached(None, "Folder for the nodes' logs (<name>.log); None: not kept")
    record_frames: bool = setting(False, "Also keep every frame the simulator published (reliable subscription) and "
                                         "every action the segmenter closed, to check live against offline")
    startup_timeout_s: float = setting(300.0, "How long a node may take to start (about 3 s on a normal day, 10 s on "
                                              "a slow one): a deadline, not a wait", unit="s", range=(0.0, None),
                                       open=(True, False))
    drain_timeout_s: float = setting(60.0, "After the simulator exits, how long to wait for the last captions",
                                     unit="s", range=(0.0, None))
    parameters: Mapping[str, Mapping[str, object]] = attached(
        help="Extra ROS parameters per node ('sim', 'segmenter', 'captioner'), e.g. for fault tests and soak runs",
        factory=dict)

    def __post_init__(self) -> None:
        validate(self)
        try:
            topics.check_namespace(self.namespace)
        except ValueError as exc:
            raise ConfigError("namespace", str(exc)) from None


@dataclass
class ActionOutcome:
    """One action the simulator performed, and the caption robocap gave it (if any)."""

    truth: ActionRecord
    truth_received_s: float
    caption: CaptionDetail | None = None
    caption_received_s: float | None = None
    closing_frame_received_s: float | None = None
    """When the segmenter's tokens of the caption's last frame came (with hints: the frame that closed the action;
    None if that frame's tokens were not seen)."""

    @property
    def grade(self) -> str | None:
        if self.caption is None:
            return None
        return grade_caption(self.caption.caption, self.truth.slots)

    @property
    def correct(self) -> bool:
        return self.grade == "a"

    @property
    def latency_s(self) -> float | None:
        """Wall time from the action's last frame (its ground truth is published with it) to the caption; negative
        when the caption came first (without executive hints the end-pose model may close an action that ends
        holding still, e.g. a pick-up holding the object up, before the simulator calls it done)."""
        if self.caption_received_s is None:
            return None
        return self.caption_received_s - self.truth_received_s

    @property
    def latency_after_closing_frame_s(self) -> float | None:
        """Wall time from the segmenter's report of the action's last frame (its tokens) to the caption: the
        processing after the frame was formed, which a resampled robot's stream reaches only once a later sample of
        every source arrived."""
        if self.caption_received_s is None or self.closing_frame_received_s is None:
            return None
        return self.caption_received_s - self.closing_frame_received_s


@dataclass
class GraphRecord:
    outcomes: list[ActionOutcome] = field(default_factory=list)
    unmatched_captions: list[CaptionDetail] = field(default_factory=list)
    """Captions whose span overlaps no action performed (at the end of the run: a caption that came before its
    action's ground truth is matched to it when the ground truth comes)."""
    unmatched_received_s: list[float] = field(default_factory=list)
    """When each of unmatched_captions came (monotonic s)."""
    unmatched_closing_s: list[float | None] = field(default_factory=list)
    """When each of unmatched_captions' last frame's tokens came (ActionOutcome.closing_frame_received_s)."""
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    frames: list[Frame] = field(default_factory=list)
    diagnostics_received: int = 0
    """/diagnostics messages received (a node that stops responding stops sending them)."""
    diagnostic_levels: dict[str, int] = field(default_factory=dict)
    """Per node, how many of its reports were not OK (WARN or worse)."""
    reports: dict[str, int] = field(default_factory=dict)
    """Per node, how many reports it sent (a node that is busy or hung sends none)."""
    in_action_frames: int = 0
    """Frames the segmenter reported on its tokens topic while an action was open."""
    closed_actions: dict[int, ClosedAction] = field(default_factory=dict)
    """With record_frames: every action the segmenter closed, by action id (filled in by `wait`; a restarted
    segmenter's ids start again at 0 and replace the old ones)."""
    frame_arrivals: dict[int, float] = field(default_factory=dict)
    """With record_frames: per frame stamp (ns), when the observer had the whole frame (time.monotonic)."""

    def frames_between(self, start_ns: int, end_ns: int) -> list[Frame]:
        """Recorded frames with start_ns <= stamp <= end_ns."""
        return [f for f in self.frames if start_ns <= f.stamp_ns <= end_ns]


class LiveGraph:
    """Starts segmenter and captioner, waits until they listen, then the simulator; records what happens."""

    def __init__(self, config: GraphConfig, on_caption: Callable[[ActionOutcome], None] | None = None) -> None:
        self.config = config
        self.record = GraphRecord()
        self._on_caption = on_caption
        self._env = loopback_environment(config.domain_id)
        self._context = Context()
        rclpy.init(context=self._context, domain_id=config.domain_id)
        self._node = Node("robocap_graph_observer", namespace=config.namespace, context=self._context)
        self._hardware_id = topics.hardware_id(config.namespace)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._node.create_subscription(String, topics.GROUND_TRUTH, self._truth, EVENT_QOS)
        self._node.create_subscription(String, topics.CAPTION_DETAIL, self._caption, EVENT_QOS)
        self._node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._diagnostics, 10)
        self._node.create_subscription(String, topics.TOKENS, self._tokens, 100)
        self._token_arrivals: dict[int, float] = {}
        self.processes: dict[str, RunningNode] = {}
        self.log_paths: dict[str, Path | None] = {}
        self._closed_action_texts: list[str] = []
        if config.record_frames:
            self._assembler = FrameAssembler()
            frame_qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
            # Frames are assembled after the run, in publication order (DDS source timestamps): the executor serves
            # ready subscriptions in creation order, not arrival order, and a Twist (no stamp) goes to the latest
            # joint state, so assembling on arrival gave a busy observer twists shifted by a frame.
            self._sensor_messages: list[tuple[int, int, float, str, Any]] = []
            # (rclpy calls a two-argument callback with the message info; its type hints know only one argument)
            self._node.create_subscription(JointState, topics.JOINT_STATES, self._joints, frame_qos)  # type: ignore[arg-type]
            self._node.create_subscription(Twist, topics.BASE_VELOCITY, self._twist, frame_qos)  # type: ignore[arg-type]
            self._node.create_subscription(Image, topics.HAND_CAMERA_IMAGE, self._image, frame_qos)  # type: ignore[arg-type]
            self._node.create_subscription(String, topics.CLOSED_ACTION, self._closed_action, ACTION_QOS)

    def _closed_action(self, msg: String) -> None:
        # Parsed in wait(): a closed action is some 20 kB of JSON, and while the observer parses it the sensor
        # messages queue up, which can pair a twist with the wrong joint state in the frames recorded here.
        self._closed_action_texts.append(msg.data)

    def _parse_closed_actions(self) -> None:
        for text in self._closed_action_texts:
            with contextlib.suppress(MessageRejected):
                action = ClosedAction.from_msg(String(data=text))
                self.record.closed_actions[action.action_id] = action
        self._closed_action_texts.clear()

    def _keep(self, kind: str, msg: Any, info: Mapping[str, int]) -> None:
        order = len(self._sensor_messages)
        self._sensor_messages.append((int(info["source_timestamp"]), order, time.monotonic(), kind, msg))

    def _joints(self, msg: JointState, info: Mapping[str, int]) -> None:
        self._keep("joints", msg, info)

    def _twist(self, msg: Twist, info: Mapping[str, int]) -> None:
        self._keep("twist", msg, info)

    def _image(self, msg: Image, info: Mapping[str, int]) -> None:
        self._keep("image", msg, info)

    def _assemble_frames(self) -> None:
        """The recorded sensor messages, in publication order, through the frame assembler."""
        for _, _, received, kind, msg in sorted(self._sensor_messages, key=lambda m: (m[0], m[1])):
            frames: list[Frame] = []
            # e.g. stale stamps of a restarted simulator: the observer must not die of them
            with contextlib.suppress(MessageRejected):
                if kind == "joints":
                    frames = self._assembler.add_joints(stamp_to_ns(msg.header.stamp), joint_state_to_array(msg))
                elif kind == "twist":
                    frames = self._assembler.add_twist(twist_to_array(msg))
                else:
                    frames = self._assembler.add_image(stamp_to_ns(msg.header.stamp), image_to_array(msg))
            for frame in frames:
                self.record.frame_arrivals.setdefault(frame.stamp_ns, received)
            self.record.frames += frames
        self._sensor_messages.clear()
        flushed = self._assembler.flush()
        for frame in flushed:
            self.record.frame_arrivals.setdefault(frame.stamp_ns, time.monotonic())
        self.record.frames += flushed

    def _tokens(self, msg: String) -> None:
        with contextlib.suppress(MessageRejected):  # (fault and fuzz tests publish garbage on these topics too)
            tokens = FrameTokens.from_msg(msg)
            self._token_arrivals[tokens.stamp_ns] = time.monotonic()
            while len(self._token_arrivals) > TOKEN_ARRIVALS_KEPT:
                del self._token_arrivals[next(iter(self._token_arrivals))]
            if tokens.in_action:
                self.record.in_action_frames += 1

    def _log(self, name: str) -> Path | None:
        return None if self.config.log_dir is None else self.config.log_dir / f"{name}.log"

    def _truth(self, msg: String) -> None:
        try:
            outcome = ActionOutcome(ActionRecord.from_msg(msg), time.monotonic())
        except MessageRejected:
            return
        self.record.outcomes.append(outcome)
        early = self.record.unmatched_captions

        def overlap(i: int) -> int:
            return outcome.truth.overlap_ns(early[i].start_stamp_ns, early[i].end_stamp_ns)

        waiting = [i for i in range(len(early)) if overlap(i) > 0]
        if waiting:  # its caption came first (see ActionOutcome.latency_s)
            i = max(waiting, key=overlap)
            outcome.caption = early.pop(i)
            outcome.caption_received_s = self.record.unmatched_received_s.pop(i)
            outcome.closing_frame_received_s = self.record.unmatched_closing_s.pop(i)
            if self._on_caption is not None:
                self._on_caption(outcome)

    def _caption(self, msg: String) -> None:
        try:
            detail = CaptionDetail.from_msg(msg)
        except MessageRejected:
            return
        now = time.monotonic()
        closing = self._token_arrivals.get(detail.end_stamp_ns)

        def overlap(o: ActionOutcome) -> int:
            return o.truth.overlap_ns(detail.start_stamp_ns, detail.end_stamp_ns)

        candidates = [o for o in self.record.outcomes if o.caption is None and overlap(o) > 0]
        if not candidates:
            self.record.unmatched_captions.append(detail)
            self.record.unmatched_received_s.append(now)
            self.record.unmatched_closing_s.append(closing)
            return
        outcome = max(candidates, key=overlap)
        outcome.caption, outcome.caption_received_s, outcome.closing_frame_received_s = detail, now, closing
        if self._on_caption is not None:
            self._on_caption(outcome)

    def _diagnostics(self, msg: DiagnosticArray) -> None:
        self.record.diagnostics_received += 1
        for status in msg.status:
            if status.hardware_id != self._hardware_id:
                continue  # another robot's graph in this domain
            self.record.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
            self.record.reports[status.name] = self.record.reports.get(status.name, 0) + 1
            level = status.level if isinstance(status.level, int) else int.from_bytes(status.level, "little")
            if level:
                self.record.diagnostic_levels[status.name] = self.record.diagnostic_levels.get(status.name, 0) + 1

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0.0)))

    def wait_until(self, condition: Callable[[], bool], timeout_s: float, what: str) -> float:
        """Spin until `condition()` holds and return the seconds it took. TimeoutError naming `what` after
        `timeout_s`; RuntimeError as soon as the segmenter or captioner has died (they never exit by themselves)."""
        started = time.monotonic()
        while not condition():
            for name in ("segmenter", "captioner"):
                proc = self.processes.get(name)
                if proc is not None and proc.poll() is not None:
                    raise RuntimeError(f"the {name} exited (code {proc.poll()}) while waiting for {what}")
            if time.monotonic() - started > timeout_s:
                raise TimeoutError(f"waited {timeout_s:.0f} s for {what}")
            self.spin_for(0.1)
        return time.monotonic() - started

    def confirm_delivery(self, publisher: Publisher, probe: Callable[[], object], delivered: Callable[[], bool],
                         what: str, timeout_s: float = 300.0) -> int:
        """Publish `probe()` every 0.25 s until `delivered()`; returns how many probes were sent.

        A best-effort subscriber drops what a publisher sends before the subscriber's own side of discovery has
        matched it, although the publisher already counts the subscription; only a message seen to arrive shows that
        the path is open. Use a probe the node rejects (and counts), so that it changes no state."""
        sent = 0
        started = time.monotonic()
        while not delivered():
            if time.monotonic() - started > timeout_s:
                raise TimeoutError(f"no probe on {publisher.topic_name} reached {what} within {timeout_s:.0f} s")
            publisher.publish(probe())
            sent += 1
            self.spin_for(0.25)
        return sent

    def wait_reports(self, node: str, count: int = 2, timeout_s: float = 300.0) -> None:
        """Wait for `count` more /diagnostics reports from `node` (e.g. "robocap_segmenter"): its counts then include
        every message it had received when the first of them was sent."""
        target = self.record.reports.get(node, 0) + count
        self.wait_until(lambda: self.record.reports.get(node, 0) >= target, timeout_s, f"{count} reports from {node}")

    def captioned_after(self, wall_s: float) -> int:
        """How many actions whose ground truth arrived after `wall_s` (time.monotonic) have their caption."""
        return sum(o.caption is not None and o.truth_received_s > wall_s for o in self.record.outcomes)

    def stop_sim(self) -> GraphRecord:
        """Stop the simulator (SIGINT; the action it was in never finished, so it has no ground truth) and wait for
        the captions of the actions it finished, as `wait` does."""
        self.processes["sim"].stop()
        return self.wait()

    @property
    def node(self) -> Node:
        """The observer node (e.g. to publish test traffic into the graph)."""
        return self._node

    def start_node(self, name: str, overrides: Mapping[str, object] | None = None) -> RunningNode:
        """Start (or restart) one node: "segmenter", "captioner" or "sim", with this graph's parameters
        (and `overrides`, e.g. another seed for a restarted simulator)."""
        model = {"model": self.config.model} if self.config.model else {}
        extra = {**self.config.parameters.get(name, {}), **(overrides or {})}
        if name == "segmenter":
            params = {**model, "use_boundary_topic": self.config.use_boundary_topic, **extra}
            package = "robocap_segmenter"
        elif name == "captioner":
            params = {**model, "beam_size": self.config.beam_size, **extra}
            package = "robocap_captioner"
        elif name == "sim":
            params = {"seed": self.config.seed, "num_actions": self.config.actions,
                      "speed_factor": self.config.speed_factor,
                      "wait_for_subscribers": 2 if self.config.record_frames else 1,
                      # the first action must be captioned too: the sim starts once a captioner listens, if one runs
                      "wait_for_captioner": "captioner" in self.processes, **extra}
            package = "robocap_sim"
        else:
            raise ValueError(f"unknown node '{name}': expected segmenter, captioner or sim")
        generation = sum(1 for p in self.processes if p == name or p.startswith(name + "#"))
        old = self.processes.get(name)
        if old is not None:
            self.processes[f"{name}#{generation}"] = old  # keep the stopped one for its exit code
        log = self._log(name if old is None else f"{name}.{generation}")
        self.processes[name] = RunningNode(package, "node", ros_args(params, self.config.namespace), self._env, log)
        self.log_paths[name] = log
        return self.processes[name]

    def wait_ready(self, name: str, timeout_s: float | None = None) -> float:
        """Wait until the (re)started node logged that it is ready (needs `log_dir`); returns the seconds waited.
        Unlike publisher/subscriber counts this is not fooled by a killed process DDS has not yet noticed."""
        if self.log_paths.get(name) is None:
            raise ValueError("wait_ready needs GraphConfig.log_dir")
        return self.processes[name].wait_ready(self.config.startup_timeout_s if timeout_s is None else timeout_s,
                                               idle=lambda: self.spin_for(0.1))

    def kill(self, name: str, sig: int = signal.SIGKILL, timeout_s: float = 60.0) -> int | None:
        """Send `sig` to a node's process group; for SIGKILL/SIGTERM/SIGINT wait for it to exit (its code)."""
        proc = self.processes[name].process
        if proc.poll() is None:
            os.killpg(proc.pid, sig)
        if sig in (signal.SIGSTOP, signal.SIGCONT):
            return None
        deadline = time.monotonic() + timeout_s
        while proc.poll() is None and time.monotonic() < deadline:
            self.spin_for(0.1)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        return proc.returncode

    def wait_connected(self) -> None:
        """Wait until a segmenter publishes closed actions and a captioner subscribes to them."""
        deadline = time.monotonic() + self.config.startup_timeout_s
        own = 1 if self.config.record_frames else 0  # (the observer's own subscription is counted too)
        while self._node.count_subscribers(topics.CLOSED_ACTION) < 1 + own or self._node.count_publishers(
            topics.CLOSED_ACTION
        ) < 1:
            for name, proc in self.processes.items():
                if name in ("segmenter", "captioner") and proc.poll() is not None:
                    raise RuntimeError(f"the {name} exited during start-up with code {proc.poll()}")
            if time.monotonic() > deadline:
                raise TimeoutError("segmenter and captioner did not come up in time")
            self.spin_for(0.1)

    def start_nodes(self) -> None:
        """Start segmenter and captioner and wait until they are connected to each other."""
        self.start_node("segmenter")
        self.start_node("captioner")
        self.wait_connected()

    def start_sim(self) -> None:
        """Start the simulator; it holds still until the segmenter (and a frame recorder) subscribe."""
        self.start_node("sim")

    def run(self) -> GraphRecord:
        """Start everything, wait for the simulator to finish and the last captions to arrive."""
        self.start_nodes()
        self.start_sim()
        return self.wait()

    def wait(self) -> GraphRecord:
        """Wait for the simulator to finish and the last captions to arrive."""
        sim = self.processes["sim"]
        while sim.poll() is None:
            self.spin_for(0.1)
            for name in ("segmenter", "captioner"):
                if self.processes[name].poll() is not None:
                    raise RuntimeError(f"the {name} died (exit code {self.processes[name].poll()})")
        # Drained: every action captioned, or the segmenter (two reports later, so it has handled the last frames)
        # awaits no caption: what is still uncaptioned was lost, and it has said so.
        reports = self.record.reports.get("robocap_segmenter", 0)
        deadline = time.monotonic() + self.config.drain_timeout_s
        while time.monotonic() < deadline and any(o.caption is None for o in self.record.outcomes):
            segmenter = self.record.diagnostics.get("robocap_segmenter", {})
            if (self.record.reports.get("robocap_segmenter", 0) >= reports + 2
                    and segmenter.get("awaiting_caption") == "0"):
                break
            self.spin_for(0.1)
        self.spin_for(1.5)  # one more diagnostics period
        if self.config.record_frames:
            self._assemble_frames()
            self._parse_closed_actions()
        return self.record

    def stop(self) -> dict[str, int]:
        """Stop every child with SIGINT; their exit codes."""
        codes = {name: proc.stop() for name, proc in reversed(list(self.processes.items()))}
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)
        return codes

    def __enter__(self) -> "LiveGraph":
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
