"""`make bench-end-live`: how soon a caption comes after the robot stops, live, with and without executive hints (a
benchmark, not a test). Prints a markdown table, writes it and the JSON.

Runs the three nodes as `ros2 run` would (LiveGraph) at real time on simulator seeds of its own, once per seed with
the executive's boundary hints and once without them (simulator publish_boundaries false, segmenter
use_boundary_topic false: actions end by the bundle's end-pose model, else by stillness for hold_time_s). Per action,
against the simulator's ground truth:
- latency after the end of motion: wall time from the robot's last moving frame of the action to the caption (the
  caption's arrival minus the ground truth's, which the simulator publishes with the action's last frame, plus the
  stamp time from the last moving frame to that last frame; at speed factor 1 stamp time is wall time). Without
  hints this "after last frame" part can be negative: some actions (a pick-up holding the object up) go on still
  after the last motion, and the end-pose model closes them before the simulator calls them done;
- latency after the closing frame with hints (the hint's frame is the action's last frame): the processing alone;
- split (closed in several parts), merged (one closed action over two), lost (never closed), spurious (closed with
  no action), from the segmenter's closed actions; captions fully right.
--end-pose-dataset fits the end-pose model on a dataset (the bundle's training set) into a temporary copy of the
bundle, as `check_bundle add-end-pose` does, for a bundle that has none yet.
"""

import contextlib
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from std_msgs.msg import String

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_captioner.percentiles import fmt, percentiles
from robocap_data.bundle import BundleError, copy_with_section, default_bundle_path, open_bundle
from robocap_data.language.grading import grade_caption
from robocap_data.stream.boundaries import BoundaryConfig, fit_end_pose
from robocap_data.stream.end_pose import SECTION, moving_flags
from robocap_msgs_py import topics
from robocap_msgs_py.cli import OneLineParser, fail, int_option
from robocap_msgs_py.conversions import MessageRejected
from robocap_msgs_py.files import atomic_write_json, atomic_write_text
from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS
from robocap_msgs_py.wire import CaptionDetail, ClosedAction

MODES = {"no hints": False, "hints": True}
"""Run name -> whether the executive's boundary hints are published and used."""


def _run(config: GraphConfig) -> tuple[GraphRecord, list[ClosedAction], list[tuple[CaptionDetail, float]]]:
    """One run of the graph; its record (with frames), every action the segmenter closed and every caption detail
    with its arrival (time.monotonic). Without hints a caption may come before the action's ground truth (the
    simulator's action goes on still after the robot's last motion, e.g. a pick-up holding the object up), which
    LiveGraph then cannot pair: the judge pairs them by stamps."""
    closed: list[ClosedAction] = []
    captions: list[tuple[CaptionDetail, float]] = []

    def on_closed(msg: String) -> None:
        with contextlib.suppress(MessageRejected):
            closed.append(ClosedAction.from_msg(msg))

    def on_caption(msg: String) -> None:
        with contextlib.suppress(MessageRejected):
            captions.append((CaptionDetail.from_msg(msg), time.monotonic()))

    graph = LiveGraph(config)
    try:
        graph.node.create_subscription(String, topics.CLOSED_ACTION, on_closed, ACTION_QOS)
        graph.node.create_subscription(String, topics.CAPTION_DETAIL, on_caption, EVENT_QOS)
        record = graph.run()
    finally:
        codes = graph.stop()
    if any(codes.values()):
        raise RuntimeError(f"a node exited with an error: {codes} (logs in {config.log_dir})")
    return record, closed, captions


