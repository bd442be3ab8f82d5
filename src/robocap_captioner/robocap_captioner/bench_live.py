"""`make bench`: latency and cost of the live graph (a benchmark, not a test). Prints a table, writes JSON.

Measures, with three real processes on loopback: caption latency after the closing frame (executive boundary
hints) and after the actual end of the robot's motion (stillness only, no hints); segmenter CPU time per frame;
captioner time per caption; CPU % and RSS of each node at real time; and the largest simulator speed factor at
which no frame is lost and the captions stay those of the real-time run.
"""

import os
import statistics
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import psutil

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_captioner.percentiles import fmt, percentiles
from robocap_msgs_py.cli import OneLineParser, fail, int_option
from robocap_msgs_py.config import ConfigError, add_options
from robocap_msgs_py.files import atomic_write_json

BENCH = GraphConfig(actions=5, seed=5, record_frames=True)
"""The benchmark's real-time runs unless options change them (the speed sweep runs --sweep-actions actions)."""


def _run(config: GraphConfig) -> tuple[GraphRecord, dict[str, dict[str, float]]]:
    """One run; returns the record and per-node CPU % / RSS sampled while the simulator ran."""
    graph = LiveGraph(config)
    usage: dict[str, dict[str, list[float]]] = {}
    try:
        graph.start_nodes()
        graph.start_sim()
        procs = {name: psutil.Process(p.process.pid) for name, p in graph.processes.items()}
        for proc in procs.values():
            proc.cpu_percent(None)
        while graph.processes["sim"].poll() is None:
            graph.spin_for(1.0)
            for name, proc in procs.items():
                try:
                    if proc.status() == psutil.STATUS_ZOMBIE:  # exited, not yet reaped: it reads as 0 MB
                        continue
                    cpu, rss = proc.cpu_percent(None), proc.memory_info().rss / 2**20
                except psutil.NoSuchProcess:
                    continue
                entry = usage.setdefault(name, {"cpu": [], "rss": []})
                entry["cpu"].append(cpu)
                entry["rss"].append(rss)
        record = graph.wait()
    finally:
        codes = graph.stop()
    if any(codes.values()):
        raise RuntimeError(f"a node exited with an error: {codes}")
    summary = {
        name: {"cpu_percent_mean": statistics.fmean(v["cpu"][1:] or v["cpu"]), "rss_mb_start": v["rss"][0],
               "rss_mb_end": v["rss"][-1]}
        for name, v in usage.items() if v["cpu"]
    }
    return record, summary


