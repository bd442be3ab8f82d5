"""A captions CSV for bags of the simulator: crowd-like references of each action it performed, from the bag's ground
truth, so that a recorded bag can be turned into a training set (`bag_to_dataset` / `train --bag`) the way a robot's
bag with hand-written captions is.

    ros2 run robocap_sim captions_csv --bag BAG [BAG ...] --out captions.csv [--captions-per-action 20] [--seed 0]
        [--twist-source twist|odometry] [--image-transport raw|compressed]

Each action the segmenter finds in a bag (`auto:N`, as `bag_to_dataset --list` shows them) whose span overlaps a
ground truth record (/robot/ground_truth/action) gets `--captions-per-action` rows with distinct captions of the
simulated crowd (robocap_sim.captions, the dataset generator's grammar) and its kind, object and place. Actions
without ground truth are left out and counted. Deterministic for a seed. The file is written atomically.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robocap_data.bags.ingest import load_bag_frames, truth_of
from robocap_data.bags.io import BagError
from robocap_data.domain import ActionKind, GroundTruth
from robocap_data.stream.resample import IMAGE_TRANSPORTS
from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.files import atomic_write_text
from robocap_msgs_py.frame_layout import TWIST_SOURCES
from robocap_sim.captions import CaptionConfig, CaptionError, generate_captions


def caption_rows(bags: Sequence[str], per_action: int, seed: int, twist_source: str | None = None,
                 image_transport: str | None = None) -> tuple[list[list[str]], int]:
    """The CSV rows (without the header) and the number of actions left out for lack of ground truth."""
    rng = np.random.default_rng(seed)
    config = CaptionConfig(captions_per_episode=per_action)
    rows: list[list[str]] = []
    left_out = 0
    for bag in bags:
        frames = load_bag_frames(bag, twist_source=twist_source, image_transport=image_transport)
        for i, action in enumerate(frames.actions):
            truth = truth_of(frames, action.start_stamp_ns, action.end_stamp_ns)
            if truth is None:
                left_out += 1
                continue
            gt = GroundTruth(kind=ActionKind(truth.kind), object_name=truth.object_name, place=truth.place,
                             start_time=truth.start_time, end_time=truth.end_time)
            for caption in generate_captions(gt, config, rng):
                rows.append([Path(bag).name, f"auto:{i}", f"auto:{i}", caption, truth.kind,
                             truth.object_name or "", truth.place])
    return rows, left_out


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="captions_csv", description=__doc__.split("\n\n")[0])
    p.add_argument("--bag", nargs="+", action="extend", required=True, metavar="BAG", help="rosbag2 directories")
    p.add_argument("--out", required=True, metavar="CSV", help="captions CSV to write")
    p.add_argument("--captions-per-action", type=int, default=20, help="references per action (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the caption sampling (default 0)")
    p.add_argument("--twist-source", choices=TWIST_SOURCES, default=None, help="as bag_to_dataset")
    p.add_argument("--image-transport", choices=IMAGE_TRANSPORTS, default=None, help="as bag_to_dataset")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: 0 written, 2 bad arguments or bags."""
    args = build_parser().parse_args(argv)
    if not 1 <= args.captions_per_action <= 200:
        fail(f"--captions-per-action: {args.captions_per_action} is not in [1, 200]; e.g. --captions-per-action 20")
    try:
        rows, left_out = caption_rows(args.bag, args.captions_per_action, args.seed, args.twist_source,
                                      args.image_transport)
    except BagError as exc:
        fail(f"--bag: {exc}")
    except CaptionError as exc:
        fail(f"--captions-per-action: {exc}")
    if not rows:
        fail(f"--bag: no action with ground truth found in {', '.join(args.bag)}; record the simulator's "
             "/robot/ground_truth/action topic too (bag_to_dataset --list shows what the bags hold)")
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["bag", "start", "end", "caption", "kind", "object_name", "place"])
    writer.writerows(rows)
    atomic_write_text(args.out, text.getvalue())
    actions = len({(r[0], r[1]) for r in rows})
    print(f"wrote {len(rows)} rows ({actions} actions x {args.captions_per_action} captions) to {args.out}"
          + (f"; {left_out} action(s) without ground truth left out" if left_out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
