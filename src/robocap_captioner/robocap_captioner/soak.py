"""Soak run: the whole graph at 10x simulated speed for a long time, checking that nothing is lost or leaks.

    ros2 run robocap_captioner soak                 # 1 hour
    ros2 run robocap_captioner soak --minutes 2     # CI size

Prints captions produced against actions performed (target: none lost), caption accuracy per window of 10
actions, the resident memory of every node after its first action and at the end (target: growth < 5 %),
the warnings reported on /diagnostics, and writes it all as JSON.
"""

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph

NODES = ("sim", "segmenter", "captioner")


def rss_kib(pid: int) -> int | None:
    """Resident set size of a process (KiB), None if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _rss(graph: LiveGraph) -> dict[str, int | None]:
    return {name: rss_kib(graph.processes[name].process.pid) for name in NODES}


def windows(record: GraphRecord, size: int) -> list[dict[str, Any]]:
    """Per window of `size` actions: how many were captioned and how many captions were fully right."""
    out = []
    for start in range(0, len(record.outcomes), size):
        chunk = record.outcomes[start:start + size]
        out.append({
            "actions": f"{start}-{start + len(chunk) - 1}",
            "captioned": sum(o.caption is not None for o in chunk),
            "fully_correct_pct": round(100.0 * sum(o.correct for o in chunk) / len(chunk), 1),
        })
    return out


def summarise(record: GraphRecord, rss_start: dict[str, int | None], rss_end: dict[str, int | None],
              minutes: float, wall_s: float, window: int) -> dict[str, Any]:
    """Everything the soak reports, as a JSON-able dict."""
    performed = len(record.outcomes)
    captioned = sum(o.caption is not None for o in record.outcomes)
    latencies = sorted(o.latency_s for o in record.outcomes if o.latency_s is not None)
    growth = {
        name: (round(100.0 * (rss_end[name] - rss_start[name]) / rss_start[name], 2)  # type: ignore[operator]
               if rss_start.get(name) and rss_end.get(name) else None)
        for name in NODES
    }
    seg = record.diagnostics.get("robocap_segmenter", {})
    cap = record.diagnostics.get("robocap_captioner", {})
    warnings = {
        "non_ok_reports": dict(record.diagnostic_levels),
        "rejected_messages": {n: sum(int(v) for k, v in d.items() if k.startswith("rejected/"))
                              for n, d in (("segmenter", seg), ("captioner", cap))},
        "lost_actions": {k: int(v) for k, v in seg.items() if k.startswith("lost_actions/")},
        "uncaptioned_actions": int(seg.get("uncaptioned_actions", "0")),
        "dropped_frames": {k: int(v) for k, v in seg.items() if k.startswith("dropped_frames/")},
        "clock_resets": int(seg.get("clock_resets", "0")),
        "stream_stalls": int(seg.get("stream_stalls", "0")),
    }
    return {
        "minutes_requested": minutes,
        "wall_s": round(wall_s, 1),
        "actions_performed": performed,
        "captions": captioned,
        "lost": performed - captioned,
        "unmatched_captions": len(record.unmatched_captions),
        "fully_correct_pct": round(100.0 * sum(o.correct for o in record.outcomes) / max(performed, 1), 1),
        "windows": windows(record, window),
        "latency_s": {"p50": round(statistics.median(latencies), 3) if latencies else None,
                      "p95": round(latencies[int(0.95 * (len(latencies) - 1))], 3) if latencies else None},
        "rss_kib_start": rss_start,
        "rss_kib_end": rss_end,
        "rss_growth_pct": growth,
        "diagnostics_received": record.diagnostics_received,
        "warnings": warnings,
        "segmenter_frames": int(seg.get("frames", "0")),
    }


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def run(args: argparse.Namespace) -> dict[str, Any]:
    config = GraphConfig(actions=100_000, speed_factor=args.speed, seed=args.seed, model=args.model,
                         domain_id=args.domain, log_dir=args.log_dir, drain_timeout_s=20.0)
    if args.log_dir is not None:
        args.log_dir.mkdir(parents=True, exist_ok=True)
    graph = LiveGraph(config)
    died: str | None = None
    started = time.monotonic()
    try:
        graph.start_nodes()
        graph.start_sim()
        # Memory at start: once every node has done its first action (lazy allocations are behind us).
        deadline = time.monotonic() + 120
        while not any(o.caption is not None for o in graph.record.outcomes) and time.monotonic() < deadline:
            graph.spin_for(0.5)
        rss_start = _rss(graph)
        end = started + 60.0 * args.minutes
        next_report = time.monotonic() + 60.0
        while time.monotonic() < end:
            graph.spin_for(min(1.0, max(end - time.monotonic(), 0.0)))
            for name in NODES:
                if graph.processes[name].poll() is not None:
                    died = name
            if died:
                break
            if time.monotonic() >= next_report:
                next_report += 60.0
                r = graph.record
                print(f"[{(time.monotonic() - started) / 60:.0f} min] {len(r.outcomes)} actions, "
                      f"{sum(o.caption is not None for o in r.outcomes)} captions, "
                      f"{sum(o.correct for o in r.outcomes)} fully right; rss {_rss(graph)}", flush=True)
        rss_end = _rss(graph)
        # Stop the simulator; the action it was in the middle of never finished, so it is not counted.
        graph.processes["sim"].stop()
        drain = time.monotonic() + config.drain_timeout_s
        while time.monotonic() < drain and any(o.caption is None for o in graph.record.outcomes):
            graph.spin_for(0.2)
        graph.spin_for(1.5)
    finally:
        codes = graph.stop()
    summary = summarise(graph.record, rss_start, rss_end, args.minutes, time.monotonic() - started, args.window)
    summary["exit_codes"] = codes
    summary["node_died"] = died
    return summary


def _print(summary: dict[str, Any]) -> None:
    print(f"actions performed {summary['actions_performed']}, captions {summary['captions']}, "
          f"lost {summary['lost']} (target 0), unmatched captions {summary['unmatched_captions']}")
    print(f"fully correct {summary['fully_correct_pct']} %; latency p50 {summary['latency_s']['p50']} s, "
          f"p95 {summary['latency_s']['p95']} s")
    print("window          captioned  fully correct %")
    for w in summary["windows"]:
        print(f"{w['actions']:<15} {w['captioned']:>9}  {w['fully_correct_pct']:>15}")
    print("node        rss start KiB  rss end KiB  growth %  (target < 5 %)")
    for name in NODES:
        print(f"{name:<11} {summary['rss_kib_start'][name]!s:>13}  {summary['rss_kib_end'][name]!s:>11}  "
              f"{summary['rss_growth_pct'][name]!s:>8}")
    print(f"warnings: {json.dumps(summary['warnings'], sort_keys=True)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="soak", description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="how long to run (default 60)")
    parser.add_argument("--speed", type=float, default=10.0, help="simulated seconds per wall second (default 10)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model", default="", help="bundle directory (default: the shipped one)")
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "191")),
                        help="ROS domain id (default: $ROS_DOMAIN_ID or 191)")
    parser.add_argument("--window", type=int, default=10, help="actions per accuracy window (default 10)")
    parser.add_argument("--out", type=Path, default=Path("soak.json"), help="JSON report (default soak.json)")
    parser.add_argument("--log-dir", type=Path, default=None, help="node logs go here")
    args = parser.parse_args(argv)
    if not args.minutes > 0:
        print("error: --minutes: must be > 0; e.g. --minutes 2", file=sys.stderr)
        return 2
    if args.window < 1:
        print("error: --window: must be >= 1", file=sys.stderr)
        return 2
    if not 0 <= args.domain <= 232:
        print("error: --domain: must be in [0, 232]", file=sys.stderr)
        return 2
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    try:
        summary = run(args)
    except (RuntimeError, TimeoutError) as exc:
        print(f"error: the graph failed: {exc}", file=sys.stderr)
        return 1
    _write_json(args.out, summary)
    _print(summary)
    print(f"wrote {args.out}")
    return 1 if summary["node_died"] else 0


if __name__ == "__main__":
    sys.exit(main())
