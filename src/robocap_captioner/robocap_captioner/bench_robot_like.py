"""`make bench-robot-like`: live accuracy and caption latency on a robot's own streams vs the simulator's lockstep
topics (a benchmark, not a test).

    python -m robocap_captioner.bench_robot_like [--seeds 7101,7102] [--actions 40] [--out PATH.json]

For each simulator seed (none used in training or model choice), the three-node graph runs twice on the same
actions: the simulator in lockstep mode (JointState, Twist and Image with one stamp every 0.3 s) and in robot-like
mode (robocap_sim.robot_like: JointState at 50 Hz with extra joints, Odometry at 50 Hz, a 15 Hz 640x480 bgr8
camera on its own clock; the segmenter resamples them, `twist_source:=odometry`). Executive hints on in both.
Reports per mode: actions, captions, fully right (action, object and place against the simulator's ground truth;
a missing caption counts wrong), and the caption's wall latency after the simulator published the action's ground
truth (right after its last observation), p50/p95. Robot-like runs at a lower speed factor than lockstep (its
camera is 14 MB/s per simulated second through Python): latencies are wall seconds at each mode's own speed.
Writes JSON and a markdown table (beside --out).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robocap_captioner.live_graph import GraphConfig, LiveGraph
from robocap_captioner.percentiles import percentiles
from robocap_msgs_py.files import atomic_write_json, atomic_write_text

MODES: dict[str, dict[str, Any]] = {
    "lockstep": {"speed_factor": 5.0, "parameters": {}},
    "robot_like": {"speed_factor": 2.0, "parameters": {"sim": {"publish_mode": "robot_like", "robot_like.seed": 5},
                                                       "segmenter": {"twist_source": "odometry"}}},
    # the same streams, the segmenter taking joint states and odometry in batches (docs/OWN_ROBOT.md's setting)
    "robot_like_batched": {"speed_factor": 2.0,
                           "parameters": {"sim": {"publish_mode": "robot_like", "robot_like.seed": 5},
                                          "segmenter": {"twist_source": "odometry", "intake_poll_period_s": 0.1}}},
}
SEEDS = (7101, 7102)


def run_graph(config: GraphConfig) -> dict[str, Any]:
    """One run of the three-node graph; its outcomes against the simulator's ground truth, as plain data."""
    graph = LiveGraph(config)
    started = time.monotonic()
    try:
        graph.start_nodes()
        graph.start_sim()
        record = graph.wait()
    finally:
        codes = graph.stop()
    latencies = [o.caption_received_s - o.truth_received_s for o in record.outcomes
                 if o.caption_received_s is not None]
    after_closing = [v for v in (o.latency_after_closing_frame_s for o in record.outcomes) if v is not None]
    segmenter = record.diagnostics.get("robocap_segmenter", {})
    return {
        "seed": config.seed, "speed_factor": config.speed_factor, "exit_codes": codes,
        "wall_s": time.monotonic() - started,
        "actions": len(record.outcomes),
        "captioned": sum(o.caption is not None for o in record.outcomes),
        "fully_right": sum(o.correct for o in record.outcomes),
        "latency_wall_s": latencies,
        "latency_after_closing_frame_s": after_closing,
        "segmenter_process_cpu_ms_per_frame": _float(segmenter.get("process_cpu_ms_per_frame")),
        "segmenter_frame_cpu_ms_per_frame": _float(segmenter.get("mean_cpu_ms_per_frame")),
        "segmenter_frames": int(segmenter.get("frames", 0) or 0),
        "segmenter_dropped_frames": {k.split("/", 1)[1]: int(v) for k, v in segmenter.items()
                                     if k.startswith("dropped_frames/")},
        "outcomes": [{"truth": list(o.truth.slots), "caption": o.caption.caption if o.caption else None,
                      "correct": o.correct} for o in record.outcomes],
    }


def _float(text: str | None) -> float | None:
    return float(text) if text else None


def run_mode(mode: str, seed: int, actions: int, domain_id: int, log_dir: Path) -> dict[str, Any]:
    """One graph run in `mode` (MODES)."""
    spec = MODES[mode]
    return {"mode": mode, **run_graph(GraphConfig(actions=actions, speed_factor=spec["speed_factor"], seed=seed,
                                                  domain_id=domain_id, log_dir=log_dir,
                                                  parameters=spec["parameters"]))}