def _captions(record: GraphRecord) -> list[str | None]:
    return [None if o.caption is None else str(o.caption.caption) for o in record.outcomes]


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="bench_live", description=__doc__)
    parser.add_argument("--sweep-actions", type=int_option(1), default=3,
                        help="actions per speed-sweep run (default 3)")
    parser.add_argument("--speeds", default="2,5,10,20", help="speed factors to sweep (default 2,5,10,20)")
    parser.add_argument("--json", default="out/bench/live.json", help="where to write the figures")
    options = add_options(parser, GraphConfig, only=["actions", "seed", "model", "namespace"], defaults=BENCH,
                          title="the real-time runs (--actions) and every run (--seed, --model)")
    args = parser.parse_args(argv)
    try:
        speeds = [float(s) for s in args.speeds.split(",")]
    except ValueError:
        fail(f"--speeds: expected comma-separated numbers, got {args.speeds!r}")
    if not speeds or not all(0 < s <= 1000 for s in speeds):
        fail(f"--speeds: each speed factor must be in (0, 1000], got {args.speeds!r}")
    try:
        base = replace(BENCH, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "21")))
    except (ConfigError, ValueError) as exc:
        fail(f"ROS_DOMAIN_ID: {exc}")
    realtime_config = options.build(GraphConfig, args, base)
    log_dir = Path(tempfile.mkdtemp(prefix="robocap-bench-"))

    def config(**kw: Any) -> GraphConfig:
        return replace(realtime_config, log_dir=log_dir, **kw)

    actions = realtime_config.actions
    print(f"real-time run: {actions} actions with executive boundary hints ...", flush=True)
    realtime, usage = _run(config(speed_factor=1.0))
    print(f"real-time run: {actions} actions, stillness only (no hints) ...", flush=True)
    no_hints, _ = _run(config(speed_factor=1.0, use_boundary_topic=False))
    baseline = _captions(realtime)
    sweep = []
    for speed in speeds:
        print(f"speed x{speed}: {args.sweep_actions} actions ...", flush=True)
        record, _ = _run(config(actions=args.sweep_actions, speed_factor=speed))
        seg = record.diagnostics.get("robocap_segmenter", {})
        lost = len(record.frames) - int(seg.get("frames", "0"))
        same = _captions(record) == baseline[: args.sweep_actions]
        sweep.append({"speed": speed, "frames_published": len(record.frames), "frames_lost": lost,
                      "captions_unchanged": same})
    ok = [s["speed"] for s in sweep if s["frames_lost"] == 0 and s["captions_unchanged"]]
    seg_diag = realtime.diagnostics.get("robocap_segmenter", {})
    figures = {
        "latency_after_closing_frame_ms": percentiles(
            [1000 * o.latency_s for o in realtime.outcomes if o.latency_s is not None]),
        "latency_after_motion_end_no_hints_ms": percentiles(
            [1000 * o.latency_s for o in no_hints.outcomes if o.latency_s is not None]),
        "segmenter_cpu_ms_per_frame": float(seg_diag.get("mean_cpu_ms_per_frame", "nan")),
        "captioner_ms_per_caption": percentiles(
            [float(o.caption.caption_ms) for o in realtime.outcomes if o.caption]),  # type: ignore[arg-type]
        "nodes_at_real_time": usage,
        "speed_sweep": sweep,
        "max_speed_without_loss": max(ok) if ok else None,
        "captions_right_realtime": sum(o.correct for o in realtime.outcomes),
        "actions_realtime": len(realtime.outcomes),
        "targets": {"latency_p95_ms": 50, "segmenter_ms_per_frame": 2, "captioner_ms_per_caption": 20},
    }
    lat: dict[str, float | None] = figures["latency_after_closing_frame_ms"]  # type: ignore[assignment]
    cap: dict[str, float | None] = figures["captioner_ms_per_caption"]  # type: ignore[assignment]
    hold: dict[str, float | None] = figures["latency_after_motion_end_no_hints_ms"]  # type: ignore[assignment]
    rows = [
        ("caption latency after closing frame p50/p95/max (ms)",
         f"{fmt(lat['p50'])} / {fmt(lat['p95'])} / {fmt(lat['max'])}", "p95 <= 50"),
        ("caption latency after motion end, no hints p50/p95 (ms)",
         f"{fmt(hold['p50'], '.0f')} / {fmt(hold['p95'], '.0f')}", "hold time + processing"),
        ("segmenter CPU per frame (ms)", f"{figures['segmenter_cpu_ms_per_frame']:.2f}", "<= 2"),
        ("captioner per caption p50/p95 (ms)", f"{fmt(cap['p50'])} / {fmt(cap['p95'])}", "<= 20"),
    ]
    rows += [(f"{name} CPU % / RSS start->end (MB)",
              f"{u['cpu_percent_mean']:.0f} % / {u['rss_mb_start']:.0f} -> {u['rss_mb_end']:.0f}", "")
             for name, u in usage.items()]
    rows += [(f"speed x{s['speed']}: frames lost / captions unchanged",
              f"{s['frames_lost']} / {s['captions_unchanged']}", "") for s in sweep]
    rows.append(("largest speed without loss", str(figures["max_speed_without_loss"]), ""))
    width = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<24} {target}")
    out = Path(args.json)
    atomic_write_json(out, figures)
    print(f"written {out} (node logs in {log_dir})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
