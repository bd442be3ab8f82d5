"""ROS 2 node: turns the robot's JointState, Twist or Odometry, and Image or CompressedImage streams into tokens and
closed actions.

Frames are formed every period of message time (robocap_data.stream.intake, the same path bag_to_dataset reads a bag
through), embedded and quantised by the bundle's frame encoder, chunked by BPE, and closed into actions by stillness
or an executive's boundary hint (robocap_data.stream.boundaries). Every rejected message is counted and reported on
/diagnostics, and so is every action lost to a fault: joined mid-action (restarted segmenter), a gap or clock reset
in the stream (restarted simulator), or closed but never captioned (no captioner listening); a stalled sensor stream
is reported too.
"""

import dataclasses
import heapq
import sys
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar, cast

import cv2
import numpy as np
import numpy.typing as npt
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from sensor_msgs.msg import CompressedImage, Image, JointState
from std_msgs.msg import Header, String

from robocap_data.bundle import BundleError, default_bundle_path, open_bundle
from robocap_data.stream.boundaries import ActionSegment, ActionSegmenter, BoundaryConfig
from robocap_data.stream.end_pose import SECTION as END_POSE_SECTION
from robocap_data.stream.end_pose import EndPoseModel
from robocap_data.stream.frames import AssemblyConfig, Frame
from robocap_data.stream.intake import SensorIntake
from robocap_data.stream.resample import ResampleConfig
from robocap_msgs_py import topics
from robocap_msgs_py.config import group, setting, to_dict, validate
from robocap_msgs_py.conversions import MessageRejected, stamp_to_ns
from robocap_msgs_py.diagnostics import RejectionCounter, cap, diagnostic_array
from robocap_msgs_py.node_main import keep_freed_pages, run_node
from robocap_msgs_py.parameters import LiveParameters
from robocap_msgs_py.qos import ACTION_QOS, EVENT_LISTENER_QOS, SENSOR_QOS, sensor_qos
from robocap_msgs_py.serialized import (
    JointStateReader,
    JointStateRecord,
    read_compressed_image,
    read_image,
    read_odometry,
    read_twist,
)
from robocap_msgs_py.wire import CaptionDetail, ClosedAction, FrameTokens
from robocap_segmenter.frame_encoder import FRAME_ENCODER_FILE, FrameEncoder

MsgT = TypeVar("MsgT")


@dataclass(frozen=True)
class SegmenterNodeConfig:
    """The segmenter node's parameters: what the node adds around the cores, and the cores' configs (flattened:
    their parameters keep their plain names, `hold_time_s`, `reorder_window_s`). The boundary thresholds are
    live (`ros2 param set`), the rest start-up only."""

    model: str = setting("", "Model bundle directory; empty = the default bundle shipped with robocap_captioner; "
                             "give the captioner the same one")
    use_boundary_topic: bool = setting(True, "Close actions on the executive's boundary hints "
                                             "(/robot/executive/action_done) when they are published")
    diagnostics_period_s: float = setting(1.0, "Period of /diagnostics reports", unit="s", range=(0.05, 60.0))
    warn_throttle_s: float = setting(5.0, "Least time between two warnings about rejected messages", unit="s",
                                     range=(0.0, 3600.0))
    stall_timeout_s: float = setting(2.0, "No frame for this long (wall time) while frames were flowing: the sensor "
                                          "stream is reported stalled", unit="s", range=(0.0, 3600.0),
                                     open=(True, False))
    intake_poll_period_s: float = setting(
        0.0, "0: every joint state, base velocity and image is handled as it arrives (one executor wake-up each). "
             "> 0: they are queued (intake_queue_depth; images: 50) and taken by the node's intake thread every this "
             "many seconds (wall time) and before each boundary hint, in one batch handled in publication order: no "
             "executor wake-up (about 1 ms of CPU each in Python) per message, and a frame is formed up to one period "
             "later; the thread publishes /diagnostics too", unit="s", range=(0.0, 1.0))
    intake_queue_depth: int = setting(200, "With intake_poll_period_s > 0: joint states (and base velocities) queued "
                                           "between two batches; more are dropped by DDS, oldest first",
                                      range=(1, 10000))
    caption_timeout_s: float = setting(15.0, "A closed action with no caption detail this long (wall time) after it "
                                             "was published is reported lost", unit="s", range=(0.0, 3600.0),
                                       open=(True, False))
    assembly: AssemblyConfig = group(AssemblyConfig, "Pairing joint states, twists and images into frames",
                                     flatten=True)
    resample: ResampleConfig = group(ResampleConfig, "Forming a frame every period from the robot's streams "
                                                     "(joints by name, any camera, Twist or Odometry)", flatten=True)
    boundary: BoundaryConfig = group(BoundaryConfig, "Closing actions by stillness or boundary hints",
                                     flatten=True)

    def __post_init__(self) -> None:
        validate(self)


