"""ROS 2 node: captions every action the segmenter closes and publishes it on `caption` in its namespace
(/robot/caption by default).

`ros2 run robocap_captioner node` loads the default bundle shipped with the package (or the `model` parameter),
runs its captioner (a seq2seq variant, or the `slots` slot classifier) on each closed action and publishes a
std_msgs/String caption, plus a JSON detail record (action id, stamps, tokens, variant, decoding score, attention
summary) on caption/detail.
"""

import sys
import time
import traceback
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import String

from robocap_captioner.model_bundle import ModelBundle, load_bundle
from robocap_captioner.seq2seq import DecodeConfig, Decoded
from robocap_data.bundle import BundleError, default_bundle_path
from robocap_msgs_py import topics
from robocap_msgs_py.config import group, setting, validate
from robocap_msgs_py.conversions import MessageRejected
from robocap_msgs_py.diagnostics import RejectionCounter, cap, diagnostic_array
from robocap_msgs_py.node_main import run_node
from robocap_msgs_py.parameters import LiveParameters
from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS
from robocap_msgs_py.wire import CaptionDetail, ClosedAction


@dataclass(frozen=True)
class CaptionerNodeConfig:
    """The captioner node's parameters: decoding (live: `ros2 param set`) and reporting (start-up only)."""

    model: str = setting("", "Model bundle directory; empty = the default bundle shipped with robocap_captioner; "
                             "must be the same bundle as the segmenter's")
    decode: DecodeConfig = group(DecodeConfig, "Caption decoding", flatten=True)
    diagnostics_period_s: float = setting(1.0, "Period of /diagnostics reports", unit="s", range=(0.05, 60.0))
    warn_throttle_s: float = setting(5.0, "Least time between two warnings about rejected messages", unit="s",
                                     range=(0.0, 3600.0))

    def __post_init__(self) -> None:
        validate(self)


def attention_summary(decoded: Decoded, num_inputs: int) -> list[dict[str, object]] | None:
    """Per generated word: the input step it attended to most and that weight."""
    if decoded.attention is None:
        return None
    rows: npt.NDArray[np.float32] = decoded.attention[: len(decoded.words)]
    return [
        {"word": w, "peak_input": int(np.argmax(r)), "peak_weight": round(float(np.max(r)), 4),
         "input_fraction": round(float(np.argmax(r)) / max(num_inputs - 1, 1), 4)}
        for w, r in zip(decoded.words, rows, strict=True)
    ]


