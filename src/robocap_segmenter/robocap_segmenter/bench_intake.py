"""Benchmark: the segmenter's CPU per frame on a robot's streams (issue 14's budget: <= 2 ms per frame with
640x480 bgr8 at 15 Hz, <= 4 ms with CompressedImage jpeg).

    python -m robocap_segmenter.bench_intake [--seconds 60] [--repeat 3] [--batch-pause 0]
        [--json docs/results/bench/intake.json]

Two measurements per case, without DDS, of the serialized messages as the node takes them (raw) from its
subscriptions: 50 Hz JointStates with 14 joints, 50 Hz Odometry, a 15 Hz camera (raw bgr8 640x480, or
CompressedImage jpeg of pure noise, the worst case for a decoder, and of a camera-like scene). The joint names come
in one fixed order, as robot drivers publish them (joint_state_broadcaster, joint_state_publisher), or shuffled in
every message (the simulator's robot-like default, the worst case: every message's names are decoded and matched
afresh).

- intake + encoder: the messages read by robocap_msgs_py.serialized into robocap_data.stream.intake.SensorIntake
  (validated, joints picked by name, images checked at arrival and converted for the frame that uses them, the
  Resampler), and per frame the bundle's frame features and cluster id;
- node callbacks: the same messages through a SegmenterNode's own subscription callbacks, which add the counting,
  the action segmenter, the live BPE and publishing each frame's tokens: all the node does once a message is taken.

CPU time of the whole process (OpenCV may use worker threads) per frame, over the run; each case runs `--repeat`
times after a warm-up run, and the table gives the fastest run (the machine's speed drifts from minute to minute
here: the slower runs measure the machine) and the median. Prints a table, writes JSON.

What this leaves out, the live node adds: taking the messages from DDS, rclpy's executor and Fast DDS's own threads,
and running cold (a batch every intake_poll_period_s after a sleep: --batch-pause measures it, 2-2.5 times the
back-to-back figure here). The frame encoder alone shows it too: one frame's features after 0.1 s of sleep, or of a
busy loop on the same thread, against back to back (printed and in the JSON, every run).
robocap_captioner.bench_segmenter_process measures the live node's whole process against a node that only takes the
same streams.
"""

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import cv2
import numpy as np
import rclpy
import torch
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage, Image, JointState

from robocap_data.bundle import default_bundle_path, open_bundle
from robocap_data.stream.intake import SensorIntake
from robocap_msgs_py.conversions import image_to_rgb, ns_to_stamp
from robocap_msgs_py.files import atomic_write_json
from robocap_msgs_py.frame_layout import JOINT_NAMES, FrameLayout
from robocap_msgs_py.serialized import JointStateReader, read_compressed_image, read_image, read_odometry
from robocap_segmenter.frame_encoder import FrameEncoder
from robocap_segmenter.node import SegmenterNode

T0 = 1_700_000_000_000_000_000


def _scene(rng: np.random.Generator) -> np.ndarray:
    """A camera-like 640x480 bgr8 picture: smooth shading, a few flat-coloured boxes, edges, mild sensor noise (a
    jpeg of it is ~10x smaller than one of pure noise, as real camera frames are)."""
    yy, xx = np.mgrid[0:480, 0:640].astype(np.float32)
    img = np.stack([90 + 60 * xx / 640, 110 + 50 * yy / 480, 140 - 40 * (xx + yy) / 1120], axis=2)
    for _ in range(12):
        x0, y0 = int(rng.integers(0, 560)), int(rng.integers(0, 400))
        w, h = int(rng.integers(20, 200)), int(rng.integers(20, 160))
        img[y0:y0 + h, x0:x0 + w] = rng.integers(0, 255, 3)
    img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _messages(seconds: float, compressed: bool, rng: np.random.Generator,
              scene: bool = False, shuffle: bool = False) -> list[tuple[int, Any]]:
    out: list[tuple[int, Any]] = []
    extra = ["wheel_l", "wheel_r", "head_cam", "finger_l", "finger_r"]
    order = [*JOINT_NAMES, *extra]
    rng.shuffle(order)
    for i in range(int(seconds * 50)):
        stamp = T0 + i * 20_000_000
        msg = JointState()
        msg.header.stamp = ns_to_stamp(stamp)
        names = list(order)
        if shuffle:
            rng.shuffle(names)
        msg.name = names
        msg.position = [float(v) for v in rng.normal(size=len(names))]
        out.append((stamp, msg))
        odom = Odometry()
        odom.header.stamp = ns_to_stamp(stamp)
        odom.twist.twist.linear.x = 0.1
        out.append((stamp + 1, odom))
    base = _scene(rng) if scene else rng.integers(0, 255, size=(480, 640, 3), dtype=np.uint8)
    jpeg = cv2.imencode(".jpg", base)[1].tobytes()
    for i in range(int(seconds * 15)):
        stamp = T0 + round(i / 15 * 1e9) + 5_000_000
        image: Image | CompressedImage
        if compressed:
            image = CompressedImage(format="jpeg", data=jpeg)
        else:
            image = Image(height=480, width=640, encoding="bgr8", step=640 * 3, data=base.tobytes())
        image.header.stamp = ns_to_stamp(stamp)
        out.append((stamp + 2, image))
    out.sort(key=lambda e: e[0])
    return out


