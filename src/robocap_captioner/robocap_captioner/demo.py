"""`make demo`: simulator, segmenter and captioner as three processes on loopback; captions beside the truth."""

import os
import statistics
import sys
from dataclasses import replace

from robocap_captioner.live_graph import ActionOutcome, GraphConfig, LiveGraph
from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.config import ConfigError, add_options


def _print_outcome(outcome: ActionOutcome) -> None:
    truth = outcome.truth
    text = outcome.caption.caption if outcome.caption is not None else None
    what = f"{truth.kind} {truth.object_name or ''} @ {truth.place}".replace("  ", " ")
    mark = "ok " if outcome.correct else f"({outcome.grade})"
    latency = 1000 * (outcome.latency_s or 0.0)
    # (negative: the segmenter closed the action, still in an end pose, before the simulator called it done)
    when = f"{latency:6.0f} ms" if latency >= 0 else f"{-latency:4.0f} ms before the truth"
    print(f"[{truth.index:>2}] {mark} {text!r:<58} truth: {what:<36} {when}", flush=True)


DEMO = GraphConfig(actions=10, speed_factor=3.0, seed=1)
"""The demo's graph unless options change it."""


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="demo", description=__doc__)
    options = add_options(parser, GraphConfig, only=["actions", "seed", "model", "namespace"],
                          aliases={"--speed": ["speed_factor"]}, defaults=DEMO)
    args = parser.parse_args(argv)
    try:
        base = replace(DEMO, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "21")))
    except (ConfigError, ValueError) as exc:
        fail(f"ROS_DOMAIN_ID: {exc}")
    config = options.build(GraphConfig, args, base)
    print(f"robocap demo: {config.actions} actions at x{config.speed_factor}, seed {config.seed}, "
          f"ROS_DOMAIN_ID={config.domain_id} (loopback only)", flush=True)
    graph = LiveGraph(config, on_caption=_print_outcome)
    try:
        record = graph.run()
    except KeyboardInterrupt:
        print("interrupted: stopping all nodes", flush=True)
        graph.stop()
        return 130
    except (RuntimeError, TimeoutError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        graph.stop()
        return 1
    codes = graph.stop()
    outcomes = record.outcomes
    captioned = [o for o in outcomes if o.caption is not None]
    right = sum(o.correct for o in outcomes)
    latencies = sorted(1000 * o.latency_s for o in captioned if o.latency_s is not None and o.latency_s >= 0)
    print(f"summary: {right}/{len(outcomes)} captions fully right (action, object, place), "
          f"{len(captioned)}/{len(outcomes)} actions captioned")
    early = sum(1 for o in captioned if o.latency_s is not None and o.latency_s < 0)
    if latencies:
        print(f"latency after the closing frame: median {statistics.median(latencies):.0f} ms, "
              f"max {latencies[-1]:.0f} ms" + (f" ({early} caption(s) came before the ground truth: closed early "
                                               "by the end-pose model)" if early else ""))
    print("nodes stopped: " + ", ".join(f"{k} exit {v}" for k, v in codes.items()))
    return 0 if len(captioned) == len(outcomes) == config.actions and not any(codes.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
