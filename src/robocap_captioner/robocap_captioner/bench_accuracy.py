"""`make bench-accuracy`: are live captions as right as offline ones? (a benchmark, not a test)

Runs the three-node graph (robocap_captioner.live_graph) on seeds no training used, with the executive's boundary
hints and without them (stillness only), and keeps every action the segmenter closed (JSON lines). Then, offline
with the same bundle, it captions each of those closed actions again (read back from the JSON lines), the frames
the observer recorded between each closed action's stamps (re-encoded offline), and the frames between each
action's ground-truth stamps (cut where the simulator says the action begins and ends). It reports:

- live accuracy: share of the actions performed whose live caption is fully right (action, object and place, graded
  by robocap_data.language.grading against the simulator's ground truth; an action without a caption counts wrong);
- offline accuracy on the same closed actions, and the actions where the live and offline captions differ;
- accuracy on ground-truth cuts (what segmentation costs);
- split actions (one action closed as several), merged ones (several actions closed as one), lost actions (no
  closed action, or no caption) and spurious closed actions (no action under them);
- latency of the caption after the action's last frame: wall time at the run's speed, and its real-time equivalent
  (stamp time from the action's last frame to the newest frame the observer had when the caption came, plus the wall
  time since that frame arrived; exact when the graph handles a frame within one tick).

Writes JSON, a markdown table and a PNG (--out; .md and .png beside it).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from bisect import bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from std_msgs.msg import String

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_captioner.model_bundle import ModelBundle, load_bundle
from robocap_captioner.percentiles import percentiles
from robocap_captioner.seq2seq import DecodeConfig
from robocap_data.bundle import default_bundle_path
from robocap_data.language.grading import grade_caption
from robocap_data.stream.frames import Frame
from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.config import ConfigError, add_options
from robocap_msgs_py.files import atomic_save_figure, atomic_write_json, atomic_write_text
from robocap_msgs_py.wire import ActionRecord, ClosedAction

SEEDS = (7001, 7002, 7003, 7004, 7005)
"""Simulator seeds of the benchmark: the shipped bundle was trained on generator seed 2000 and checked on 1000."""
ACCURACY = GraphConfig(actions=40, speed_factor=5.0, seed=SEEDS[0], record_frames=True, drain_timeout_s=30.0)
"""One run of the graph per seed and pass, unless options change it (5 seeds x 40 actions = 200 actions)."""
PASSES = ("hints", "no_hints")


# ----------------------------------------------------------------------------------------------- segmentation

@dataclass(frozen=True)
class Segmentation:
    """Closed actions against ground truth: which closed actions share at least one frame with which action."""

    closed_of_truth: dict[int, list[int]]
    """Per action index, the ids of the closed actions overlapping it (in stamp order)."""
    truths_of_closed: dict[int, list[int]]
    """Per closed action id, the indices of the actions it overlaps."""

    @property
    def split(self) -> list[int]:
        """Actions closed as two or more pieces."""
        return [i for i, ids in self.closed_of_truth.items() if len(ids) > 1]

    @property
    def merged(self) -> list[int]:
        """Closed actions holding (parts of) two or more actions."""
        return [a for a, ids in self.truths_of_closed.items() if len(ids) > 1]

    @property
    def not_closed(self) -> list[int]:
        """Actions no closed action overlaps (lost by the segmenter)."""
        return [i for i, ids in self.closed_of_truth.items() if not ids]

    @property
    def spurious(self) -> list[int]:
        """Closed actions overlapping no action."""
        return [a for a, ids in self.truths_of_closed.items() if not ids]


def segmentation(truths: Sequence[ActionRecord], closed: Sequence[ClosedAction]) -> Segmentation:
    """Match closed actions to ground-truth actions by stamps (sharing a frame stamp counts as overlapping)."""
    closed = sorted(closed, key=lambda c: c.start_stamp_ns)
    closed_of_truth: dict[int, list[int]] = {t.index: [] for t in truths}
    truths_of_closed: dict[int, list[int]] = {c.action_id: [] for c in closed}
    for t in truths:
        for c in closed:
            if t.overlap_ns(c.start_stamp_ns, c.end_stamp_ns) >= 0:
                closed_of_truth[t.index].append(c.action_id)
                truths_of_closed[c.action_id].append(t.index)
    return Segmentation(closed_of_truth, truths_of_closed)


def best_closed(truth: ActionRecord, closed: Mapping[int, ClosedAction], ids: Sequence[int]) -> int | None:
    """Of the closed actions `ids`, the one overlapping `truth` most."""
    if not ids:
        return None
    return max(ids, key=lambda a: truth.overlap_ns(closed[a].start_stamp_ns, closed[a].end_stamp_ns))


def realtime_latency_s(caption_wall: float, truth_end_ns: int, arrivals: Sequence[tuple[int, float]]) -> float | None:
    """Real-time equivalent of a caption's latency after the action's last frame: stamp time from that frame to the
    newest frame received before the caption, plus the wall time since that frame arrived. `arrivals`: (stamp_ns,
    wall) sorted by wall time."""
    walls = [w for _, w in arrivals]
    i = bisect_right(walls, caption_wall) - 1
    if i < 0:
        return None
    stamp, wall = arrivals[i]
    if stamp < truth_end_ns:  # the caption came before the last frame had arrived here (observer lagging)
        return caption_wall - next((w for s, w in arrivals if s >= truth_end_ns), caption_wall)
    return (stamp - truth_end_ns) / 1e9 + (caption_wall - wall)


# ----------------------------------------------------------------------------------------------- offline

class OfflineCaptioner:
    """The bundle the nodes use, captioning offline exactly as the captioner node does (same decoding)."""

    def __init__(self, bundle: ModelBundle, decode: DecodeConfig) -> None:
        self.bundle = bundle
        self.decode = decode

    def caption_action(self, action: ClosedAction) -> str:
        inputs: npt.NDArray[np.generic] = (np.asarray(action.tokens, dtype=np.int64) if self.bundle.uses_tokens
                                           else action.features)
        return self._caption(inputs)

    def caption_frames(self, frames: Sequence[Frame]) -> tuple[str, npt.NDArray[np.float32]]:
        """Encode frames offline (the segmenter's frame encoder) and caption them; also returns the features."""
        encoder = self.bundle.frame_encoder
        features = encoder.features(np.stack([f.joints for f in frames]), np.stack([f.twist for f in frames]),
                                    np.stack([f.image for f in frames]))
        if self.bundle.uses_tokens:
            return self._caption(np.asarray(encoder.tokens(encoder.cluster_ids(features)), dtype=np.int64)), features
        return self._caption(features), features

    def _caption(self, inputs: npt.NDArray[np.generic]) -> str:
        return self.bundle.caption(inputs, beam_size=self.decode.beam_size,
                                   length_penalty=self.decode.length_penalty).text


def save_closed_actions(path: Path, seed: int, pass_name: str, record: GraphRecord) -> None:
    """Append the run's closed actions to a JSON-lines file: {"seed", "pass", "closed_action": the wire record}."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", encoding="utf-8") as f:
        for action_id in sorted(record.closed_actions):
            wire = json.loads(record.closed_actions[action_id].to_msg().data)
            f.write(json.dumps({"seed": seed, "pass": pass_name, "closed_action": wire}, sort_keys=True) + "\n")


def load_closed_actions(path: Path, seed: int, pass_name: str) -> dict[int, ClosedAction]:
    """The closed actions of one run, read back from the JSON lines (as a captioner would receive them)."""
    out: dict[int, ClosedAction] = {}
    with path.open(encoding="utf-8") as f:
        for line in f:
            row = json.loads(line)
            if row["seed"] == seed and row["pass"] == pass_name:
                action = ClosedAction.from_msg(String(data=json.dumps(row["closed_action"])))
                out[action.action_id] = action
    return out


def analyse_run(seed: int, pass_name: str, record: GraphRecord, closed: Mapping[int, ClosedAction],
                offline: OfflineCaptioner) -> dict[str, Any]:
    """Every per-action row and the run's counts."""
    truths = [o.truth for o in record.outcomes]
    seg = segmentation(truths, list(closed.values()))
    offline_caption = {a: offline.caption_action(c) for a, c in sorted(closed.items())}
    arrivals = sorted(record.frame_arrivals.items(), key=lambda kv: kv[1])
    stamps = sorted(record.frame_arrivals)
    by_stamp = {f.stamp_ns: f for f in record.frames}
    live_caption = {o.caption.action_id: o.caption.caption for o in record.outcomes if o.caption is not None}
    live_caption.update({d.action_id: d.caption for d in record.unmatched_captions})
    rows: list[dict[str, Any]] = []
    for outcome in record.outcomes:
        truth = outcome.truth
        ids = seg.closed_of_truth[truth.index]
        action_id = outcome.caption.action_id if outcome.caption is not None else best_closed(truth, closed, ids)
        row: dict[str, Any] = {
            "seed": seed, "pass": pass_name, "index": truth.index, "truth": list(truth.slots), "closed_ids": ids,
            "action_id": action_id, "live": outcome.caption.caption if outcome.caption else None,
            "live_grade": outcome.grade, "closed_by": outcome.caption.closed_by if outcome.caption else None,
        }
        if action_id is not None and action_id in closed:
            action = closed[action_id]
            text = offline_caption[action_id]
            frames = [by_stamp[s] for s in stamps if action.start_stamp_ns <= s <= action.end_stamp_ns
                      and s in by_stamp]
            row["offline"], row["offline_grade"] = text, grade_caption(text, truth.slots)
            if len(frames) == action.num_frames:
                recoded, features = offline.caption_frames(frames)
                row["reencoded"], row["reencoded_grade"] = recoded, grade_caption(recoded, truth.slots)
                row["features_max_abs_diff"] = float(np.max(np.abs(features - action.features)))
            else:
                row["reencoded"] = row["reencoded_grade"] = row["features_max_abs_diff"] = None
        else:
            row["offline"] = row["offline_grade"] = row["reencoded"] = row["reencoded_grade"] = None
            row["features_max_abs_diff"] = None
        cut = [by_stamp[s] for s in stamps if truth.start_stamp_ns <= s <= truth.end_stamp_ns and s in by_stamp]
        if cut:
            text, _ = offline.caption_frames(cut)
            row["truth_cut"], row["truth_cut_grade"] = text, grade_caption(text, truth.slots)
        else:
            row["truth_cut"] = row["truth_cut_grade"] = None
        row["latency_wall_ms"] = None if outcome.latency_s is None else round(1000 * outcome.latency_s, 2)
        rt = (None if outcome.caption_received_s is None
              else realtime_latency_s(outcome.caption_received_s, truth.end_stamp_ns, arrivals))
        row["latency_realtime_ms"] = None if rt is None else round(1000 * rt, 2)
        rows.append(row)
    seg_diag = record.diagnostics.get("robocap_segmenter", {})
    differ = [a for a in sorted(closed) if a in live_caption and live_caption[a] != offline_caption[a]]
    return {
        "seed": seed, "pass": pass_name, "rows": rows,
        "closed_actions": len(closed), "split": seg.split, "merged": seg.merged, "not_closed": seg.not_closed,
        "spurious": seg.spurious, "uncaptioned": [o.truth.index for o in record.outcomes if o.caption is None],
        "live_offline_differ": [{"action_id": a, "live": live_caption[a], "offline": offline_caption[a]}
                                for a in differ],
        "frames_published": len(record.frames),
        "frames_segmenter": int(seg_diag.get("frames", "0")),
        "segmenter_lost": {k: int(v) for k, v in seg_diag.items() if k.startswith("lost_actions/")},
        "unmatched_captions": len(record.unmatched_captions),
    }


# ----------------------------------------------------------------------------------------------- summary

def _pct(n: int, d: int) -> float | None:
    return round(100.0 * n / d, 2) if d else None


def summarise_pass(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The figures of one pass (hints or no_hints) over all its seeds."""
    rows = [r for run in runs for r in run["rows"]]
    n = len(rows)

    def right(key: str) -> int:
        return sum(r[key] == "a" for r in rows)

    differ = [{"seed": run["seed"], **d} for run in runs for d in run["live_offline_differ"]]
    return {
        "actions": n,
        "seeds": [run["seed"] for run in runs],
        "live_fully_right_pct": _pct(right("live_grade"), n),
        "offline_same_closed_fully_right_pct": _pct(right("offline_grade"), n),
        "reencoded_fully_right_pct": _pct(right("reencoded_grade"), n),
        "truth_cut_fully_right_pct": _pct(right("truth_cut_grade"), n),
        "live_fully_right": right("live_grade"),
        "offline_fully_right": right("offline_grade"),
        "truth_cut_fully_right": right("truth_cut_grade"),
        "live_offline_differ": differ,
        "features_differ": [{"seed": r["seed"], "index": r["index"], "max_abs_diff": r["features_max_abs_diff"]}
                            for r in rows if r["features_max_abs_diff"]],
        "features_max_abs_diff": max((r["features_max_abs_diff"] or 0.0 for r in rows), default=None),
        "split": [{"seed": run["seed"], "index": i} for run in runs for i in run["split"]],
        "merged": [{"seed": run["seed"], "action_id": a} for run in runs for a in run["merged"]],
        "not_closed": [{"seed": run["seed"], "index": i} for run in runs for i in run["not_closed"]],
        "uncaptioned": [{"seed": run["seed"], "index": i} for run in runs for i in run["uncaptioned"]],
        "spurious": [{"seed": run["seed"], "action_id": a} for run in runs for a in run["spurious"]],
        "split_or_merged_pct": _pct(sum(len(run["split"]) + len(run["merged"]) for run in runs), n),
        "frames_lost": sum(run["frames_published"] - run["frames_segmenter"] for run in runs),
        "segmenter_lost": [{"seed": run["seed"], **run["segmenter_lost"]} for run in runs if run["segmenter_lost"]],
        "latency_wall_ms": percentiles([r["latency_wall_ms"] for r in rows if r["latency_wall_ms"] is not None], 2),
        "latency_realtime_ms": percentiles([r["latency_realtime_ms"] for r in rows
                                            if r["latency_realtime_ms"] is not None], 2),
        "wrong_live": [{k: r[k] for k in ("seed", "index", "truth", "live", "live_grade", "offline", "truth_cut")}
                       for r in rows if r["live_grade"] != "a"],
    }


def _fmt(value: object, unit: str = "") -> str:
    return "-" if value is None else f"{value}{unit}"


def markdown(summary: dict[str, Any], png_name: str | None) -> str:
    """The report people read: the figures per pass, then the actions behind the misses."""
    cfg = summary["config"]
    lines = [f"# Live vs offline accuracy: {cfg['actions_per_seed']} actions x seeds {cfg['seeds']} at "
             f"x{cfg['speed_factor']}", "",
             f"Bundle `{cfg['bundle']}` (trained on {cfg['bundle_trained_on']}); beam {cfg['beam_size']}. "
             f"Command: `{cfg['command']}`", "",
             "| figure | " + " | ".join(summary["passes"]) + " |",
             "|---|" + "---|" * len(summary["passes"])]
    p = [summary["passes"][k] for k in summary["passes"]]
    table = [
        ("actions performed", "actions", ""),
        ("live fully right", "live_fully_right_pct", " %"),
        ("offline, same closed actions, fully right", "offline_same_closed_fully_right_pct", " %"),
        ("offline, re-encoded recorded frames, fully right", "reencoded_fully_right_pct", " %"),
        ("offline, ground-truth cuts, fully right", "truth_cut_fully_right_pct", " %"),
        ("split or merged (% of actions)", "split_or_merged_pct", " %"),
    ]
    for name, key, unit in table:
        lines.append(f"| {name} | " + " | ".join(_fmt(x[key], unit) for x in p) + " |")
    counts = [("live and offline captions differ", "live_offline_differ"), ("split", "split"), ("merged", "merged"),
              ("lost: not closed", "not_closed"), ("lost: closed, not captioned", "uncaptioned"),
              ("spurious closed actions", "spurious"), ("closed actions whose features differ offline",
                                                        "features_differ")]
    for name, key in counts:
        lines.append(f"| {name} | " + " | ".join(str(len(x[key])) for x in p) + " |")
    lines.append("| largest feature difference, live vs re-encoded offline | "
                 + " | ".join(f"{x['features_max_abs_diff']:.2g}" for x in p) + " |")
    lines.append("| frames the segmenter did not get | " + " | ".join(str(x["frames_lost"]) for x in p) + " |")
    for name, key in (("latency after last frame, wall at this speed", "latency_wall_ms"),
                      ("latency after last frame, real-time equivalent", "latency_realtime_ms")):
        lines.append(f"| {name} p50 / p95 / max (ms) | " + " | ".join(
            f"{_fmt(x[key]['p50'])} / {_fmt(x[key]['p95'])} / {_fmt(x[key]['max'])}" for x in p) + " |")
    lines += ["", "Latency: from the observer's receipt of the action's last frame (its ground truth is published "
              "with it) to the caption. At a speed above 1 the wall figure includes queueing in a stream that much "
              "faster than real time on a shared machine (`make bench-live` measures it at real time); the real-time "
              "equivalent is stamp time to the newest frame the observer had when the caption came plus the wall "
              "time since, exact when the graph handles each frame within one tick, else it overstates by up to a "
              "period per tick of delay (so with hints, prefer bench-live's figure)."]
    for pass_name, x in summary["passes"].items():
        if x["live_offline_differ"]:
            lines += ["", f"Live and offline differ ({pass_name}):", "", "| seed | action id | live | offline |",
                      "|---|---|---|---|"]
            lines += [f"| {d['seed']} | {d['action_id']} | {d['live']} | {d['offline']} |"
                      for d in x["live_offline_differ"]]
        if x["wrong_live"]:
            lines += ["", f"Live captions not fully right ({pass_name}):", "",
                      "| seed | action | truth | live (grade) | offline | ground-truth cut |",
                      "|---|---|---|---|---|---|"]
            lines += [f"| {w['seed']} | {w['index']} | {' '.join(str(s) for s in w['truth'])} | {w['live']} "
                      f"({w['live_grade']}) | {w['offline']} | {w['truth_cut']} |" for w in x["wrong_live"]]
    if png_name:
        lines += ["", f"![accuracy and latency]({png_name})"]
    return "\n".join(lines) + "\n"


def plot(summary: dict[str, Any], path: Path) -> None:
    """Accuracies per pass (bars) and the real-time latency distribution per pass, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_acc, ax_lat) = plt.subplots(1, 2, figsize=(11, 4))
    keys = [("live", "live_fully_right_pct"), ("offline, same closed", "offline_same_closed_fully_right_pct"),
            ("ground-truth cuts", "truth_cut_fully_right_pct")]
    passes = list(summary["passes"])
    width = 0.8 / len(keys)
    for j, (label, key) in enumerate(keys):
        values = [summary["passes"][p][key] or 0.0 for p in passes]
        ax_acc.bar([i + j * width for i in range(len(passes))], values, width, label=label)
    ax_acc.set_xticks([i + width for i in range(len(passes))], passes)
    ax_acc.set_ylim(80, 100.5)
    ax_acc.axhline(98, color="grey", linestyle=":", label="target 98 %")
    ax_acc.set_ylabel("fully right (%)")
    ax_acc.legend(loc="lower right", fontsize=8)
    for p in passes:
        values = sorted(r["latency_realtime_ms"] for r in summary["rows"]
                        if r["pass"] == p and r["latency_realtime_ms"] is not None)
        if values:
            ax_lat.plot(values, np.linspace(0, 100, len(values)), label=p)
    ax_lat.set_xscale("log")
    ax_lat.set_xlabel("caption latency after the action's last frame, real-time equivalent (ms)")
    ax_lat.set_ylabel("% of captions")
    ax_lat.legend(loc="lower right")
    fig.suptitle(f"live vs offline: {sum(summary['passes'][p]['actions'] for p in passes)} actions")
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=100)