def judge(record: GraphRecord, closed: list[ClosedAction], captions: list[tuple[CaptionDetail, float]],
          speed_factor: float, boundary: BoundaryConfig) -> dict[str, Any]:
    """Per action latency after the end of motion and the split/merged/lost/spurious counts of one run."""
    stamps = np.array([f.stamp_ns for f in record.frames], dtype=np.int64)
    moving = (moving_flags(np.stack([f.joints for f in record.frames]), np.stack([f.twist for f in record.frames]),
                           boundary.joint_tolerance, boundary.twist_tolerance)
              if record.frames else np.zeros(0, dtype=bool))
    actions = []
    for outcome in record.outcomes:
        truth = outcome.truth
        start_ns, end_ns = int(truth.start_stamp_ns), int(truth.end_stamp_ns)  # type: ignore[call-overload]
        inside = (stamps >= start_ns) & (stamps <= end_ns)
        motion = stamps[inside & moving]
        motion_end_ns = int(motion[-1]) if motion.size else end_ns
        parts = [c for c in closed if c.start_stamp_ns <= end_ns and c.end_stamp_ns >= start_ns]
        entry: dict[str, Any] = {"index": truth.index, "kind": truth.kind, "parts": len(parts),
                                 "closed_by": [c.closed_by for c in parts], "grade": None,
                                 "motion_end_to_last_frame_s": (end_ns - motion_end_ns) / 1e9 / speed_factor}
        mine = [(truth.overlap_ns(d.start_stamp_ns, d.end_stamp_ns), d, t) for d, t in captions]
        mine = [m for m in mine if m[0] > 0]
        if mine:
            _, detail, arrived = max(mine, key=lambda m: m[0])
            entry["grade"] = grade_caption(detail.caption, truth.slots)
            entry["after_last_frame_s"] = arrived - outcome.truth_received_s
            entry["after_motion_end_s"] = entry["after_last_frame_s"] + entry["motion_end_to_last_frame_s"]
        actions.append(entry)

    def overlapped(c: ClosedAction) -> int:
        return sum(1 for o in record.outcomes
                   if c.start_stamp_ns <= int(o.truth.end_stamp_ns)  # type: ignore[call-overload]
                   and c.end_stamp_ns >= int(o.truth.start_stamp_ns))  # type: ignore[call-overload]

    seg = record.diagnostics.get("robocap_segmenter", {})
    return {"actions": actions, "closed": len(closed),
            "split": sum(a["parts"] > 1 for a in actions), "lost": sum(a["parts"] == 0 for a in actions),
            "merged": sum(overlapped(c) > 1 for c in closed), "spurious": sum(overlapped(c) == 0 for c in closed),
            "segmenter_lost_actions": {k.split("/", 1)[1]: int(v) for k, v in seg.items()
                                       if k.startswith("lost_actions/")},
            "uncaptioned_actions": int(seg.get("uncaptioned_actions", "0")),
            "end_pose_model": seg.get("end_pose_model", "")}


