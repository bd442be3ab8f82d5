"""Soak run: the whole graph at 10x simulated speed for a long time, checking that nothing is lost or leaks.

    ros2 run robocap_captioner soak                 # 1 hour
    ros2 run robocap_captioner soak --minutes 1     # CI size (tests/test_soak.py)

Prints captions produced against actions performed (target: none lost), caption accuracy per window of 10
actions, the resident memory of every node after its first action, after a warm-up and at the end (target: growth
from warm to end < 5 %), the warnings reported on /diagnostics, and writes it all as JSON, with a PNG of memory and
accuracy over time.

Why a warm-up: a node's memory may rise early while lazy allocations and caches fill (with oneDNN on, the captioner
grew by some 25 MB over its first thousand captions, one cached LSTM primitive per input length; decoding now runs
without oneDNN), so growth after the warm-up is what shows a leak. Both figures are reported.
"""

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_captioner.percentiles import percentiles
from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.config import ConfigError, add_options
from robocap_msgs_py.files import atomic_save_figure, atomic_write_json, atomic_write_text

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


def growth_pct(before: dict[str, int | None], after: dict[str, int | None]) -> dict[str, float | None]:
    """Per node, RSS growth from `before` to `after` in percent (None if a process was gone)."""
    out: dict[str, float | None] = {}
    for name in NODES:
        b, a = before.get(name), after.get(name)
        out[name] = round(100.0 * (a - b) / b, 2) if a and b else None
    return out


def summarise(record: GraphRecord, rss_start: dict[str, int | None], rss_warm: dict[str, int | None],
              rss_end: dict[str, int | None], minutes: float, wall_s: float, window: int) -> dict[str, Any]:
    """Everything the soak reports, as a JSON-able dict."""
    performed = len(record.outcomes)
    captioned = sum(o.caption is not None for o in record.outcomes)
    latencies = sorted(o.latency_s for o in record.outcomes if o.latency_s is not None)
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
        "latency_s": percentiles(latencies, digits=3),
        "rss_kib_start": rss_start,
        "rss_kib_warm": rss_warm,
        "rss_kib_end": rss_end,
        "rss_growth_warm_to_end_pct": growth_pct(rss_warm, rss_end),
        "rss_growth_from_first_action_pct": growth_pct(rss_start, rss_end),
        "diagnostics_received": record.diagnostics_received,
        "warnings": warnings,
        "segmenter_frames": int(seg.get("frames", "0")),
    }


def sample_period_s(minutes: float) -> float:
    """Seconds between two samples of the series: a minute, or less for short runs (at least 12 points)."""
    return min(60.0, max(5.0, 60.0 * minutes / 12))


def warmup_minutes(args: argparse.Namespace) -> float:
    """Minutes after the start at which the 'warm' RSS is taken: --warmup-minutes, else a quarter of the run
    (at most 10)."""
    return float(args.warmup_minutes) if args.warmup_minutes is not None else min(10.0, args.minutes / 4)


def plot(summary: dict[str, Any], path: Path) -> None:
    """RSS of each node and the running fully-correct rate over the run, as a PNG (written atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = summary["series"]
    fig, (ax_rss, ax_acc) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    minutes = [p["minute"] for p in series]
    for name in NODES:
        ax_rss.plot(minutes, [(p["rss_kib"][name] or 0) / 1024 for p in series], marker=".", label=name)
    ax_rss.axvline(summary["warmup_minutes"], color="grey", linestyle=":", label="warm-up")
    ax_rss.set_ylabel("RSS (MiB)")
    ax_rss.legend(loc="center right")
    ax_acc.plot(minutes, [100.0 * p["fully_correct"] / max(p["actions"], 1) for p in series], label="fully correct")
    ax_acc.plot(minutes, [100.0 * p["captions"] / max(p["actions"], 1) for p in series], label="captioned")
    ax_acc.set_ylabel("% of actions so far")
    ax_acc.set_xlabel("minutes")
    ax_acc.legend(loc="lower right")
    fig.suptitle(f"soak: {summary['actions_performed']} actions at x{summary['speed']}, "
                 f"{summary['lost']} lost")
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=100)


SOAK = GraphConfig(actions=100_000, speed_factor=10.0, drain_timeout_s=20.0)
"""The soak's graph unless options change it: endless in practice (100,000 actions), at x10."""


