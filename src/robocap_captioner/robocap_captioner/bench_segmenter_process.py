"""Benchmark: the live segmenter's whole-process CPU per frame on a robot's streams at real time, against a node that
only takes the same messages from DDS and drops them (a benchmark, not a test).

    python -m robocap_captioner.bench_segmenter_process [--seconds 60] [--repeat 1] [--side-by-side]
        [--cases raw/fixed,raw/per_message,compressed/fixed] [--out docs/results/bench/segmenter_process.json]

The simulator publishes its robot-like streams at real time (JointState at 50 Hz with 14 joints, Odometry at
50 Hz, a 15 Hz 640x480 camera). Each case is a camera transport (raw: bgr8 Image; compressed: JPEG CompressedImage)
and a joint order (fixed: one order, as robot drivers publish; per_message: shuffled afresh in every message, the
simulator's default and the worst case). Beside it, one after the other, each beside its own simulator (or, with
`--side-by-side`, both at once beside one simulator, measured over the same seconds: free of the machine's drift
from minute to minute, but the two interfere: in three pairs of runs on 2026-12-21 the segmenter added 0.2-1.0 ms
a frame more side by side than alone, docs/results/bench/segmenter_process_method/):

- `take_only`: an rclpy node with the segmenter's subscriptions (the same topics, QoS and raw take), whose thread
  takes the queued messages every `--intake-poll-period` (0.1 s), as the segmenter's intake thread does, and drops
  them, with glibc set to keep freed pages for reuse: the least a Python node on rclpy and Fast DDS pays to receive
  these streams (an untuned one pays fresh page faults for every taken image buffer on top);
- `segmenter`: `robocap_segmenter node` with `twist_source:=odometry intake_poll_period_s:=0.1` (docs/OWN_ROBOT.md's
  setting for a robot), the default bundle.

Each subject's CPU (user + system, from /proc: the process's own counters, in 10 ms ticks, for the total; its
threads' for the split) is read after a warm-up and again `--seconds` later; per frame = per 0.3 s of wall time
(the simulator runs at real time: one frame each; a run where the simulator or the subject exits is an error). The
threads are split into Fast DDS's own (`dds.*`) and the rest (Python's: the executor, the intake thread).
`segmenter - take_only` is what robocap adds to receiving the streams. Linux only (/proc). Prints a table, writes
JSON and a markdown report beside it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import psutil
import rclpy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CompressedImage, Image, JointState

from robocap_msgs_py import topics
from robocap_msgs_py.files import atomic_write_json, atomic_write_text
from robocap_msgs_py.node_main import end_with_parent, keep_freed_pages
from robocap_msgs_py.qos import SENSOR_QOS, sensor_qos
from robocap_msgs_py.ros2_run import RunningNode, loopback_environment, ros_args
from robocap_segmenter.bench_intake import loop_seconds
from robocap_segmenter.node import SegmenterNodeConfig

PERIOD_S = 0.3
POLL_PERIOD_S = 0.1
SUBJECTS = ("take_only", "segmenter")
CASES = "raw/fixed,raw/per_message,compressed/fixed"


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds (user + system) of each live thread of process `pid`, by 'name-tid' (psutil; the name from /proc,
    a thread keeps the name it had when first read, see cpu_split)."""
    out: dict[str, float] = {}
    for thread in psutil.Process(pid).threads():
        try:
            comm = Path(f"/proc/{pid}/task/{thread.id}/comm").read_text().strip()
        except OSError:  # the thread ended in between
            continue
        out[f"{comm}-{thread.id}"] = thread.user_time + thread.system_time
    return out


def minor_faults(pid: int) -> int:
    """Minor page faults of process `pid` so far (from /proc/PID/stat's field 10; psutil has no reader for it)."""
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[7])