def summarize(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The figures of one mode over all its seeds."""
    actions = [a for r in runs for a in r["actions"]]
    closed_by: dict[str, int] = {}
    for a in actions:
        for c in a["closed_by"]:
            closed_by[c] = closed_by.get(c, 0) + 1
    return {
        "actions": len(actions),
        "captioned": sum("after_last_frame_s" in a for a in actions),
        "fully_right": sum(a["grade"] == "a" for a in actions),
        "after_motion_end_ms": percentiles([1000 * a["after_motion_end_s"] for a in actions
                                             if "after_motion_end_s" in a]),
        "after_last_frame_ms": percentiles([1000 * a["after_last_frame_s"] for a in actions
                                             if "after_last_frame_s" in a]),
        **{k: sum(r[k] for r in runs) for k in ("split", "merged", "lost", "spurious", "closed",
                                                "uncaptioned_actions")},
        "segmenter_lost_actions": sum(sum(r["segmenter_lost_actions"].values()) for r in runs),
        "closed_by": closed_by,
    }


def markdown(figures: dict[str, Any]) -> str:
    rows = ["| mode | actions | captioned | fully right | after motion end p50 / p95 / max (ms) | after last frame "
            "p50 / p95 (ms) | split | merged | lost | spurious | closed by |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for mode, s in figures["summary"].items():
        m, f = s["after_motion_end_ms"], s["after_last_frame_ms"]
        rows.append(f"| {mode} | {s['actions']} | {s['captioned']} | {s['fully_right']} | {fmt(m['p50'], '.0f')} / "
                    f"{fmt(m['p95'], '.0f')} / {fmt(m['max'], '.0f')} | {fmt(f['p50'], '.0f')} / "
                    f"{fmt(f['p95'], '.0f')} | {s['split']} | "
                    f"{s['merged']} | {s['lost'] + s['segmenter_lost_actions']} | {s['spurious']} | "
                    f"{', '.join(f'{k} {v}' for k, v in sorted(s['closed_by'].items()))} |")
    head = (f"Live graph at speed x{figures['speed_factor']}, simulator seeds {figures['seeds']}, bundle "
            f"{figures['bundle']}; end-pose model: {figures['end_pose_model']}. Load average at the start "
            f"{figures['load_average_start']}, at the end {figures['load_average_end']}. Targets: without hints "
            "<= 1000 ms p95 after the end of motion and <= 1 % split or merged; with hints <= 50 ms p95 after the "
            "closing frame (= the action's last frame).")
    return head + "\n\n" + "\n".join(rows) + "\n"


def _write(figures: dict[str, Any], out: Path) -> None:
    atomic_write_json(out.with_suffix(".json"), figures)
    atomic_write_text(out.with_suffix(".md"), markdown(figures))


def _bundle(model: str, dataset: str | None, scratch: Path) -> tuple[str, str]:
    """The bundle to run and what its end-pose model is."""
    path = model or str(default_bundle_path())
    if not dataset:
        has = SECTION in open_bundle(path).manifest
        return path, ("the bundle's own" if has else "none (no hints: stillness for hold_time_s)")
    from robocap_data.dataset import load_dataset

    data = load_dataset(dataset)
    end_model = fit_end_pose(ep.recording for ep in data.episodes)
    out = scratch / "bundle"
    copy_with_section(path, out, SECTION, end_model.to_dict())
    return str(out), (f"fitted on {dataset} ({len(data.episodes)} episodes, dataset seed {data.manifest.seed}; "
                      f"{end_model.trained_on})")


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="bench_end_live", description=__doc__)
    parser.add_argument("--seeds", default="302,303,304,305", help="simulator seeds (default 302,303,304,305)")
    parser.add_argument("--actions", type=int_option(1), default=10, help="actions per seed without hints (10)")
    parser.add_argument("--hint-actions", type=int_option(1), default=5, help="actions per seed with hints (5)")
    parser.add_argument("--speed-factor", type=float, default=1.0, help="simulator speed (1.0: real time)")
    parser.add_argument("--model", default="", help="bundle (default: the shipped one)")
    parser.add_argument("--end-pose-dataset", help="fit the end-pose model on this dataset into a temporary copy of "
                                                   "the bundle (for a bundle without one)")
    parser.add_argument("--out", default="out/bench/end_live", help="writes OUT.json and OUT.md")
    args = parser.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        fail(f"--seeds: expected comma-separated integers, got {args.seeds!r}")
    if not 0 < args.speed_factor <= 1000:
        fail(f"--speed-factor: must be in (0, 1000], got {args.speed_factor}")
    scratch = Path(tempfile.mkdtemp(prefix="robocap-bench-end-live-"))
    try:
        bundle, end_pose = _bundle(args.model, args.end_pose_dataset, scratch)
    except (BundleError, ValueError) as exc:  # DatasetError is a ValueError
        fail(f"--model / --end-pose-dataset: {exc}")
    domain = int(os.environ.get("ROS_DOMAIN_ID", "21"))
    figures: dict[str, Any] = {"speed_factor": args.speed_factor, "seeds": seeds, "bundle": args.model or "shipped",
                               "end_pose_model": end_pose, "load_average_start": round(os.getloadavg()[0], 1),
                               "runs": {}, "summary": {}}
    boundary = BoundaryConfig()
    for mode, hints in MODES.items():
        runs = []
        for seed in seeds:
            actions = args.hint_actions if hints else args.actions
            print(f"{mode}: seed {seed}, {actions} actions at x{args.speed_factor} ...", flush=True)
            logs = scratch / f"{'hints' if hints else 'nohints'}-{seed}"
            logs.mkdir()
            config = GraphConfig(actions=actions, speed_factor=args.speed_factor, seed=seed, model=bundle,
                                 use_boundary_topic=hints, domain_id=domain, record_frames=True, log_dir=logs,
                                 parameters={"sim": {"publish_boundaries": hints}})
            record, closed, captions = _run(config)
            run = {"seed": seed, **judge(record, closed, captions, args.speed_factor, boundary)}
            runs.append(run)
            done = [a for a in run["actions"] if "after_motion_end_s" in a]
            print(f"  {len(done)}/{len(run['actions'])} captioned, after motion end p50 "
                  f"{statistics.median(a['after_motion_end_s'] for a in done) if done else float('nan'):.2f} s, "
                  f"split {run['split']} merged {run['merged']} lost {run['lost']}", flush=True)
            figures["runs"][mode] = runs
            figures["summary"][mode] = summarize(runs)
            figures["load_average_end"] = round(os.getloadavg()[0], 1)
            _write(figures, Path(args.out))  # after every run: a long benchmark cut short keeps what it measured
    table = markdown(figures)
    print(table)
    out = Path(args.out)
    print(f"written {out.with_suffix('.json')} and {out.with_suffix('.md')} (node logs in {scratch})")
    print(json.dumps({m: s["after_motion_end_ms"] for m, s in figures["summary"].items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