# ----------------------------------------------------------------------------------------------- CLI

def _run_graph(config: GraphConfig) -> GraphRecord:
    graph = LiveGraph(config)
    try:
        record = graph.run()
    finally:
        codes = graph.stop()
    if any(codes.values()):
        raise RuntimeError(f"a node exited with an error: {codes} (logs in {config.log_dir})")
    return record


def _trained_on(bundle: ModelBundle) -> str:
    prov = bundle.provenance
    fresh = prov.get("fresh", {}) if isinstance(prov.get("fresh"), dict) else {}
    return (f"generator seed {prov.get('dataset_seed')} ({prov.get('dataset_episodes')} episodes), fresh check seed "
            f"{fresh.get('dataset_seed')}")


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="bench_accuracy", description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--seeds", default=",".join(str(s) for s in SEEDS),
                        help="simulator seeds, one graph run per seed and pass (default %(default)s)")
    parser.add_argument("--passes", default=",".join(PASSES),
                        help="hints (the executive's boundary topic), no_hints (stillness only) or both "
                             "(default %(default)s)")
    parser.add_argument("--out", default="docs/results/bench/accuracy.json",
                        help="JSON report; the .md and .png go beside it (default %(default)s)")
    parser.add_argument("--closed-actions", default=None,
                        help="JSON lines of every closed action (default: out/bench/NAME_closed_actions.jsonl)")
    options = add_options(parser, GraphConfig, only=["actions", "speed_factor", "model", "beam_size"],
                          defaults=ACCURACY, aliases={"--speed": ["speed_factor"]},
                          title="each graph run (--actions per seed)")
    args = parser.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        fail(f"--seeds: expected comma-separated integers, got {args.seeds!r}")
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        fail(f"--seeds: expected distinct integers >= 0, got {args.seeds!r}")
    passes = [p.strip() for p in args.passes.split(",") if p.strip()]
    if not passes or any(p not in PASSES for p in passes):
        fail(f"--passes: expected some of {','.join(PASSES)}, got {args.passes!r}")
    out = Path(args.out)
    if out.suffix != ".json":
        fail(f"--out: must end in .json (the .md and .png go beside it), got {out}")
    # (not beside --out: for 400 actions the JSON lines are 13 MB, too big for docs/results)
    jsonl = Path(args.closed_actions) if args.closed_actions else Path("out/bench") / f"{out.stem}_closed_actions.jsonl"
    jsonl.parent.mkdir(parents=True, exist_ok=True)
    try:
        base = replace(ACCURACY, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "21")))
    except (ConfigError, ValueError) as exc:
        fail(f"ROS_DOMAIN_ID: {exc}")
    config = options.build(GraphConfig, args, base)
    if config.actions == 0:
        fail("--actions: must be >= 1 (each run must end)")
    bundle_path = Path(config.model) if config.model else default_bundle_path()
    try:
        bundle = load_bundle(bundle_path)
    except Exception as exc:  # BundleError names the file and field
        fail(f"--model: {exc}")
    offline = OfflineCaptioner(bundle, replace(DecodeConfig(), beam_size=config.beam_size))
    log_dir = Path(tempfile.mkdtemp(prefix="robocap-bench-accuracy-"))
    if jsonl.exists():
        jsonl.unlink()
    started = time.monotonic()
    runs: dict[str, list[dict[str, Any]]] = {p: [] for p in passes}
    for pass_name in passes:
        for seed in seeds:
            print(f"{pass_name}: seed {seed}, {config.actions} actions at x{config.speed_factor} ...", flush=True)
            run_config = replace(config, seed=seed, use_boundary_topic=pass_name == "hints",
                                 log_dir=log_dir / f"{pass_name}_{seed}")
            run_config.log_dir.mkdir(parents=True)  # type: ignore[union-attr]
            try:
                record = _run_graph(run_config)
            except (RuntimeError, TimeoutError) as exc:
                fail(f"the graph failed: {exc}", 1)
            save_closed_actions(jsonl, seed, pass_name, record)
            run = analyse_run(seed, pass_name, record, load_closed_actions(jsonl, seed, pass_name), offline)
            right = sum(r["live_grade"] == "a" for r in run["rows"])
            print(f"  live {right}/{len(run['rows'])} fully right, offline "
                  f"{sum(r['offline_grade'] == 'a' for r in run['rows'])}, differ {len(run['live_offline_differ'])}, "
                  f"split {len(run['split'])}, merged {len(run['merged'])}, not closed {len(run['not_closed'])}",
                  flush=True)
            runs[pass_name].append(run)
            del record  # (its frames hold every image of the run)
    summary: dict[str, Any] = {
        "config": {"seeds": seeds, "actions_per_seed": config.actions, "speed_factor": config.speed_factor,
                   "beam_size": config.beam_size, "bundle": str(bundle_path), "bundle_trained_on": _trained_on(bundle),
                   "command": "bench_accuracy " + " ".join(sys.argv[1:] if argv is None else argv),
                   "closed_actions_jsonl": str(jsonl)},
        "passes": {p: summarise_pass(runs[p]) for p in passes},
        "rows": [r for p in passes for run in runs[p] for r in run["rows"]],
        "wall_s": round(time.monotonic() - started, 1),
    }
    atomic_write_json(out, summary)
    png = out.with_suffix(".png")
    plot(summary, png)
    report = out.with_suffix(".md")
    atomic_write_text(report, markdown(summary, png.name))
    print(markdown(summary, None))
    print(f"wrote {out}, {report}, {png} and {jsonl} (node logs in {log_dir})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