def process_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of process `pid` so far, its exited threads included."""
    times = psutil.Process(pid).cpu_times()
    return times.user + times.system


def cpu_split(before: dict[str, float], after: dict[str, float], total: float | None = None) -> dict[str, float]:
    """CPU seconds between two `thread_cpu_s` readings: Fast DDS's threads (dds.*) and the others (threads are
    matched by tid, so one renamed in between is not counted twice); `total`, if given (the process's own counter,
    which keeps the CPU of threads that exited), else their sum."""
    tid = {name.rsplit("-", 1)[1]: seconds for name, seconds in before.items()}
    dds = other = 0.0
    for thread, seconds in after.items():
        spent = seconds - tid.get(thread.rsplit("-", 1)[1], 0.0)
        if thread.startswith("dds."):
            dds += spent
        else:
            other += spent
    return {"total": dds + other if total is None else total, "dds_threads": dds, "other_threads": other}


def take_only(transport: str, poll_period_s: float = POLL_PERIOD_S) -> int:
    """The `take_only` subject: the segmenter's sensor subscriptions, taken every `poll_period_s` and dropped, with
    freed pages kept, as the segmenter keeps them (untuned, each taken image's buffer is faulted in afresh: the
    benchmark records the page faults of both)."""
    end_with_parent()
    kept = keep_freed_pages()
    rclpy.init()
    node = rclpy.create_node("robocap_take_only", namespace=topics.DEFAULT_NAMESPACE)
    high_rate = sensor_qos(SegmenterNodeConfig().intake_queue_depth)  # (as the segmenter's, batched)
    image = (CompressedImage, topics.HAND_CAMERA_COMPRESSED) if transport == "compressed" else \
        (Image, topics.HAND_CAMERA_IMAGE)
    subs = [node.create_subscription(JointState, topics.JOINT_STATES, lambda _: None, high_rate, raw=True),
            node.create_subscription(Odometry, topics.ODOMETRY, lambda _: None, high_rate, raw=True),
            node.create_subscription(image[0], image[1], lambda _: None, SENSOR_QOS, raw=True)]
    stop = threading.Event()

    def take() -> None:
        try:
            while not stop.wait(poll_period_s):
                for sub in subs:
                    for _ in range(sub.qos_profile.depth):
                        with sub.handle:
                            if sub.handle.take_message(sub.msg_type, sub.raw) is None:
                                break
        except Exception as exc:  # (the process then ends, and the measurement fails instead of reading too low)
            if not stop.is_set():
                node.get_logger().error(f"taking failed: {type(exc).__name__}: {exc}")
                rclpy.try_shutdown()

    thread = threading.Thread(target=take, daemon=True)
    thread.start()
    node.get_logger().info(f"take_only ready: taking and dropping the sensor streams (freed pages kept: {kept})")
    try:
        # (no executor: one would wake for every message, as the segmenter's does not for these subscriptions)
        while rclpy.ok():
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        thread.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _subject_node(subject: str, transport: str, env: dict[str, str], log_path: Path,
                 poll_period_s: float = POLL_PERIOD_S) -> RunningNode:
    """The process of one subject (SUBJECTS), started."""
    if subject == "segmenter":
        return RunningNode("robocap_segmenter", "node",
                           ros_args({"twist_source": "odometry", "intake_poll_period_s": poll_period_s,
                                     "image_transport": transport}), env, log_path)
    return RunningNode("robocap_captioner", "take_only",
                       ["--take-only", "--transport", transport, "--intake-poll-period", str(poll_period_s)],
                       env, log_path, program=[sys.executable, "-m", "robocap_captioner.bench_segmenter_process"])


def measure(subjects: list[str], case: str, seconds: float, warm_up_s: float, domain_id: int,
            log_dir: Path, poll_period_s: float = POLL_PERIOD_S) -> list[dict[str, Any]]:
    """The `subjects` (one, or several at once) beside one simulator's robot-like streams of `case`
    (TRANSPORT/JOINT_ORDER): each one's CPU per frame over the same `seconds`."""
    transport, joint_order = case.split("/")
    env = loopback_environment(domain_id)
    tag = f"{'+'.join(subjects)}_{transport}_{joint_order}"
    sim = RunningNode("robocap_sim", "node", ros_args({"publish_mode": "robot_like", "robot_like.seed": 5,
                                                         "robot_like.image_transport": transport,
                                                         "robot_like.joint_order": joint_order}),
                      env, log_dir / f"sim_{tag}.log")
    nodes: list[RunningNode] = []
    try:
        sim.wait_ready(120.0)
        for subject in subjects:
            nodes.append(_subject_node(subject, transport, env, log_dir / f"{subject}_{tag}.log", poll_period_s))
        for node in nodes:
            node.wait_ready(120.0)
        time.sleep(warm_up_s)
        pids = [node.process.pid for node in nodes]
        before = [(thread_cpu_s(pid), process_cpu_s(pid), minor_faults(pid)) for pid in pids]
        started = time.monotonic()
        time.sleep(seconds)
        after = [(thread_cpu_s(pid), process_cpu_s(pid), minor_faults(pid)) for pid in pids]
        wall = time.monotonic() - started
        for process in (*nodes, sim):
            if process.poll() is not None:
                raise RuntimeError(f"{process.name} exited during the measurement (log: {process.log_path})")
    finally:
        for node in nodes:
            node.stop()
        sim.stop()
    frames = wall / PERIOD_S
    out = []
    for subject, (threads, cpu, faults), (threads_after, cpu_after, faults_after) in zip(
            subjects, before, after, strict=True):
        split = cpu_split(threads, threads_after, cpu_after - cpu)
        out.append({"subject": subject, "case": case, "transport": transport, "joint_order": joint_order,
                    "wall_s": wall, "frames": frames,
                    "minor_faults_per_frame": (faults_after - faults) / frames,
                    **{f"{k}_cpu_ms_per_frame": 1000 * v / frames for k, v in split.items()}})
    return out


