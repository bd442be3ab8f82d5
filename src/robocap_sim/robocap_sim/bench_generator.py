"""Benchmark of the dataset generator (not a test): how fast episodes are simulated, captioned and written.

    ros2 run robocap_sim bench_generator [--episodes 50] [--workers N] [--seed 0] [--video]
        [--json out/bench/generator.json]

Generates the dataset into a temporary directory (deleted afterwards), prints a table and writes JSON.
The real-time factor is simulated seconds (frames x observation period) per wall-clock second.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robocap_msgs_py.cli import OneLineParser
from robocap_msgs_py.config import add_options
from robocap_msgs_py.files import atomic_write_json
from robocap_sim.generate_dataset import GenerationReport, GeneratorConfig, generate

TARGET_REAL_TIME_FACTOR = 20.0
"""Sim seconds per wall second the generator should reach on a 2-core machine with 2 workers."""


def report_rows(report: GenerationReport) -> dict[str, Any]:
    """The benchmark figures of one generation run."""
    wall = max(report.wall_seconds, 1e-9)
    return {
        "episodes": report.episodes,
        "frames": report.frames,
        "simulated_s": round(report.simulated_seconds, 3),
        "wall_s": round(report.wall_seconds, 3),
        "real_time_factor": round(report.simulated_seconds / wall, 2),
        "episodes_per_s": round(report.episodes / wall, 3),
        "mb_per_episode": round(report.bytes_on_disk / report.episodes / 1e6, 3),
        "workers": report.workers,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns 0 (the target is reported, not enforced)."""
    p = OneLineParser(prog="bench_generator", description=__doc__.split("\n\n")[0])
    p.add_argument("--json", default="out/bench/generator.json", help="where to write the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    options = add_options(p, GeneratorConfig, title="what to simulate")
    args = p.parse_args(argv)
    config = options.build(GeneratorConfig, args)
    json_path = Path(args.json)
    try:
        json_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"error: --json: cannot create {json_path.parent}: {e.strerror}; choose another --json",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="robocap-bench-") as tmp:
        report = generate(Path(tmp) / "dataset", config, progress=not args.quiet)
    rows = report_rows(report)
    results = {
        "benchmark": "robocap_sim.bench_generator",
        **rows,
        "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
        "meets_target": rows["real_time_factor"] >= TARGET_REAL_TIME_FACTOR,
        "video": config.video,
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
    }
    width = max(len(k) for k in rows)
    print(f"{'metric':<{width}}  value")
    for key, value in rows.items():
        print(f"{key:<{width}}  {value}")
    verdict = "met" if results["meets_target"] else "NOT met"
    print(f"{'target rtf':<{width}}  >= {TARGET_REAL_TIME_FACTOR:g} ({verdict})")
    atomic_write_json(json_path, results)
    print(f"wrote {json_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
