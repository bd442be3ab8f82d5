"""`make bench-end`: how soon an action is recognised as ended without executive hints (a benchmark, not a test).

Simulates endless-use streams (the simulator node's sequence: a still start, actions with the idle time between
them) on seeds of its own, feeds their frames to the segmenter's boundary core with no boundary hints, once by
stillness only (hold_time_s) and once with the end-pose model (the bundle's, or one fitted on --dataset), and
judges every closed action against the simulator's ground truth: the delay from the end of the robot's motion (its
last moving frame inside the action) to the frame that closed it, in stream seconds (= wall seconds at speed
factor 1; the live graph adds the segmenter's and captioner's processing, see `make bench-live`), and the actions
split (closed in several parts), merged (two in one closed action) and lost. Prints a table and writes JSON.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robocap_data.bundle import BundleError, default_bundle_path, open_bundle
from robocap_data.stream.boundaries import ActionSegmenter, BoundaryConfig, fit_end_pose
from robocap_data.stream.end_pose import SECTION, EndPoseModel, moving_flags
from robocap_data.stream.frames import Frame
from robocap_msgs_py.cli import OneLineParser, fail, int_option
from robocap_msgs_py.files import atomic_write_json
from robocap_sim.config import SimConfig
from robocap_sim.simulator import HomeSimulator

NS = 1_000_000_000
_NO_IMAGE = np.zeros((0, 0, 3), dtype=np.uint8)


@dataclass(frozen=True)
class Stream:
    """One simulated stream: frames (no images) and the ground-truth span of each action (frame indices)."""

    seed: int
    frames: tuple[Frame, ...]
    actions: tuple[tuple[int, int, str], ...]
    """(first frame, last frame, kind) of each action."""


def simulate_stream(seed: int, actions: int, start_still_s: float = 4.0) -> Stream:
    """What the simulator node publishes for `actions` actions of `seed` (stamps = simulated time)."""
    config = SimConfig()
    frames: list[Frame] = []
    spans: list[tuple[int, int, str]] = []

    def add(obs: Any) -> None:
        frames.append(Frame(round(obs.t * NS) + NS, np.asarray(obs.joints, dtype=np.float64),
                            np.asarray(obs.twist, dtype=np.float64), _NO_IMAGE))

    with HomeSimulator(config, seed) as sim:
        for obs in sim.idle(start_still_s):
            add(obs)
        for _ in range(actions):
            spec = sim.sample_action()
            first = len(frames)
            for obs in sim.perform(spec):
                add(obs)
            spans.append((first, len(frames) - 1, spec.kind.value))
            for obs in sim.idle(config.idle_between_actions_s):
                add(obs)
    return Stream(seed, tuple(frames), tuple(spans))


def judge(stream: Stream, config: BoundaryConfig, model: EndPoseModel | None) -> dict[str, Any]:
    """Run the boundary core over a stream (no hints) and judge it against the ground truth."""
    segmenter = ActionSegmenter(config, model)
    closed: list[tuple[int, int, int, str]] = []  # start stamp, end stamp, stamp of the closing frame, closed_by
    for frame in stream.frames:
        for seg in segmenter.push(frame):
            closed.append((seg.start_stamp_ns, seg.end_stamp_ns, frame.stamp_ns, seg.closed_by))
    for seg in segmenter.flush():
        closed.append((seg.start_stamp_ns, seg.end_stamp_ns, stream.frames[-1].stamp_ns, "flush"))
    joints = np.stack([f.joints for f in stream.frames])
    twist = np.stack([f.twist for f in stream.frames])
    moving = moving_flags(joints, twist, config.joint_tolerance, config.twist_tolerance)
    stamps = [f.stamp_ns for f in stream.frames]
    latencies: list[float] = []
    split = lost = 0
    per_action = []
    for first, last, kind in stream.actions:
        start_ns, end_ns = stamps[first], stamps[last]
        inside = [c for c in closed if c[0] <= end_ns and c[1] >= start_ns]
        motion = [i for i in range(first, last + 1) if moving[i]]
        motion_end_ns = stamps[motion[-1]] if motion else end_ns
        entry: dict[str, Any] = {"kind": kind, "parts": len(inside)}
        if not inside:
            lost += 1
        else:
            if len(inside) > 1:
                split += 1
            delay = (inside[-1][2] - motion_end_ns) / NS
            latencies.append(delay)
            entry.update(delay_s=delay, closed_by=[c[3] for c in inside])
        per_action.append(entry)
    merged = sum(1 for c in closed
                 if sum(1 for first, last, _ in stream.actions if c[0] <= stamps[last] and c[1] >= stamps[first]) > 1)
    spurious = sum(1 for c in closed
                   if not any(c[0] <= stamps[last] and c[1] >= stamps[first] for first, last, _ in stream.actions))
    return {"seed": stream.seed, "actions": len(stream.actions), "closed": len(closed), "split": split,
            "merged": merged, "lost": lost, "spurious": spurious, "delays_s": latencies,
            "closed_by": {k: sum(1 for c in closed if c[3] == k) for k in sorted({c[3] for c in closed})},
            "partial_start": segmenter.lost.get("partial_start", 0), "per_action": per_action}


def _end_model(model_dir: str, dataset: str | None) -> tuple[EndPoseModel, str]:
    if dataset:
        from robocap_data.dataset import load_dataset

        data = load_dataset(dataset)
        return (fit_end_pose(ep.recording for ep in data.episodes),
                f"fitted on {dataset} ({len(data.episodes)} episodes, seed {data.manifest.seed})")
    path = model_dir or str(default_bundle_path())
    bundle = open_bundle(path)
    if SECTION not in bundle.manifest:
        fail(f"--model: {path} has no {SECTION}; give --dataset to fit one (e.g. the bundle's training set)")
    return EndPoseModel.from_dict(bundle.manifest[SECTION]), f"from bundle {path}"


def _summary(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    delays = [d for r in results for d in r["delays_s"]]
    arr = np.array(delays) if delays else np.array([np.nan])
    total = sum(r["actions"] for r in results)
    return {"actions": total, "delay_p50_s": float(np.percentile(arr, 50)),
            "delay_p95_s": float(np.percentile(arr, 95)), "delay_max_s": float(arr.max()),
            **{k: sum(r[k] for r in results) for k in ("split", "merged", "lost", "spurious", "partial_start")},
            "split_or_merged_percent": 100.0 * sum(r["split"] + r["merged"] for r in results) / max(total, 1)}


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="bench_end", description=__doc__)
    parser.add_argument("--seeds", default="301,302,303,304,305",
                        help="simulator seeds of the streams (default 301..305: used by no training or tuning)")
    parser.add_argument("--actions", type=int_option(1), default=20, help="actions per seed (default 20)")
    parser.add_argument("--model", default="", help="bundle whose end-pose model is used (default: the shipped one)")
    parser.add_argument("--dataset", default=None,
                        help="fit the end-pose model on this dataset instead (e.g. the bundle's training set)")
    parser.add_argument("--json", default="docs/results/bench/end.json", help="where to write the figures")
    args = parser.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        fail(f"--seeds: expected comma-separated integers, got {args.seeds!r}")
    try:
        model, source = _end_model(args.model, args.dataset)
    except (BundleError, ValueError, OSError) as exc:
        fail(f"end-pose model: {exc}")
    config = BoundaryConfig()
    modes: dict[str, list[dict[str, Any]]] = {"stillness only": [], "end-pose model": []}
    for seed in seeds:
        started = time.perf_counter()
        stream = simulate_stream(seed, args.actions)
        print(f"seed {seed}: {len(stream.actions)} actions, {len(stream.frames)} frames "
              f"({time.perf_counter() - started:.0f} s)", flush=True)
        modes["stillness only"].append(judge(stream, config, None))
        modes["end-pose model"].append(judge(stream, config, model))
    summaries = {mode: _summary(results) for mode, results in modes.items()}
    print(f"\nend-pose model {source}; hold_time_s {config.hold_time_s}, end_pose_frames {config.end_pose_frames}, "
          f"seeds {seeds}, no boundary hints")
    header = f"{'mode':<16} {'actions':>7} {'p50 s':>6} {'p95 s':>6} {'max s':>6} {'split':>5} {'merged':>6} " \
             f"{'lost':>4} {'spurious':>8}"
    print(header)
    for mode, s in summaries.items():
        print(f"{mode:<16} {s['actions']:>7} {s['delay_p50_s']:>6.2f} {s['delay_p95_s']:>6.2f} "
              f"{s['delay_max_s']:>6.2f} {s['split']:>5} {s['merged']:>6} {s['lost']:>4} {s['spurious']:>8}")
    print("(delay: from the last moving frame of an action to the frame that closed it, stream seconds; targets "
          "p95 <= 1.0 s, split + merged <= 1 %)")
    out = Path(args.json)
    atomic_write_json(out, {"end_pose_model": source, "seeds": seeds, "actions_per_seed": args.actions,
                            "boundary_config": {"hold_time_s": config.hold_time_s,
                                                "end_pose_frames": config.end_pose_frames},
                            "summary": summaries, "runs": modes,
                            "targets": {"delay_p95_s": 1.0, "split_or_merged_percent": 1.0}})
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