def run(args: argparse.Namespace, config: GraphConfig) -> dict[str, Any]:
    if args.log_dir is not None:
        args.log_dir.mkdir(parents=True, exist_ok=True)
    graph = LiveGraph(config)
    died: str | None = None
    interrupted = False
    series: list[dict[str, Any]] = []
    started = time.monotonic()
    try:
        graph.start_nodes()
        graph.start_sim()
        # Memory at start: once every node has done its first action (lazy allocations are behind us).
        deadline = time.monotonic() + 120
        while not any(o.caption is not None for o in graph.record.outcomes) and time.monotonic() < deadline:
            graph.spin_for(0.5)
        rss_start = _rss(graph)
        warm_at = started + 60.0 * warmup_minutes(args)
        rss_warm: dict[str, int | None] | None = None
        end = started + 60.0 * args.minutes
        period = sample_period_s(args.minutes)
        next_report = time.monotonic() + period

        def sample() -> None:
            r = graph.record
            now = _rss(graph)
            series.append({"minute": round((time.monotonic() - started) / 60, 2), "actions": len(r.outcomes),
                           "captions": sum(o.caption is not None for o in r.outcomes),
                           "fully_correct": sum(o.correct for o in r.outcomes), "rss_kib": now})
            print(f"[{series[-1]['minute']:.1f} min] {len(r.outcomes)} actions, {series[-1]['captions']} captions, "
                  f"{series[-1]['fully_correct']} fully right; rss {now}", flush=True)

        try:
            while time.monotonic() < end:
                graph.spin_for(min(1.0, max(end - time.monotonic(), 0.0)))
                for name in NODES:
                    if graph.processes[name].poll() is not None:
                        died = name
                if died:
                    break
                if rss_warm is None and time.monotonic() >= warm_at:
                    rss_warm = _rss(graph)
                if time.monotonic() >= next_report:
                    next_report += period
                    sample()
        except KeyboardInterrupt:  # Ctrl-C: stop early, but still report what ran
            interrupted = True
            print("interrupted: stopping the graph and writing the report of what ran", flush=True)
        if not died and not interrupted:
            sample()
        rss_end = _rss(graph)
        rss_warm = rss_warm or rss_start
        # Stop the simulator; the action it was in the middle of never finished, so it is not counted.
        graph.processes["sim"].stop()
        drain = time.monotonic() + (2.0 if interrupted else config.drain_timeout_s)
        while time.monotonic() < drain and any(o.caption is None for o in graph.record.outcomes):
            graph.spin_for(0.2)
        graph.spin_for(0.5 if interrupted else 1.5)
    finally:
        codes = graph.stop()
    summary = summarise(graph.record, rss_start, rss_warm, rss_end, args.minutes, time.monotonic() - started,
                        args.window)
    summary["warmup_minutes"] = warmup_minutes(args)
    summary["series"] = series
    summary["exit_codes"] = codes
    summary["node_died"] = died
    summary["interrupted"] = interrupted
    return summary


def markdown(summary: dict[str, Any], png_name: str | None) -> str:
    """The soak's report as markdown (the figures of the JSON that people look at)."""
    w = summary["warnings"]
    lines = [
        f"# Soak: {summary['wall_s'] / 60:.1f} min at x{summary['speed']}"
        + (" (interrupted)" if summary["interrupted"] else ""),
        "",
        f"- actions performed **{summary['actions_performed']}**, captions **{summary['captions']}**, "
        f"lost **{summary['lost']}** (target 0), captions matching no action {summary['unmatched_captions']}",
        f"- fully correct (action, object, place) **{summary['fully_correct_pct']} %**; caption latency after the "
        f"closing frame p50 {summary['latency_s']['p50']} s, p95 {summary['latency_s']['p95']} s",
        f"- node exit codes {summary['exit_codes']}; a node died: {summary['node_died'] or 'no'}",
        f"- /diagnostics: rejected messages {w['rejected_messages']}, lost actions {w['lost_actions']}, "
        f"uncaptioned {w['uncaptioned_actions']}, dropped frames {w['dropped_frames']}, clock resets "
        f"{w['clock_resets']}, stalls {w['stream_stalls']}, non-OK reports {w['non_ok_reports']}",
        "",
        f"| node | RSS after first action (KiB) | warm, {summary['warmup_minutes']:g} min (KiB) | end (KiB) | "
        "growth warm -> end (target < 5 %) | growth from first action |",
        "|---|---|---|---|---|---|",
    ]
    for name in NODES:
        lines.append(f"| {name} | {summary['rss_kib_start'][name]} | {summary['rss_kib_warm'][name]} | "
                     f"{summary['rss_kib_end'][name]} | {summary['rss_growth_warm_to_end_pct'][name]} % | "
                     f"{summary['rss_growth_from_first_action_pct'][name]} % |")
    lines += ["", f"Accuracy per window of {summary['window']} actions:", "",
              "| actions | captioned | fully correct % |", "|---|---|---|"]
    lines += [f"| {w['actions']} | {w['captioned']} | {w['fully_correct_pct']} |" for w in summary["windows"]]
    if png_name:
        lines += ["", f"![memory and accuracy over the run]({png_name})"]
    return "\n".join(lines) + "\n"