_NO_IMAGE = np.zeros((0, 0, 3), dtype=np.uint8)
INTAKE_THREAD = "intake_thread"
"""Where errors of the intake thread's batches are counted (/diagnostics rejected/intake_thread/callback_error)."""
JOINT_RATE_HINT_HZ = 20.0
"""Joint states faster than this, handled one wake-up each, get a hint to set intake_poll_period_s."""


class _TakenByTheNode(CallbackGroup):
    """Subscriptions the executor never waits on: the node takes their queued messages itself, in batches
    (SegmenterNode._take_polled)."""

    def can_execute(self, entity: object) -> bool:
        return False

    def beginning_execution(self, entity: object) -> bool:
        return False

    def ending_execution(self, entity: object) -> None:
        pass


def _source_timestamp(info: Any) -> int | None:
    """The DDS source timestamp (ns) of a message info from rclpy, or None if it has none."""
    try:
        value = int(info["source_timestamp"])
    except (TypeError, KeyError, ValueError):
        return None
    return value if value > 0 else None


class SegmenterNode(Node):
    def __init__(self) -> None:
        super().__init__("robocap_segmenter", namespace=topics.DEFAULT_NAMESPACE)
        # Everything below is touched by the executor's callbacks and, with intake_poll_period_s, by the intake
        # thread: one of them at a time.
        self._lock = threading.RLock()
        self._stop_intake = threading.Event()
        self._intake_thread: threading.Thread | None = None
        self._live = LiveParameters.declare(self, SegmenterNodeConfig(), self._reconfigure)
        self.config = self._live.config
        assembly, boundary = self.config.assembly, self.config.boundary
        bundle_path = self.config.model or str(default_bundle_path())
        bundle = open_bundle(bundle_path, {"variant": str})
        self.encoder: FrameEncoder = FrameEncoder.from_bundle(bundle)
        self.layout = bundle.layout
        self._intake = SensorIntake(self.layout, self.config.resample, assembly)
        self._rename = self._intake.rename
        self._missing_joints: tuple[str, ...] = ()
        self._encoder_sha256 = bundle.sha256(FRAME_ENCODER_FILE)
        self._assembler = self._intake.resampler
        self.end_model = _end_model(bundle_path, bundle.manifest.get(END_POSE_SECTION), len(self.layout.joint_names))
        self._segmenter = ActionSegmenter(boundary, self.end_model)
        self._session = time.time_ns()
        self._source_ns: int | None = None
        self._next_action_id = 0
        self._frame_codes: dict[int, tuple[npt.NDArray[np.float32], int]] = {}
        self._live_bpe = self.encoder.incremental()
        self._counter = RejectionCounter()
        self._frames = 0
        self._frame_cpu_s = 0.0
        self._process_cpu_start: float | None = None
        self._joint_messages = 0
        self._joint_rate_since: tuple[float, int] | None = None  # (wall s, joint states) of the last rate check
        self._rate_hint_given = False
        self._lost_reported: Counter[str] = Counter()
        self._awaiting_caption: dict[int, float] = {}
        self._uncaptioned = 0
        self._last_frame_wall: float | None = None
        self._stalled = False
        self._stalls = 0

        self._tokens_pub = self.create_publisher(String, topics.TOKENS, 100)
        self._action_pub = self.create_publisher(String, topics.CLOSED_ACTION, ACTION_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        topic = self.resolve_topic_name  # counters and warnings name the resolved topic (/robot/joint_states)
        resample = self.config.resample
        # High-rate streams: with intake_poll_period_s, taken in batches (see _take_polled), not one wake-up each.
        polled = self.config.intake_poll_period_s > 0
        high_rate_qos = sensor_qos(self.config.intake_queue_depth) if polled else SENSOR_QOS
        high_rate_group = _TakenByTheNode() if polled else None
        self._polled: list[tuple[Subscription, Callable[..., None]]] = []

        # Sensor streams are taken raw (serialized) and read by robocap_msgs_py.serialized: rclpy's conversion
        # into Python messages cost more than everything the segmenter does with them.
        self._joint_reader = JointStateReader()

        def high_rate(msg_type: Any, name: str, handler: Callable[[Any], list[Frame]],
                      qos: QoSProfile = high_rate_qos) -> None:
            callback, handle = self._guarded(topic(name), handler)
            sub = self.create_subscription(msg_type, name, callback, qos, callback_group=high_rate_group, raw=True)
            if polled:
                self._polled.append((sub, handle))

        high_rate(JointState, topics.JOINT_STATES, self._on_joints)
        if resample.twist_source != self.layout.twist_source:
            self.get_logger().warning(
                f"twist_source is {resample.twist_source} but the bundle was trained on base velocity from "
                f"{self.layout.twist_source} (its manifest's frame_layout): commanded and observed velocities "
                "differ (lag, noise), so captions may be less right; train on this robot's own topics to match")
        if resample.twist_source == "odometry":
            high_rate(Odometry, topics.ODOMETRY, self._on_odometry)
        else:
            high_rate(Twist, topics.BASE_VELOCITY, self._on_twist)
        # (the camera too: with a period set, the streams wake no executor, only the intake thread takes them; the
        # image queue keeps SENSOR_QOS's depth, since a deep queue of 640x480 images would hold hundreds of MB)
        if resample.image_transport == "compressed":
            high_rate(CompressedImage, topics.HAND_CAMERA_COMPRESSED, self._on_compressed, SENSOR_QOS)
        else:
            high_rate(Image, topics.HAND_CAMERA_IMAGE, self._on_image, SENSOR_QOS)
        if self.config.use_boundary_topic:
            self.create_subscription(Header, topics.ACTION_BOUNDARY,
                                     self._after_polled(self._guard(topic(topics.ACTION_BOUNDARY), self._on_boundary)),
                                     EVENT_LISTENER_QOS)
        self.create_subscription(String, topics.CAPTION_DETAIL,
                                 self._guard(topic(topics.CAPTION_DETAIL), self._on_caption_detail), EVENT_LISTENER_QOS)
        if not polled:
            self.create_timer(self.config.diagnostics_period_s, self._locked(self._publish_diagnostics))
        else:  # (the intake thread publishes the diagnostics too: see _intake_loop)
            self._intake_thread = threading.Thread(target=self._intake_loop, name="robocap_intake", daemon=True)
            self._intake_thread.start()
        self.get_logger().info(
            f"segmenter ready: bundle {bundle_path} ({bundle.manifest['variant']}), k={self.encoder.k}, "
            f"{self.encoder.vocab_size} tokens, hold {boundary.hold_time_s} s, "
            + (f"end-pose model ({boundary.end_pose_frames} still frames)" if self.end_model is not None
               else "no end-pose model (stillness only)")
        )

    @property
    def frames_formed(self) -> int:
        """Frames formed (and encoded) so far."""
        return self._frames

    def _reconfigure(self, config: SegmenterNodeConfig) -> None:
        """A live parameter change was accepted (LiveParameters validated it): the next frame uses it."""
        with self._lock:
            self.config = config
            self._segmenter.reconfigure(config.boundary)
        self.get_logger().info(f"boundary thresholds now: {to_dict(config.boundary)}")

    # --- message intake -------------------------------------------------------------------------------------

    def _guard(self, topic: str, handler: Callable[[MsgT], list[Frame]]) -> Callable[[MsgT], None]:
        """The subscription callback of `_guarded`."""
        return self._guarded(topic, handler)[0]

    def _guarded(self, topic: str, handler: Callable[[MsgT], list[Frame]]
                 ) -> tuple[Callable[[MsgT], None], Callable[[MsgT, int | None], None]]:
        """Wraps a handler: rejected messages are counted and warned about (throttled), never fatal; so is an
        exception no check foresaw (counted as callback_error, logged with its traceback). Two forms: the
        subscription callback (message, message info), which takes the lock (rclpy passes the info to a
        two-argument callback); and (message, DDS source timestamp) for the intake thread's batches, which already
        hold the lock. `_source_ns` is the message's publication time while the handler runs."""

        def callback(msg: MsgT, info: Any) -> None:
            with self._lock:
                handle(msg, _source_timestamp(info))

        def handle(msg: MsgT, source_ns: int | None) -> None:
            resets = self._assembler.clock_resets
            try:
                self._source_ns = source_ns
                frames = handler(msg)
            except MessageRejected as exc:
                self._counter.reject(topic, exc.reason, exc.detail)
                self.get_logger().warning(
                    f"rejected a message on {topic}: {cap(str(exc))}",
                    throttle_duration_sec=self.config.warn_throttle_s)
                return
            except Exception as exc:  # never fatal: anyone on the graph could send what triggers it
                self._callback_error(topic, exc)
                return
            finally:
                if self._assembler.clock_resets != resets:
                    self._on_clock_reset()
            self._counter.accept(topic)
            if self._assembler.image_errors:  # an image a tick would have used could not be decoded
                self.get_logger().warning(f"a frame was held back: its image was refused: "
                                          f"{cap(str(self._assembler.image_errors[-1]))}",
                                          throttle_duration_sec=self.config.warn_throttle_s)
                self._assembler.image_errors.clear()
            for frame in frames:
                try:
                    self._on_frame(frame)
                except Exception as exc:
                    self._callback_error(topic, exc)

        # rclpy calls a two-argument callback with (message, message info); its type hints know only one argument
        return cast("Callable[[MsgT], None]", callback), handle

    def _after_polled(self, callback: Callable[[MsgT], None]) -> Callable[[MsgT], None]:
        """`callback`, run after the queued high-rate messages were taken (a boundary hint may decide a frame that
        needs the messages published just before it)."""
        if not self._polled:
            return callback

        two_arguments = cast("Callable[[MsgT, Any], None]", callback)  # (see _guard)

        def after(msg: MsgT, info: Any) -> None:
            with self._lock:
                self._take_batch()
                two_arguments(msg, info)

        return cast("Callable[[MsgT], None]", after)

    def _locked(self, callback: Callable[[], None]) -> Callable[[], None]:
        def locked() -> None:
            with self._lock:
                callback()

        return locked

    def _intake_loop(self) -> None:
        """The intake thread (intake_poll_period_s > 0): the queued sensor messages taken every period of wall time,
        and /diagnostics published every diagnostics_period_s. (An rclpy timer would wake the executor for either:
        about 1 ms of CPU a wake-up here, a fifth of the node's CPU on a robot's streams for the batches; this
        thread's wait costs next to nothing.)"""
        period, diagnostics_period = self.config.intake_poll_period_s, self.config.diagnostics_period_s
        deadline = diagnostics_due = time.monotonic()
        while True:
            # After a batch longer than the period, a short pause all the same: the executor's callbacks get the
            # lock too.
            deadline = max(deadline + period, time.monotonic() + period / 10)
            while (now := time.monotonic()) >= diagnostics_due or diagnostics_due < deadline:
                if now >= diagnostics_due:
                    with self._lock:
                        self._publish_diagnostics_safely()
                    # (from after publishing, which may have waited for the lock: never two reports back to back)
                    diagnostics_due = max(diagnostics_due + diagnostics_period,
                                          time.monotonic() + diagnostics_period / 10)
                elif self._stop_intake.wait(diagnostics_due - now):
                    return
            if self._stop_intake.wait(max(0.0, deadline - time.monotonic())):
                return
            with self._lock:
                if not self._take_batch():
                    return

    def _publish_diagnostics_safely(self) -> None:
        """_publish_diagnostics from the intake thread: an error is counted (rejected/intake_thread/callback_error)
        and logged, and the thread goes on taking batches."""
        try:
            self._publish_diagnostics()
        except Exception as exc:
            if self.context.ok():
                self._callback_error(INTAKE_THREAD, exc)

    def _take_batch(self) -> bool:
        """_take_polled, never fatal: an error is counted and logged (the next batch goes on). False once the
        node is shutting down."""
        try:
            return self._take_polled() and self.context.ok()
        except Exception as exc:
            if not self.context.ok():
                return False
            self._callback_error(INTAKE_THREAD, exc)
            return True

    def destroy_node(self) -> None:
        """Stops the intake thread (if any) before the subscriptions it takes from go."""
        self._stop_intake.set()
        if self._intake_thread is not None and self._intake_thread is not threading.current_thread():
            self._intake_thread.join(timeout=5.0)
            if self._intake_thread.is_alive():
                self.get_logger().warning("the intake thread is still in a batch after 5 s; shutting down anyway")
        super().destroy_node()

    def _take_polled(self) -> bool:
        """Every queued message of the polled subscriptions, handled as one wake-up per message would have handled
        them: the sources interleaved by publication time (DDS source timestamps), each in its own arrival order.
        A tick's frame then waits for the camera's image as it does then, rather than timing out behind a batch of
        later joint states. False once the subscriptions are gone (shutting down)."""
        queues: list[list[tuple[int, int, int | None, Callable[..., None], object]]] = []
        for rank, (sub, handle) in enumerate(self._polled):
            queue: list[tuple[int, int, int | None, Callable[..., None], object]] = []
            for _ in range(max(sub.qos_profile.depth, 1)):
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:  # destroyed while shutting down
                    return False
                if taken is None:
                    break
                source_ns = _source_timestamp(taken[1])
                queue.append((source_ns or 0, rank, source_ns, handle, taken[0]))
            queues.append(queue)
        # (merged by (timestamp, queue): ties as the key-only merge broke them. Merging keeps each queue's order even
        # where its timestamps go back: another host's clock, a restart)
        for _, _, source_ns, handle, msg in heapq.merge(*queues):
            if self._stop_intake.is_set():  # (shutting down: the rest of the batch would only fail to publish)
                return False
            handle(msg, source_ns)
        return True

    def _callback_error(self, topic: str, exc: Exception) -> None:
        if not self.context.ok():  # shutting down (Ctrl-C while a batch publishes): not an error of the node
            return
        self._counter.reject(topic, "callback_error", f"{type(exc).__name__}: {exc}")
        self.get_logger().error(
            f"error while handling a message on {topic} (counted, the node goes on): "
            f"{cap(''.join(traceback.format_exception(exc)), 2000)}",
                throttle_duration_sec=self.config.warn_throttle_s)

    def _on_joints(self, data: bytes) -> list[Frame]:
        msg = self._joint_reader.read(data)
        frames = self._intake.joint_state(msg, self._source_ns)
        self._joint_messages += 1
        self._check_joint_coverage(msg)
        return frames

    def _check_joint_coverage(self, msg: JointState | JointStateRecord) -> None:
        """One error line when the robot's joint states turn out never to name a model joint (no frame can be
        formed without it), one info line when they do after all."""
        missing = self._assembler.missing_joints()
        if missing == self._missing_joints:
            return
        self._missing_joints = missing
        if not missing:
            self.get_logger().info("the robot's joint states now name every model joint")
            return
        others = sorted({n for n in msg.name[:200] if self._rename.get(n, n) not in self.layout.joint_names})
        self.get_logger().error(
            f"the robot's joint states never name the model joint(s) {list(missing)} "
            f"({self.config.resample.missing_joint_after_s:g} s of joint states so far): no frame can be formed; "
            f"if the robot calls it otherwise, rename it with -p joint_map:='[\"ITS_NAME:={missing[0]}\"]'"
            + (f" (its other joints: {cap(str(others[:12]), 300)})" if others else ""))

    def _on_twist(self, data: bytes) -> list[Frame]:
        # placed by its DDS source timestamp: the executor may hand it over after the next joint state
        return self._intake.twist(read_twist(data), self._source_ns)

    def _on_odometry(self, data: bytes) -> list[Frame]:
        return self._intake.odometry(read_odometry(data))

    def _on_image(self, data: bytes) -> list[Frame]:
        return self._intake.image(read_image(data))

    def _on_compressed(self, data: bytes) -> list[Frame]:
        return self._intake.compressed_image(read_compressed_image(data))

    def _on_boundary(self, msg: Header) -> list[Frame]:
        for segment in self._segmenter.boundary(stamp_to_ns(msg.stamp), msg.frame_id):
            self._publish_action(segment)
        self._report_lost()
        return []

    def _on_caption_detail(self, msg: String) -> list[Frame]:
        detail = CaptionDetail.from_msg(msg)
        if detail.session == self._session:
            self._awaiting_caption.pop(detail.action_id, None)
        return []

    def _on_clock_reset(self) -> None:
        """The publisher's clock went back (it restarted): the open action cannot be completed."""
        self._segmenter.abandon("clock_reset")
        self._frame_codes.clear()
        self._live_bpe.reset()
        self.get_logger().warning("sensor stamps jumped back: the publisher restarted; re-synchronising")
        self._report_lost()

    def _report_lost(self) -> None:
        for reason, count in self._segmenter.lost.items():
            if count > self._lost_reported[reason]:
                self.get_logger().warning(
                    f"an action was lost ({reason}): "
                    + {"partial_start": "the stream was joined in the middle of it",
                       "stream_gap": "the sensor stream broke off in the middle of it",
                       "clock_reset": "the sensor clock was reset in the middle of it"}.get(reason, reason)
                )
                self._lost_reported[reason] = count

    # --- frames and actions ---------------------------------------------------------------------------------

    def _on_frame(self, frame: Frame) -> None:
        self._last_frame_wall = time.monotonic()
        if self._stalled:
            self._stalled = False
            self.get_logger().info("sensor stream resumed")
        if self._process_cpu_start is None:
            self._process_cpu_start = time.process_time()
        started = time.thread_time()
        features = self.encoder.features(frame.joints[None], frame.twist[None], frame.image[None])
        cluster = int(self.encoder.cluster_ids(features)[0])
        self._frame_codes[frame.stamp_ns] = (features[0], cluster)
        was_open = self._segmenter.in_action
        # The boundary logic needs joints and twist only: an open action does not keep a copy of every image.
        segments = self._segmenter.push(dataclasses.replace(frame, image=_NO_IMAGE))
        if self._segmenter.in_action and not was_open:
            self._live_bpe.reset()
        live_tokens = self._live_bpe.push(cluster) if self._segmenter.in_action else []
        self._frame_cpu_s += time.thread_time() - started
        self._frames += 1
        self._tokens_pub.publish(FrameTokens(frame.stamp_ns, cluster, self._segmenter.in_action, self._next_action_id,
                                             tuple(live_tokens)).to_msg())
        for segment in segments:
            self._publish_action(segment)
        self._report_lost()

    def _publish_action(self, segment: ActionSegment) -> None:
        codes = [self._frame_codes[f.stamp_ns] for f in segment.frames]
        cluster_ids = [c for _, c in codes]
        action = ClosedAction(
            session=self._session,
            action_id=self._next_action_id,
            start_stamp_ns=segment.start_stamp_ns,
            end_stamp_ns=segment.end_stamp_ns,
            closed_by=segment.closed_by,
            cluster_ids=tuple(cluster_ids),
            tokens=tuple(self.encoder.tokens(cluster_ids)),
            features=np.stack([f for f, _ in codes]).astype(np.float32),
            encoder_sha256=self._encoder_sha256,
        )
        self._action_pub.publish(action.to_msg())
        self._awaiting_caption[action.action_id] = time.monotonic()
        self._next_action_id += 1
        self._live_bpe.reset()
        # Codes of frames before the end of this action are no longer needed.
        for stamp in [s for s in self._frame_codes if s <= segment.end_stamp_ns]:
            del self._frame_codes[stamp]
        self.get_logger().info(
            f"action {action.action_id} closed by {segment.closed_by}: {len(cluster_ids)} frames, "
            f"{len(action.tokens)} tokens"
        )

    def _check_joint_rate(self, now: float) -> None:
        """Once: a hint to batch the intake when joint states come fast and each one wakes the executor."""
        if self._polled or self._rate_hint_given:
            return
        if self._joint_rate_since is not None and now - self._joint_rate_since[0] >= 5.0:
            rate = (self._joint_messages - self._joint_rate_since[1]) / (now - self._joint_rate_since[0])
            if rate > JOINT_RATE_HINT_HZ:
                self._rate_hint_given = True
                self.get_logger().warning(
                    f"joint states arrive at {rate:.0f} Hz and each wakes the executor (about 1 ms of CPU each): "
                    "-p intake_poll_period_s:=0.1 takes them in batches (docs/OWN_ROBOT.md)")
        if self._joint_rate_since is None or now - self._joint_rate_since[0] >= 5.0:
            self._joint_rate_since = (now, self._joint_messages)

    def _check_health(self) -> None:
        now = time.monotonic()
        self._check_joint_rate(now)
        if (self._last_frame_wall is not None and not self._stalled
                and now - self._last_frame_wall > self.config.stall_timeout_s):
            self._stalled = True
            self._stalls += 1
            self.get_logger().warning(f"no sensor frame for {self.config.stall_timeout_s} s: stream stalled")
        for action_id, published in list(self._awaiting_caption.items()):
            if now - published > self.config.caption_timeout_s:
                del self._awaiting_caption[action_id]
                self._uncaptioned += 1
                self.get_logger().warning(
                    f"action {action_id} was not captioned within {self.config.caption_timeout_s} s: lost"
                )

    def _publish_diagnostics(self) -> None:
        self._check_health()
        extra = {
            "frames": str(self._frames),
            "actions_closed": str(self._next_action_id),
            "mean_cpu_ms_per_frame": f"{1000 * self._frame_cpu_s / max(self._frames, 1):.3f}",
            # the whole process since the first frame (executor, message conversion, intake, encoder, publishing)
            "process_cpu_ms_per_frame": "" if self._process_cpu_start is None else
            f"{1000 * (time.process_time() - self._process_cpu_start) / max(self._frames - 1, 1):.3f}",
            "ignored_boundaries": str(self._segmenter.ignored_boundaries),
            **{f"ignored_boundaries/{k}": str(v) for k, v in sorted(self._segmenter.ignored.items())},
            "session": str(self._session),
            "end_pose_model": str(self.end_model is not None).lower(),
            "synced": str(self._segmenter.synced).lower(),
            "clock_resets": str(self._assembler.clock_resets),
            "stream_stalled": str(self._stalled).lower(),
            "stream_stalls": str(self._stalls),
            "uncaptioned_actions": str(self._uncaptioned),
            "awaiting_caption": str(len(self._awaiting_caption)),
            "missing_joints": ",".join(self._missing_joints),
        }
        extra.update({f"lost_actions/{k}": str(v) for k, v in sorted(self._segmenter.lost.items())})
        extra.update({f"dropped_frames/{k}": str(v) for k, v in sorted(self._assembler.dropped.items())})
        status = self._counter.to_status("robocap_segmenter", topics.hardware_id(self.get_namespace()), extra)
        faults = sum(self._segmenter.lost.values()) + self._uncaptioned + self._assembler.clock_resets
        if self._missing_joints:
            status.level = DiagnosticStatus.ERROR
            status.message += f"; the robot never names model joint(s) {', '.join(self._missing_joints)}"
        elif self._stalled or faults:
            status.level = DiagnosticStatus.WARN
            status.message += (f"; {faults} stream faults (lost actions, clock resets)"
                               + ("; sensor stream stalled" if self._stalled else ""))
        self._diag_pub.publish(diagnostic_array(self.get_clock().now().to_msg(), [status]))
        # Keep the frame-code cache bounded while no action is open.
        if not self._segmenter.in_action and len(self._frame_codes) > 64:
            for stamp in sorted(self._frame_codes)[:-64]:
                del self._frame_codes[stamp]


def _end_model(bundle_path: str, section: object, joints: int) -> EndPoseModel | None:
    """The bundle's optional end-pose model (None if it has none); BundleError if it is malformed."""
    if section is None:
        return None
    try:
        model = EndPoseModel.from_dict(section)
    except ValueError as exc:
        raise BundleError(f"{bundle_path}/manifest.json", str(exc), END_POSE_SECTION) from None
    if model.joints != joints:
        raise BundleError(f"{bundle_path}/manifest.json", f"{model.joints} joints but the frame layout has {joints}",
                          END_POSE_SECTION)
    return model


def main(args: list[str] | None = None) -> int:
    # One intra-op thread (torch and OpenCV): per-message work is tiny, and extra threads only contend with the
    # other nodes.
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    keep_freed_pages()  # (each camera image's buffer reused, not faulted in afresh: see bench_segmenter_process)
    return run_node("robocap_segmenter", SegmenterNode, args=args,
                    startup_errors=((BundleError, "cannot load the model bundle"), (ValueError, "invalid parameter")))


if __name__ == "__main__":
    sys.exit(main())