class CaptionerNode(Node):
    def __init__(self) -> None:
        super().__init__("robocap_captioner", namespace=topics.DEFAULT_NAMESPACE)
        self._live = LiveParameters.declare(self, CaptionerNodeConfig(), self._reconfigure)
        self.config = self._live.config
        path = self.config.model or str(default_bundle_path())
        self.bundle: ModelBundle = load_bundle(path)
        self._encoder_sha256 = self.bundle.encoder_sha256
        self._counter = RejectionCounter()
        self._captioned = 0
        self._caption_cpu_s = 0.0
        self._caption_pub = self.create_publisher(String, topics.CAPTION, EVENT_QOS)
        self._detail_pub = self.create_publisher(String, topics.CAPTION_DETAIL, EVENT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(String, topics.CLOSED_ACTION, self._on_action, ACTION_QOS)
        self._action_topic = self.resolve_topic_name(topics.CLOSED_ACTION)  # counters name the resolved topic
        self.create_timer(self.config.diagnostics_period_s, self._publish_diagnostics)
        warm_up_ms = self.bundle.warm_up(self.config.decode.beam_size, self.config.decode.length_penalty)
        self.get_logger().info(
            f"captioner ready: {self.bundle.variant} bundle {path} (warm-up caption {warm_up_ms:.0f} ms)"
        )

    def _reconfigure(self, config: CaptionerNodeConfig) -> None:
        """A live parameter change was accepted (LiveParameters validated it): the next caption uses it."""
        self.config = config
        self.get_logger().info(f"decoding now: beam_size {config.decode.beam_size}, "
                               f"length_penalty {config.decode.length_penalty}")

    def _inputs(self, action: ClosedAction) -> npt.NDArray[np.generic]:
        if action.encoder_sha256 != self._encoder_sha256:
            raise MessageRejected(
                "encoder_mismatch",
                f"action {action.action_id} was tokenised by frame encoder {action.encoder_sha256[:12]}, this "
                f"captioner's bundle has {self._encoder_sha256[:12]}; give both nodes the same `model` parameter",
            )
        try:
            # (A JSON integer beyond int64 raised OverflowError here and killed the node: found by fuzzing.)
            inputs: npt.NDArray[np.generic] = (
                np.asarray(action.tokens, dtype=np.int64) if self.bundle.uses_tokens else action.features
            )
            self.bundle.check_inputs(inputs, where=f"action {action.action_id}")
        except OverflowError:
            raise MessageRejected("action_inputs", f"action {action.action_id}: token id out of range") from None
        except ValueError as exc:
            raise MessageRejected("action_inputs", str(exc)) from None
        return inputs

    def _on_action(self, msg: String) -> None:
        try:
            self._caption(msg)
        except Exception as exc:  # never fatal: anyone on the graph could send what triggers it
            self._counter.reject(self._action_topic, "callback_error", f"{type(exc).__name__}: {exc}")
            self.get_logger().error(
                "error while captioning an action (counted, the node goes on): "
                f"{cap(''.join(traceback.format_exception(exc)), 2000)}",
                throttle_duration_sec=self.config.warn_throttle_s)

    def _caption(self, msg: String) -> None:
        try:
            action = ClosedAction.from_msg(msg)
            inputs = self._inputs(action)
        except MessageRejected as exc:
            self._counter.reject(self._action_topic, exc.reason, exc.detail)
            self.get_logger().warning(
                f"rejected a closed action: {cap(str(exc))}", throttle_duration_sec=self.config.warn_throttle_s
            )
            return
        self._counter.accept(self._action_topic)
        started = time.thread_time()
        wall = time.perf_counter()
        decode = self.config.decode
        decoded = self.bundle.caption(inputs, beam_size=decode.beam_size, length_penalty=decode.length_penalty)
        caption_ms = 1000 * (time.perf_counter() - wall)
        self._caption_cpu_s += time.thread_time() - started
        self._captioned += 1
        text = decoded.text
        self._caption_pub.publish(String(data=text))
        attention = attention_summary(decoded, int(inputs.shape[0]))
        self._detail_pub.publish(CaptionDetail(
            session=action.session, action_id=action.action_id, start_stamp_ns=action.start_stamp_ns,
            end_stamp_ns=action.end_stamp_ns, closed_by=action.closed_by, caption=text,
            variant=self.bundle.variant, beam_size=decode.beam_size, score=decoded.score,
            finished=decoded.finished, num_frames=action.num_frames, tokens=action.tokens,
            attention=None if attention is None else tuple(attention), caption_ms=caption_ms,
        ).to_msg())
        self.get_logger().info(f"action {action.action_id}: \"{text}\" ({caption_ms:.1f} ms)")

    def _publish_diagnostics(self) -> None:
        extra = {
            "captions": str(self._captioned),
            "variant": self.bundle.variant,
            "mean_cpu_ms_per_caption": f"{1000 * self._caption_cpu_s / max(self._captioned, 1):.3f}",
        }
        status = self._counter.to_status("robocap_captioner", topics.hardware_id(self.get_namespace()), extra)
        self._diag_pub.publish(diagnostic_array(self.get_clock().now().to_msg(), [status]))


def main(args: list[str] | None = None) -> int:
    # One intra-op thread: per-message inference is tiny, and extra threads only contend with the other nodes.
    torch.set_num_threads(1)
    return run_node("robocap_captioner", CaptionerNode, args=args,
                    startup_errors=((BundleError, "cannot load the model bundle"), (ValueError, "invalid parameter")))


if __name__ == "__main__":
    sys.exit(main())