def markdown(runs: list[dict[str, Any]], loop: tuple[float, float], command: str) -> str:
    """The report: per case, each subject's CPU per frame, and what the segmenter adds."""
    lines = ["# The segmenter's whole process vs taking the streams only", "",
             f"`{command}`", "",
             "Robot-like streams at real time (JointState and Odometry at 50 Hz, a 15 Hz 640x480 camera); CPU of "
             "each process per 0.3 s frame, from /proc, after a warm-up. `take_only` takes the same subscriptions' "
             "messages every intake_poll_period_s and drops them.", "",
             "| case (camera/joint order) | repeat | subject | whole process | Fast DDS threads | other threads "
             "| page faults a frame |",
             "|---|---|---|---|---|---|---|"]
    for r in runs:
        lines.append(f"| {r['case']} | {r.get('repeat', 0) + 1} | {r['subject']} | "
                     f"{r['total_cpu_ms_per_frame']:.2f} ms | "
                     f"{r['dds_threads_cpu_ms_per_frame']:.2f} ms | {r['other_threads_cpu_ms_per_frame']:.2f} ms | "
                     f"{r['minor_faults_per_frame']:.0f} |")
    lines += ["", "What the segmenter adds to receiving the streams (segmenter - take_only, ms a frame; each repeat "
              "runs the two subjects one after the other, or side by side with --side-by-side): whole process; "
              "and its threads other than Fast DDS's (the Python threads, where robocap's work runs, without the "
              "run-to-run noise of the DDS threads):", ""]
    others = added_by_segmenter(runs, "other_threads_cpu_ms_per_frame")
    for case, added in added_by_segmenter(runs).items():
        lines.append(f"- {case}: whole process {_summary(added)}; other threads {_summary(others[case])}")
    lines += ["", f"10M-step Python loop: {loop[0]:.2f} s before, {loop[1]:.2f} s after (about 1 s on a normal day "
              "here).", ""]
    return "\n".join(lines)


def added_by_segmenter(runs: list[dict[str, Any]], key: str = "total_cpu_ms_per_frame") -> dict[str, list[float]]:
    """segmenter - take_only CPU per frame (`key`: the whole process's, or a thread group's), by case: one value per
    repeat."""
    by = {(r["case"], r.get("repeat", 0), r["subject"]): r[key] for r in runs}
    out: dict[str, list[float]] = {}
    for (case, repeat, subject), value in by.items():
        if subject == "segmenter" and (case, repeat, "take_only") in by:
            out.setdefault(case, []).append(value - by[(case, repeat, "take_only")])
    return out


