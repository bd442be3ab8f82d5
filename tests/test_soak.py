"""A short soak: the full graph at 10x speed for one minute loses no action and does not leak.

The long run is `scripts/ros2run robocap_captioner soak` (1 hour; `--minutes N`).
"""

import json
import os
import subprocess
from pathlib import Path

import pytest

from robocap_msgs_py.ros2_run import find_executable, loopback_environment

pytestmark = pytest.mark.ros

MODEL = os.environ.get("ROBOCAP_TEST_MODEL", "")


def test_short_soak_loses_nothing_and_memory_stays_bounded(ros_domain: int, tmp_path: Path) -> None:
    out = tmp_path / "soak.json"
    args = ["--minutes", "1", "--out", str(out), "--domain", str(ros_domain), "--log-dir", str(tmp_path)]
    result = subprocess.run([str(find_executable("robocap_captioner", "soak")), *args,
                             *(["--model", MODEL] if MODEL else [])],
                            env=loopback_environment(ros_domain), capture_output=True, text=True, timeout=400)
    print(result.stdout)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads(out.read_text())
    assert summary["exit_codes"] == {"sim": 0, "segmenter": 0, "captioner": 0}
    assert summary["actions_performed"] >= 5
    assert summary["lost"] == 0 and summary["unmatched_captions"] == 0, summary
    assert sum(summary["warnings"]["lost_actions"].values()) == 0
    # Generous bound (the 5 % target is for the long run, from its warm state); also catches a node that is gone.
    for name, growth in summary["rss_growth_warm_to_end_pct"].items():
        assert growth is not None and growth < 25.0, (name, summary["rss_kib_warm"], summary["rss_kib_end"])
    assert summary["series"] and (tmp_path / "soak.png").stat().st_size > 1000
    assert "| captioner |" in (tmp_path / "soak.md").read_text()