def _run(encoder: FrameEncoder, layout: FrameLayout, messages: list[tuple[int, Any]]) -> dict[str, float]:
    intake = SensorIntake(layout)
    joints = JointStateReader()
    serialized = [(type(msg), serialize_message(msg)) for _, msg in messages]
    frames = 0
    started = time.process_time()
    for kind, data in serialized:  # as the node's callbacks (SegmenterNode._on_joints, ...)
        if kind is JointState:
            got = intake.joint_state(joints.read(data))
        elif kind is Odometry:
            got = intake.odometry(read_odometry(data))
        elif kind is CompressedImage:
            got = intake.compressed_image(read_compressed_image(data))
        else:
            got = intake.image(read_image(data))
        for frame in got:
            features = encoder.features(frame.joints[None], frame.twist[None], frame.image[None])
            encoder.cluster_ids(features)
            frames += 1
    cpu = time.process_time() - started
    return {"frames": frames, "messages": len(messages), "cpu_s": cpu, "cpu_ms_per_frame": 1000 * cpu / max(frames, 1)}


def _run_node(messages: list[tuple[int, Any]], compressed: bool, batch_pause_s: float = 0.0,
              domain_id: int | None = None) -> dict[str, float]:
    """The same messages through a SegmenterNode's own subscription callbacks (with the default bundle), as its
    intake takes them: validation and counting, intake, the frame encoder, the action segmenter, the live BPE and
    publishing each frame's tokens (and each closed action). Only taking the messages from DDS is left out. With
    `batch_pause_s`, in batches of that much message time with that sleep between them, as the intake thread runs
    them at real time with intake_poll_period_s (cold, after its sleep); the CPU of the batches alone. (Each message
    is handed over on its own, as a SensorIntake callback: the thread's merge of the queues and its one lock
    acquisition per batch are left out too.) The node publishes its tokens on `domain_id` (default ROS_DOMAIN_ID)."""
    arguments = ["--ros-args", "-p", "twist_source:=odometry",
                 "-p", f"image_transport:={'compressed' if compressed else 'raw'}"]
    rclpy.init(args=arguments, domain_id=domain_id)
    node: SegmenterNode | None = None
    try:
        node = SegmenterNode()
        callbacks: dict[Any, Callable[[bytes, dict[str, int]], None]] = {
            sub.msg_type: cast("Callable[[bytes, dict[str, int]], None]", sub.callback) for sub in node.subscriptions}
        serialized = [(callbacks[type(msg)], serialize_message(msg), {"source_timestamp": stamp})
                      for stamp, msg in messages]
        cpu, batch_end = 0.0, messages[0][0] if messages else 0
        started = time.process_time()
        for (stamp, _), (callback, data, info) in zip(messages, serialized, strict=True):
            if batch_pause_s and stamp >= batch_end:
                cpu += time.process_time() - started
                time.sleep(batch_pause_s)
                batch_end, started = stamp + round(batch_pause_s * 1e9), time.process_time()
            callback(data, info)  # (rclpy passes a two-argument callback the message info too)
        cpu += time.process_time() - started
        frames = node.frames_formed
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return {"frames": frames, "messages": len(messages), "cpu_s": cpu, "cpu_ms_per_frame": 1000 * cpu / max(frames, 1)}