def _summary(values: list[float]) -> str:
    median = statistics.median(values)
    return f"{median:.2f}" if len(values) == 1 else \
        f"{median:.2f} (median of {len(values)}: {', '.join(f'{v:.2f}' for v in values)})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_segmenter_process", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="measured wall seconds per subject")
    parser.add_argument("--warm-up", type=float, default=20.0, help="seconds after the subject is up, unmeasured")
    parser.add_argument("--cases", default=CASES, help="TRANSPORT/JOINT_ORDER, comma-separated: transport raw or "
                                                       "compressed, joint order fixed or per_message")
    parser.add_argument("--out", type=Path, default=Path("docs/results/bench/segmenter_process.json"))
    parser.add_argument("--intake-poll-period", type=float, default=POLL_PERIOD_S,
                        help="the segmenter's intake_poll_period_s (and take_only's period), s")
    parser.add_argument("--repeat", type=int, default=1, help="runs of every case (each: take_only and the "
                                                              "segmenter); the report gives each and the median")
    parser.add_argument("--side-by-side", action="store_true",
                        help="run take_only and the segmenter at once beside one simulator, measured over the same "
                             "seconds (default: one after the other, each beside its own)")
    parser.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    parser.add_argument("--take-only", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--transport", default="raw", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.take_only:
        return take_only(args.transport, args.intake_poll_period)
    cases = [c for c in args.cases.split(",") if c]
    known = {f"{t}/{o}" for t in ("raw", "compressed") for o in ("fixed", "per_message")}
    bad = [c for c in cases if c not in known]
    if bad or not cases:
        parser.error(f"--cases: {bad or args.cases!r} not one of {sorted(known)} (comma-separated)")
    if args.seconds <= 0:
        parser.error(f"--seconds: > 0, got {args.seconds}")
    if args.repeat < 1:
        parser.error(f"--repeat: at least 1, got {args.repeat}")
    if args.warm_up < 0:
        parser.error(f"--warm-up: >= 0, got {args.warm_up}")
    if not 0 < args.intake_poll_period <= 1.0:
        parser.error(f"--intake-poll-period: in (0, 1] s, got {args.intake_poll_period}")
    command = " ".join(["python -m robocap_captioner.bench_segmenter_process",
                        *(sys.argv[1:] if argv is None else argv)])
    loop_before = loop_seconds()
    runs = []
    with tempfile.TemporaryDirectory(prefix="robocap_bench_process_") as logs:
        for repeat in range(args.repeat):
            for case in cases:
                groups = [list(SUBJECTS)] if args.side_by_side else [[s] for s in SUBJECTS]
                for group in groups:
                    for run in measure(group, case, args.seconds, args.warm_up, args.domain_id, Path(logs),
                                       args.intake_poll_period):
                        run["repeat"] = repeat
                        print(f"{case:<22} {run['subject']:<10} whole process {run['total_cpu_ms_per_frame']:6.2f} "
                              f"ms/frame (Fast DDS threads {run['dds_threads_cpu_ms_per_frame']:.2f}, other threads "
                              f"{run['other_threads_cpu_ms_per_frame']:.2f}; {run['minor_faults_per_frame']:.0f} "
                              "page faults)", flush=True)
                        runs.append(run)
    loop = (loop_before, loop_seconds())
    added, others = added_by_segmenter(runs), added_by_segmenter(runs, "other_threads_cpu_ms_per_frame")
    for case, values in added.items():
        print(f"{case:<22} the segmenter adds {_summary(values)} ms/frame to taking the streams (other threads "
              f"{_summary(others[case])})")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, {"benchmark": "bench_segmenter_process", "command": command, "seconds": args.seconds,
                                 "warm_up_s": args.warm_up, "period_s": PERIOD_S,
                                 "intake_poll_period_s": args.intake_poll_period, "repeat": args.repeat,
                                 "side_by_side": args.side_by_side,
                                 "runs": runs,
                                 "segmenter_minus_take_only_ms_per_frame": {
                                     case: statistics.median(v) for case, v in added.items()},
                                 "segmenter_minus_take_only_ms_per_frame_runs": added,
                                 "other_threads_segmenter_minus_take_only_ms_per_frame": {
                                     case: statistics.median(v) for case, v in others.items()},
                                 "other_threads_segmenter_minus_take_only_ms_per_frame_runs": others,
                                 "loop_10m_s": loop[0], "loop_10m_s_after": loop[1]})
    atomic_write_text(args.out.with_suffix(".md"), markdown(runs, loop, command))
    print(f"wrote {args.out} and {args.out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