def summarize(runs: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per mode: totals over seeds, accuracy and latency percentiles."""
    out: dict[str, dict[str, Any]] = {}
    for mode in dict.fromkeys(r["mode"] for r in runs):
        mine = [r for r in runs if r["mode"] == mode]
        actions = sum(r["actions"] for r in mine)
        latency = percentiles([v for r in mine for v in r["latency_wall_s"]], digits=4)
        closing = percentiles([v for r in mine for v in r.get("latency_after_closing_frame_s", [])], digits=4)
        cpu = [r["segmenter_process_cpu_ms_per_frame"] for r in mine
               if r.get("segmenter_process_cpu_ms_per_frame") is not None]
        out[mode] = {"actions": actions, "captioned": sum(r["captioned"] for r in mine),
                     "fully_right": sum(r["fully_right"] for r in mine),
                     "accuracy_pct": 100.0 * sum(r["fully_right"] for r in mine) / actions if actions else None,
                     "latency_p50_s": latency["p50"], "latency_p95_s": latency["p95"],
                     "latency_after_closing_frame_p50_s": closing["p50"],
                     "latency_after_closing_frame_p95_s": closing["p95"],
                     "segmenter_process_cpu_ms_per_frame_max": max(cpu) if cpu else None,
                     "speed_factor": MODES[mode]["speed_factor"]}
    return out


def markdown(summary: dict[str, dict[str, Any]], seeds: Sequence[int], runs: Sequence[dict[str, Any]]) -> str:
    lines = [f"# Robot-like streams vs lockstep topics (seeds {', '.join(map(str, seeds))})", "",
             "| mode | speed | actions | captioned | fully right | accuracy | latency p50 / p95 | after closing "
             "frame p50 / p95 | segmenter CPU ms/frame (max over seeds) |",
             "|---|---|---|---|---|---|---|---|---|"]

    def ms(value: float | None) -> str:
        return "-" if value is None else f"{1000 * value:.0f}"

    for mode, s in summary.items():
        acc = "-" if s["accuracy_pct"] is None else f"{s['accuracy_pct']:.1f} %"
        cpu = s.get("segmenter_process_cpu_ms_per_frame_max")
        lines.append(f"| {mode} | x{s['speed_factor']:g} | {s['actions']} | {s['captioned']} | {s['fully_right']} "
                     f"| {acc} | {ms(s['latency_p50_s'])} / {ms(s['latency_p95_s'])} ms "
                     f"| {ms(s.get('latency_after_closing_frame_p50_s'))} / "
                     f"{ms(s.get('latency_after_closing_frame_p95_s'))} ms | {'-' if cpu is None else f'{cpu:.1f}'} |")
    lines += ["", "Latency: wall time from the simulator publishing an action's ground truth (right after its last "
              "observation) to its caption, at the mode's own speed factor. After the closing frame: from the "
              "segmenter's tokens of the action's last frame (with hints, the frame that closed it) to the caption. "
              "A resampled stream forms a tick's frame only once every source has a later sample (the camera's "
              "next image), which is the difference. Segmenter CPU: the whole node process (rclpy executor, message "
              "conversion, intake, encoder, publishing) per frame formed, from its /diagnostics.", ""]
    if "lockstep" not in summary or len(summary) < 2:
        return "\n".join(lines) + "\n"
    lines += ["Actions where the two modes' captions differ:", ""]
    lockstep = {(r["seed"], i): o for r in runs if r["mode"] == "lockstep" for i, o in enumerate(r["outcomes"])}
    differ = 0
    for r in runs:
        if r["mode"] == "lockstep":
            continue
        for i, o in enumerate(r["outcomes"]):
            other = lockstep.get((r["seed"], i))
            if other is not None and other["caption"] != o["caption"]:
                differ += 1
                lines.append(f"- seed {r['seed']} action {i} {tuple(o['truth'])}: lockstep {other['caption']!r} "
                             f"({'right' if other['correct'] else 'wrong'}), {r['mode']} {o['caption']!r} "
                             f"({'right' if o['correct'] else 'wrong'})")
    if not differ:
        lines.append("- none")
    return "\n".join(lines) + "\n"


def lockstep_runs(accuracy_json: Path, seeds: Sequence[int]) -> list[dict[str, Any]]:
    """bench_accuracy's hints pass (lockstep topics, hints on, x5) on `seeds`, as this benchmark's lockstep runs."""
    data = json.loads(accuracy_json.read_text())
    speed = float(data.get("config", {}).get("speed_factor", MODES["lockstep"]["speed_factor"]))
    runs = []
    for seed in seeds:
        rows = sorted((r for r in data["rows"] if r["pass"] == "hints" and r["seed"] == seed),
                      key=lambda r: r["index"])
        if not rows:
            continue
        latency = [r["latency_wall_ms"] / 1000 for r in rows if r.get("latency_wall_ms") is not None]
        runs.append({
            "mode": "lockstep", "seed": seed, "speed_factor": speed, "from": str(accuracy_json),
            "actions": len(rows), "captioned": sum(r["live"] is not None for r in rows),
            "fully_right": sum(r["live_grade"] == "a" for r in rows),
            # lockstep with hints: the ground truth goes out with the action's last frame, the closing frame
            "latency_wall_s": latency, "latency_after_closing_frame_s": latency,
            "outcomes": [{"truth": r["truth"], "caption": r["live"], "correct": r["live_grade"] == "a"}
                         for r in rows]})
    return runs


def merged_runs(files: Sequence[Path], accuracy_json: Path | None) -> tuple[list[int], list[dict[str, Any]]]:
    """The runs of earlier outputs of this benchmark (e.g. one per seed), plus lockstep runs from bench_accuracy
    on the same seeds; every run is kept, also a seed run twice."""
    runs: list[dict[str, Any]] = []
    for path in files:
        runs += [{**r, "from": str(path)} for r in json.loads(path.read_text())["runs"]]
    seeds = sorted({int(r["seed"]) for r in runs})
    if accuracy_json is not None:
        runs = lockstep_runs(accuracy_json, seeds) + [r for r in runs if r["mode"] != "lockstep"]
    return seeds, runs


def per_seed_lines(runs: Sequence[dict[str, Any]]) -> list[str]:
    """One line per run: what it captioned, its latencies and the segmenter's CPU."""
    lines = ["Per run:", ""]
    for r in runs:
        lat = percentiles(r["latency_wall_s"], digits=4)
        closing = percentiles(r.get("latency_after_closing_frame_s", []), digits=4)
        cpu = r.get("segmenter_process_cpu_ms_per_frame")
        extra = "" if closing["p95"] is None else f", after closing frame p95 {1000 * closing['p95']:.0f} ms"
        extra += "" if cpu is None else f", segmenter {cpu:.1f} ms CPU/frame"
        dropped = r.get("segmenter_dropped_frames")
        extra += f", dropped frames {dropped}" if dropped else ""
        p95 = "-" if lat["p95"] is None else f"{1000 * lat['p95']:.0f} ms"
        lines.append(f"- {r['mode']} seed {r['seed']}: {r['fully_right']}/{r['actions']} fully right, "
                     f"{r['captioned']} captioned; latency p95 {p95}{extra}")
    return [*lines, ""]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_robot_like", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default=",".join(map(str, SEEDS)), help="simulator seeds, comma-separated")
    parser.add_argument("--actions", type=int, default=40, help="actions per seed and mode (default 40)")
    parser.add_argument("--modes", default=",".join(MODES),
                        help="modes to run, comma-separated (default both; lockstep alone is bench_accuracy's hints "
                             "pass at the same speed)")
    parser.add_argument("--out", type=Path, default=Path("docs/results/bench/robot_like.json"))
    parser.add_argument("--merge", type=Path, nargs="+", metavar="JSON",
                        help="run nothing: pool earlier outputs of this benchmark (e.g. one per seed) into --out")
    parser.add_argument("--lockstep-from", type=Path, metavar="ACCURACY_JSON",
                        help="with --merge: lockstep rows from bench_accuracy's JSON (its hints pass) on the seeds")
    args = parser.parse_args(argv)
    if args.merge:
        missing = [str(p) for p in [*args.merge, *([args.lockstep_from] if args.lockstep_from else [])]
                   if not p.is_file()]
        if missing:
            parser.error(f"--merge/--lockstep-from: no such file {', '.join(missing)}")
        seeds, runs = merged_runs(args.merge, args.lockstep_from)
        return _write(args.out, seeds, runs, sorted(dict.fromkeys(r["mode"] for r in runs)), 0,
                      "bench_robot_like " + " ".join(sys.argv[1:] if argv is None else argv))
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes or any(m not in MODES for m in modes):
        parser.error(f"--modes: some of {','.join(MODES)}, got {args.modes!r}")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        parser.error(f"--seeds: comma-separated integers, got {args.seeds!r}")
    if not seeds or args.actions < 1:
        parser.error("--seeds and --actions: at least one seed and one action")
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    runs = []
    with tempfile.TemporaryDirectory() as logs:
        for seed in seeds:
            for mode in modes:
                log_dir = Path(logs) / f"{mode}_{seed}"
                log_dir.mkdir()
                run = run_mode(mode, seed, args.actions, domain, log_dir)
                print(f"{mode} seed {seed}: {run['fully_right']}/{run['actions']} fully right, "
                      f"{run['captioned']} captioned, {run['wall_s']:.0f} s", flush=True)
                runs.append(run)
    return _write(args.out, seeds, runs, modes, args.actions,
                  "bench_robot_like " + " ".join(sys.argv[1:] if argv is None else argv))


def _write(out: Path, seeds: Sequence[int], runs: Sequence[dict[str, Any]], modes: Sequence[str], actions: int,
           command: str) -> int:
    summary = summarize(runs)
    text = markdown(summary, seeds, runs) + "\n" + "\n".join(per_seed_lines(runs))
    print(text)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out, {"benchmark": "bench_robot_like", "seeds": list(seeds), "actions_per_seed": actions,
                            "modes": list(modes), "summary": summary, "runs": list(runs), "command": command})
    atomic_write_text(out.with_suffix(".md"), text)
    print(f"wrote {out} and {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