def _print(summary: dict[str, Any]) -> None:
    print(f"actions performed {summary['actions_performed']}, captions {summary['captions']}, "
          f"lost {summary['lost']} (target 0), unmatched captions {summary['unmatched_captions']}")
    print(f"fully correct {summary['fully_correct_pct']} %; latency p50 {summary['latency_s']['p50']} s, "
          f"p95 {summary['latency_s']['p95']} s")
    print("window          captioned  fully correct %")
    for w in summary["windows"]:
        print(f"{w['actions']:<15} {w['captioned']:>9}  {w['fully_correct_pct']:>15}")
    print(f"node        first action KiB  warm ({summary['warmup_minutes']:g} min) KiB  end KiB  "
          "growth warm->end %  (target < 5 %)  growth from first action %")
    for name in NODES:
        print(f"{name:<11} {summary['rss_kib_start'][name]!s:>16}  {summary['rss_kib_warm'][name]!s:>18}  "
              f"{summary['rss_kib_end'][name]!s:>7}  {summary['rss_growth_warm_to_end_pct'][name]!s:>18}  "
              f"{summary['rss_growth_from_first_action_pct'][name]!s:>42}")
    print(f"warnings: {json.dumps(summary['warnings'], sort_keys=True)}")


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="soak", description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="how long to run (default 60)")
    try:
        soak = replace(SOAK, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "191")))
    except (ConfigError, ValueError) as exc:
        fail(f"ROS_DOMAIN_ID: {exc}")
    options = add_options(parser, GraphConfig, only=["seed", "model", "namespace"], defaults=soak,
                          aliases={"--speed": ["speed_factor"], "--domain": ["domain_id"]})
    parser.add_argument("--window", type=int, default=10, help="actions per accuracy window (default 10)")
    parser.add_argument("--out", type=Path, default=Path("soak.json"), help="JSON report (default soak.json)")
    parser.add_argument("--log-dir", type=Path, default=None, help="node logs go here")
    parser.add_argument("--warmup-minutes", type=float, default=None,
                        help="when the 'warm' RSS is taken (default: a quarter of --minutes, at most 10)")
    parser.add_argument("--plot", type=Path, default=None, help="PNG of memory and accuracy (default: next to --out)")
    args = parser.parse_args(argv)
    config = options.build(GraphConfig, args, replace(soak, log_dir=args.log_dir))
    if not args.minutes > 0:
        print("error: --minutes: must be > 0; e.g. --minutes 2", file=sys.stderr)
        return 2
    if args.warmup_minutes is not None and not 0 <= args.warmup_minutes < args.minutes:
        print("error: --warmup-minutes: must be in [0, --minutes); e.g. --warmup-minutes 10", file=sys.stderr)
        return 2
    if args.out.suffix != ".json":
        print(f"error: --out: must end in .json (the .md and .png go beside it), got {args.out}", file=sys.stderr)
        return 2
    if args.window < 1:
        print("error: --window: must be >= 1", file=sys.stderr)
        return 2
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    try:
        summary = run(args, config)
    except (RuntimeError, TimeoutError) as exc:
        print(f"error: the graph failed: {exc}", file=sys.stderr)
        return 1
    summary["speed"] = config.speed_factor
    summary["window"] = args.window
    atomic_write_json(args.out, summary)
    png = args.plot or args.out.with_suffix(".png")
    if summary["series"]:
        plot(summary, png)
    report = args.out.with_suffix(".md")
    atomic_write_text(report, markdown(summary, os.path.relpath(png, report.parent) if summary["series"] else None))
    _print(summary)
    print(f"wrote {args.out}, {report}" + (f" and {png}" if summary["series"] else ""))
    return 1 if summary["node_died"] else 130 if summary["interrupted"] else 0


if __name__ == "__main__":
    sys.exit(main())
