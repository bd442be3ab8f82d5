"""bench_accuracy's pure parts: matching closed actions to ground truth, the latency estimate, the summary."""

import json
from pathlib import Path

import numpy as np

from robocap_captioner.bench_accuracy import (
    load_closed_actions,
    markdown,
    realtime_latency_s,
    segmentation,
    summarise_pass,
)
from robocap_msgs_py.wire import ActionRecord, ClosedAction

S = 1_000_000_000


def truth(index: int, start_s: float, end_s: float) -> ActionRecord:
    return ActionRecord(index=index, kind="go_to_see", object_name=None, place="table", start_time=start_s,
                        end_time=end_s, start_stamp_ns=int(start_s * S), end_stamp_ns=int(end_s * S))


def closed(action_id: int, start_s: float, end_s: float) -> ClosedAction:
    return ClosedAction(session=1, action_id=action_id, start_stamp_ns=int(start_s * S), end_stamp_ns=int(end_s * S),
                        closed_by="hold", cluster_ids=(1, 2), tokens=(1, 2), features=np.zeros((2, 3), np.float32),
                        encoder_sha256="0" * 64)


def test_segmentation_finds_split_merged_lost_and_spurious() -> None:
    truths = [truth(0, 0, 10), truth(1, 20, 30), truth(2, 40, 50), truth(3, 60, 70), truth(4, 80, 90)]
    actions = [
        closed(0, 0.3, 9.9),  # action 0, whole
        closed(1, 20, 24), closed(2, 25, 30),  # action 1 split in two
        closed(3, 45, 62),  # actions 2 and 3 merged
        closed(4, 100, 101),  # nothing there
        # action 4: not closed
    ]
    seg = segmentation(truths, actions)
    assert seg.closed_of_truth == {0: [0], 1: [1, 2], 2: [3], 3: [3], 4: []}
    assert seg.split == [1]
    assert seg.merged == [3]
    assert seg.not_closed == [4]
    assert seg.spurious == [4]


def test_sharing_one_frame_stamp_counts_as_overlap() -> None:
    seg = segmentation([truth(0, 0, 10)], [closed(0, 10, 12)])
    assert seg.closed_of_truth == {0: [0]}
    seg = segmentation([truth(0, 0, 10)], [closed(0, 10.3, 12)])
    assert seg.closed_of_truth == {0: []}


def test_realtime_latency_adds_stamp_time_to_the_wall_time_since_the_newest_frame() -> None:
    # Frames every 0.3 s of stamp time, arriving every 0.06 s of wall time (speed x5).
    arrivals = [(int(0.3 * i * S), 100.0 + 0.06 * i) for i in range(40)]
    end = arrivals[10][0]
    # Caption 20 ms after the last frame: 20 ms.
    assert abs(realtime_latency_s(arrivals[10][1] + 0.02, end, arrivals) - 0.02) < 1e-9  # type: ignore[operator]
    # Caption after 10 more frames (3 s of stamp time) and 10 ms: 3.01 s.
    assert abs(realtime_latency_s(arrivals[20][1] + 0.01, end, arrivals) - 3.01) < 1e-9  # type: ignore[operator]
    assert realtime_latency_s(99.0, end, arrivals) is None


def _row(index: int, live: str, offline: str, cut: str, latency: float) -> dict[str, object]:
    return {"seed": 1, "pass": "hints", "index": index, "truth": ["go_to_see", None, "table"], "live": "x",
            "live_grade": live, "offline": "x", "offline_grade": offline, "reencoded_grade": offline,
            "truth_cut": "x", "truth_cut_grade": cut, "features_max_abs_diff": 0.0, "latency_wall_ms": latency,
            "latency_realtime_ms": latency}


def test_summary_counts_and_renders() -> None:
    run = {"seed": 1, "rows": [_row(0, "a", "a", "a", 10.0), _row(1, "b", "a", "a", 20.0), _row(2, "a", "a", "d", 30.0),
                               _row(3, "a", "a", "a", 40.0)],
           "live_offline_differ": [{"action_id": 1, "live": "l", "offline": "o"}], "split": [], "merged": [2],
           "not_closed": [], "uncaptioned": [], "spurious": [], "frames_published": 100, "frames_segmenter": 99,
           "segmenter_lost": {}}
    summary = summarise_pass([run])
    assert summary["actions"] == 4
    assert summary["live_fully_right_pct"] == 75.0
    assert summary["offline_same_closed_fully_right_pct"] == 100.0
    assert summary["truth_cut_fully_right_pct"] == 75.0
    assert summary["split_or_merged_pct"] == 25.0
    assert summary["frames_lost"] == 1
    assert summary["latency_realtime_ms"]["p50"] == 25.0
    assert [w["index"] for w in summary["wrong_live"]] == [1]
    text = markdown({"config": {"actions_per_seed": 4, "seeds": [1], "speed_factor": 5.0, "bundle": "b",
                                "bundle_trained_on": "t", "beam_size": 5, "command": "c"},
                     "passes": {"hints": summary}, "rows": run["rows"]}, "x.png")
    assert "| live fully right | 75.0 % |" in text
    assert "| merged | 1 |" in text


def test_closed_actions_read_back_from_json_lines(tmp_path: Path) -> None:
    path = tmp_path / "closed.jsonl"
    action = closed(3, 1, 2)
    rows = [{"seed": 1, "pass": "hints", "closed_action": json.loads(action.to_msg().data)},
            {"seed": 2, "pass": "hints", "closed_action": json.loads(closed(4, 1, 2).to_msg().data)}]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    back = load_closed_actions(path, 1, "hints")
    assert list(back) == [3]
    assert back[3].start_stamp_ns == action.start_stamp_ns and back[3].tokens == action.tokens