def frame_encoder_cold(encoder: FrameEncoder, layout: FrameLayout, calls: int = 40,
                       camera: bytes | None = None) -> dict[str, float]:
    """Thread CPU (ms, median of `calls`) of one live frame through the frame encoder (features and cluster id of a
    frame of `layout`), by what came before each call: nothing (back to back), 0.1 s of sleep (as the intake thread
    between two batches), or 0.1 s of a Python busy loop on this thread (it never idles: what slows the call then is
    not waking up but the time since it last ran, the machine's caches having been used by others meanwhile).
    `camera`: a serialized sensor_msgs/Image whose conversion to the layout's image (as a tick that uses it
    converts it) is part of each call: the whole live frame's path."""
    image = np.random.default_rng(0).integers(0, 256, (1, *layout.image_shape), dtype=np.uint8)
    joints, twist = np.zeros((1, layout.num_joints)), np.zeros((1, layout.num_twist))
    picture = None if camera is None else read_image(camera)

    def frame() -> None:
        pixels = image if picture is None else image_to_rgb(picture, layout.image_height, layout.image_width)[None]
        encoder.cluster_ids(encoder.features(joints, twist, pixels))

    def busy(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            pass

    before = {"back_to_back": lambda: None, "after_0.1s_sleep": lambda: time.sleep(0.1),
              "after_0.1s_busy_loop": lambda: busy(0.1)}
    out = {}
    for gap, wait in before.items():
        times = []
        for _ in range(calls + 3):  # (the first 3 unrecorded)
            wait()
            started = time.thread_time()
            frame()
            times.append(time.thread_time() - started)
        out[gap] = 1000 * float(np.median(times[3:]))
    return out


def loop_seconds() -> float:
    """Seconds a 10-million-step Python loop takes: this machine's speed now (about 1 s on a normal day here, up to
    3.4 s on a slow one), recorded with the figures."""
    started = time.perf_counter()
    exec("total = 0\nfor i in range(10_000_000):\n    total += i", {})  # (module-level names, as `python -c`)
    return time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_intake", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="message time to simulate per case")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each case (the table shows the fastest and "
                                                              "the median; the JSON has every run)")
    parser.add_argument("--batch-pause", type=float, default=0.0,
                        help="node callbacks in batches of this much message time (s), with this sleep between them "
                             "(the live intake thread with intake_poll_period_s: its batches run cold after its "
                             "sleep); 0: back to back")
    parser.add_argument("--json", type=Path, default=Path("docs/results/bench/intake.json"))
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat: at least 1, got {args.repeat}")
    if not 0.0 <= args.batch_pause <= 1.0:  # (intake_poll_period_s's range)
        parser.error(f"--batch-pause: in [0, 1] s, got {args.batch_pause}")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # (the node run publishes: loopback only)
    torch.set_num_threads(1)  # as the node
    cv2.setNumThreads(1)
    bundle = open_bundle(default_bundle_path(), {"variant": str})
    encoder = FrameEncoder.from_bundle(bundle)
    layout = bundle.layout
    rng = np.random.default_rng(0)
    results = {}
    loop = loop_seconds()
    cases = (("bgr8_640x480_15hz", False, False, False), ("bgr8_640x480_15hz_shuffled", False, False, True),
             ("jpeg_640x480_15hz", True, False, False), ("jpeg_scene_640x480_15hz", True, True, False),
             ("jpeg_scene_640x480_15hz_shuffled", True, True, True))
    # (a warm-up run first: torch's and OpenCV's first calls set up kernels and caches, which the first case
    # would otherwise pay for)
    warm_up = _messages(min(args.seconds, 10.0), False, np.random.default_rng(1))
    _run(encoder, layout, warm_up)
    _run_node(warm_up, compressed=False)
    encoder_cold = frame_encoder_cold(encoder, layout)
    camera = Image(height=480, width=640, encoding="bgr8", step=640 * 3,
                   data=np.random.default_rng(2).integers(0, 256, 480 * 640 * 3, dtype=np.uint8).tobytes())
    camera.header.stamp = ns_to_stamp(T0)
    frame_path_cold = frame_encoder_cold(encoder, layout, camera=serialize_message(camera))
    for name, compressed, scene, shuffle in cases:
        messages = _messages(args.seconds, compressed, rng, scene, shuffle)
        runs = [_run(encoder, layout, messages) for _ in range(args.repeat)]
        node_runs = [_run_node(messages, compressed, args.batch_pause) for _ in range(args.repeat)]
        # (with --batch-pause, the same node run back to back too, at the same minute's machine speed)
        back_to_back = [_run_node(messages, compressed) for _ in range(args.repeat)] if args.batch_pause else []
        per_frame = [r["cpu_ms_per_frame"] for r in runs]
        node_per_frame = [r["cpu_ms_per_frame"] for r in node_runs]
        results[name] = {**runs[0], "cpu_s": [r["cpu_s"] for r in runs], "cpu_ms_per_frame": min(per_frame),
                         "cpu_ms_per_frame_median": float(np.median(per_frame)), "cpu_ms_per_frame_runs": per_frame,
                         "node_frames": node_runs[0]["frames"], "node_cpu_ms_per_frame": min(node_per_frame),
                         "node_cpu_ms_per_frame_median": float(np.median(node_per_frame)),
                         "node_cpu_ms_per_frame_runs": node_per_frame}
        if back_to_back:
            results[name]["node_back_to_back_cpu_ms_per_frame"] = min(r["cpu_ms_per_frame"] for r in back_to_back)
        images = [m for _, m in messages if isinstance(m, CompressedImage | Image)]
        results[name]["image_bytes"] = len(images[0].data)
    loop_after = loop_seconds()
    print(f"{'case':<34} {'frames':>7} {'messages':>9} {'image bytes':>12} {'intake+encoder':>15} {'median':>7} "
          f"{'node callbacks':>15} {'median':>7}" + (f" {'back to back':>13}" if args.batch_pause else "")
          + "   (cpu ms/frame)")
    for name, r in results.items():
        print(f"{name:<34} {r['frames']:>7} {r['messages']:>9} {r['image_bytes']:>12} {r['cpu_ms_per_frame']:>15.3f} "
              f"{r['cpu_ms_per_frame_median']:>7.3f} {r['node_cpu_ms_per_frame']:>15.3f} "
              f"{r['node_cpu_ms_per_frame_median']:>7.3f}"
              + (f" {r['node_back_to_back_cpu_ms_per_frame']:>13.3f}" if args.batch_pause else ""))
    print("frame encoder, one live frame (thread CPU ms, median): "
          + ", ".join(f"{gap.replace('_', ' ')} {ms:.3f}" for gap, ms in encoder_cold.items()))
    print("the same with its 640x480 bgr8 image's conversion: "
          + ", ".join(f"{gap.replace('_', ' ')} {ms:.3f}" for gap, ms in frame_path_cold.items()))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    command = " ".join(["python -m robocap_segmenter.bench_intake", *(sys.argv[1:] if argv is None else argv)])
    atomic_write_json(args.json, {"benchmark": "bench_intake", "command": command, "seconds": args.seconds,
                                  "repeat": args.repeat, "batch_pause_s": args.batch_pause,
                                  "results": results, "frame_encoder_cpu_ms": encoder_cold,
                                  "frame_path_bgr8_640x480_cpu_ms": frame_path_cold,
                                  "note": "process CPU per frame without DDS. cpu_ms_per_frame: the intake work alone "
                                          "(reading the serialized messages, validation, resampling, one image "
                                          "conversion and the frame encoder per frame). node_cpu_ms_per_frame: the "
                                          "same messages through a SegmenterNode's own subscription callbacks "
                                          "(everything the node does with them once taken from DDS: counting, the "
                                          "action segmenter, the live BPE, publishing tokens). Each = the fastest "
                                          "of `repeat` runs, after a warm-up run; jpeg = pure noise (worst case), "
                                          "jpeg_scene = camera-like picture; joint names in one fixed order, or "
                                          "_shuffled in every message. With batch_pause_s > 0, node_cpu_ms_per_frame "
                                          "is of batches of that much message time with that sleep between them, "
                                          "node_back_to_back_cpu_ms_per_frame the same node run without pauses. "
                                          "frame_encoder_cpu_ms: one live frame through the frame encoder, by what "
                                          "came before it (see frame_encoder_cold); "
                                          "frame_path_bgr8_640x480_cpu_ms: the same with the conversion of the "
                                          "frame's 640x480 bgr8 image (the whole path of a frame, once its tick "
                                          "is decided)",
                                  "loop_10m_s": loop, "loop_10m_s_after": loop_after})
    print(f"fastest of {args.repeat} runs per case; 10M-step loop: {loop:.2f} s before, {loop_after:.2f} s after "
          "(about 1 s on a normal day)")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
