"""`make bench-bag-round-trip`: a bag of a robot's own streams trains a bundle that captions those streams live (a
benchmark, not a test).

    python -m robocap_captioner.bench_bag_round_trip [--train-seed 2100] [--train-actions 200]
        [--eval-seeds 7101,7102,7103,7104,7105] [--eval-actions 12] [--work DIR] [--out PATH.json]

The steps are the ones docs/OWN_ROBOT.md gives a robot's owner, with the simulator as the robot:

1. record: the simulator in robot-like mode (JointState at 50 Hz with extra joints in shuffled order, Odometry at
   50 Hz, a 15 Hz camera as JPEG CompressedImage on its own clock, --camera WxH: 320x240 by default, since JPEG
   encoding 640x480 frames holds the simulator to about x3 on 2 cores; seed --train-seed) and
   `ros2 run robocap_data record --actions N`, over Fast DDS;
2. `ros2 run robocap_sim captions_csv`: --captions-per-action crowd-like references per action found in the bag
   (from its ground truth; a robot's owner writes these by hand);
3. `ros2 run robocap_captioner train --bag BAG --captions CSV --twist-source odometry` (implicit variant, seed 0);
4. live: the three-node graph on robot-like streams of --eval-seeds (never used for training or for any choice
   here), the segmenter resampling them (`twist_source:=odometry`, `image_transport:=compressed`), with the new
   bundle, and for comparison with the shipped bundle (trained on lockstep dataset episodes), executive hints on.

Reports the bundle's data budget, each step's wall time, and per bundle: actions, captions, fully right (action,
object and place against the simulator's ground truth; a missing caption counts wrong). JSON and a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robocap_captioner.bench_robot_like import run_graph
from robocap_captioner.live_graph import GraphConfig
from robocap_data.bundle import default_bundle_path
from robocap_msgs_py.files import atomic_write_json, atomic_write_text
from robocap_msgs_py.ros2_run import RunningNode, find_executable, loopback_environment, ros_args

ROBOT_LIKE: dict[str, object] = {"publish_mode": "robot_like", "robot_like.image_transport": "compressed",
                                 "robot_like.seed": 5}
SEGMENTER = {"twist_source": "odometry", "image_transport": "compressed"}
RECORD_SPEED = 8.0
EVAL_SPEED = 5.0


def record(bag: Path, seed: int, actions: int, domain_id: int, log_dir: Path, camera: dict[str, object]) -> float:
    """Step 1; returns its wall seconds."""
    env = loopback_environment(domain_id)
    started = time.monotonic()
    recorder = RunningNode("robocap_data", "record", ["--out", str(bag), "--actions", str(actions)], env,
                           log_dir / "record.log")
    sim = RunningNode("robocap_sim", "node", ros_args({
        **ROBOT_LIKE, **camera, "seed": seed, "num_actions": actions, "speed_factor": RECORD_SPEED,
        "wait_for_subscribers": 1, "settle_s": 2.0}), env, log_dir / "sim.log")
    try:
        code = recorder.process.wait(timeout=actions * 60 + 600)
    finally:
        sim.stop()
        recorder.stop()
    if code != 0 or not (bag / "metadata.yaml").is_file():
        raise RuntimeError(f"record exited {code}; see {log_dir / 'record.log'}")
    return time.monotonic() - started


def _run(command: list[str], log: Path) -> float:
    started = time.monotonic()
    with open(log, "wb") as out:
        code = subprocess.run(command, stdout=out, stderr=subprocess.STDOUT).returncode
    if code != 0:
        raise RuntimeError(f"{' '.join(command)} exited {code}; see {log}")
    return time.monotonic() - started


def live_eval(model: str, seeds: Sequence[int], actions: int, domain_id: int, log_dir: Path,
              camera: dict[str, object]) -> dict[str, Any]:
    """Step 4 for one bundle ("" = the shipped one)."""
    runs: list[dict[str, Any]] = []
    for seed in seeds:
        logs = log_dir / f"seed_{seed}"
        logs.mkdir(parents=True)
        runs.append(run_graph(GraphConfig(actions=actions, speed_factor=EVAL_SPEED, seed=seed, model=model,
                                          domain_id=domain_id, log_dir=logs,
                                          parameters={"sim": {**ROBOT_LIKE, **camera}, "segmenter": SEGMENTER})))
        print(f"  {Path(model).name or 'shipped'} seed {seed}: {runs[-1]['fully_right']}/{runs[-1]['actions']} "
              "fully right", flush=True)
    total = sum(r["actions"] for r in runs)
    right = sum(r["fully_right"] for r in runs)
    return {"actions": total, "captioned": sum(r["captioned"] for r in runs), "fully_right": right,
            "accuracy_pct": round(100.0 * right / total, 2) if total else None, "runs": runs}


def markdown(result: dict[str, Any]) -> str:
    lines = [f"# Bag round trip: robot-like bag -> train --bag -> live captions (eval seeds "
             f"{', '.join(map(str, result['eval_seeds']))})", "",
             f"Training bag: simulator seed {result['train_seed']}, {result['bag']['actions_found']} actions found in "
             f"it, {result['bag']['size_mb']} MB; {result['captions_per_action']} references per action. Wall time: "
             + ", ".join(f"{k} {v:.0f} s" for k, v in result["seconds"].items()) + ".", "",
             "| bundle | trained on | actions | captioned | fully right | accuracy |", "|---|---|---|---|---|---|"]
    for name, r in result["live"].items():
        lines.append(f"| {name} | {result['trained_on'][name]} | {r['actions']} | {r['captioned']} | "
                     f"{r['fully_right']} | {r['accuracy_pct']} % |")
    lines += ["", "Wrong or missing captions:"]
    wrong = [(name, run["seed"], i, o) for name, r in result["live"].items() for run in r["runs"]
             for i, o in enumerate(run["outcomes"]) if not o["correct"]]
    lines += [f"- {name}, seed {seed} action {i} {tuple(o['truth'])}: {o['caption']!r}" for name, seed, i, o in wrong]
    if not wrong:
        lines.append("- none")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_bag_round_trip", description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-seed", type=int, default=2100, help="simulator seed of the recorded bag")
    parser.add_argument("--train-actions", type=int, default=200, help="actions to record (default 200)")
    parser.add_argument("--captions-per-action", type=int, default=20)
    parser.add_argument("--eval-seeds", default="7101,7102,7103,7104,7105", help="live simulator seeds")
    parser.add_argument("--eval-actions", type=int, default=12, help="live actions per seed and bundle (default 12)")
    parser.add_argument("--camera", default="320x240", help="camera WIDTHxHEIGHT (the 160x120 render scaled up)")
    parser.add_argument("--no-shipped", action="store_true", help="do not run the shipped bundle for comparison")
    parser.add_argument("--work", type=Path, default=None, help="keep the bag, CSV and bundle here (default: temp)")
    parser.add_argument("--out", type=Path, default=Path("docs/results/bench/bag_round_trip.json"))
    args = parser.parse_args(argv)
    try:
        seeds = [int(s) for s in args.eval_seeds.split(",") if s.strip()]
    except ValueError:
        parser.error(f"--eval-seeds: comma-separated integers, got {args.eval_seeds!r}")
    if not seeds or args.train_actions < 10 or args.eval_actions < 1:
        parser.error("--eval-seeds, --train-actions (>= 10: train needs 10 episodes) and --eval-actions")
    try:
        width, height = (int(v) for v in args.camera.lower().split("x"))
    except ValueError:
        parser.error(f"--camera: WIDTHxHEIGHT, e.g. 640x480; got {args.camera!r}")
    camera: dict[str, object] = {"robot_like.image_width": width, "robot_like.image_height": height}
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        bag, csv, model = work / "robot_like_bag", work / "captions.csv", work / "bundle_from_bag"
        seconds: dict[str, float] = {}
        print(f"recording {args.train_actions} robot-like actions (seed {args.train_seed}) ...", flush=True)
        seconds["record"] = record(bag, args.train_seed, args.train_actions, domain, work, camera)
        seconds["captions_csv"] = _run([str(find_executable("robocap_sim", "captions_csv")), "--bag", str(bag),
                                        "--out", str(csv), "--captions-per-action", str(args.captions_per_action)],
                                       work / "captions_csv.log")
        print((work / "captions_csv.log").read_text().strip(), flush=True)
        seconds["train"] = _run([str(find_executable("robocap_captioner", "train")), "--bag", str(bag), "--captions",
                                 str(csv), "--twist-source", "odometry", "--out", str(model), "--variant", "implicit",
                                 "--seed", "0"], work / "train.log")
        print(f"trained {model} in {seconds['train']:.0f} s", flush=True)
        manifest = json.loads((model / "manifest.json").read_text())
        live: dict[str, Any] = {}
        started = time.monotonic()
        live["from the bag"] = live_eval(str(model), seeds, args.eval_actions, domain, work / "live_bag", camera)
        seconds["live_bag"] = time.monotonic() - started
        if not args.no_shipped:
            started = time.monotonic()
            live["shipped"] = live_eval("", seeds, args.eval_actions, domain, work / "live_shipped", camera)
            seconds["live_shipped"] = time.monotonic() - started
        rows = (csv.read_text().count("\n") - 1)
        shipped = json.loads((default_bundle_path() / "manifest.json").read_text())["provenance"]
        result = {
            "benchmark": "bench_bag_round_trip", "train_seed": args.train_seed, "eval_seeds": seeds,
            "eval_actions_per_seed": args.eval_actions, "captions_per_action": args.captions_per_action,
            "record_speed_factor": RECORD_SPEED, "eval_speed_factor": EVAL_SPEED,
            "sim_parameters": {**ROBOT_LIKE, **camera}, "segmenter_parameters": SEGMENTER,
            "bag": {"actions_recorded": args.train_actions, "actions_found": rows // args.captions_per_action,
                    "size_mb": round(sum(f.stat().st_size for f in bag.rglob("*") if f.is_file()) / 2**20, 1)},
            "bundle": {"dataset_episodes": manifest["provenance"].get("dataset_episodes"),
                       "frame_layout": manifest.get("frame_layout"),
                       "val_fully_correct": manifest["metrics"].get("val_fully_correct")},
            "trained_on": {"from the bag": f"{rows // args.captions_per_action} robot-like bag actions",
                           "shipped": f"{shipped.get('dataset_episodes')} lockstep dataset episodes"},
            "seconds": {k: round(v, 1) for k, v in seconds.items()}, "live": live,
        }
    text = markdown(result)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, result)
    atomic_write_text(args.out.with_suffix(".md"), text)
    print(f"wrote {args.out} and {args.out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
