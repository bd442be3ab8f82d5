"""The graph observer (LiveGraph) pairs each caption with the action it describes, whichever comes first.

Without executive hints the segmenter's end-pose model may close an action that ends holding still (a pick-up
holding the object up) before the simulator calls it done and publishes its ground truth: the caption then comes
first, and must still be counted as that action's. No node is started: the observer's callbacks are fed directly.
"""

import time

import pytest

from robocap_captioner.live_graph import ActionOutcome, GraphConfig, LiveGraph
from robocap_msgs_py.wire import ActionRecord, CaptionDetail

pytestmark = pytest.mark.ros

T0 = 1_700_000_000_000_000_000
S = 1_000_000_000


def _caption(action_id: int, start_s: float, end_s: float, text: str) -> CaptionDetail:
    return CaptionDetail(session=1, action_id=action_id, start_stamp_ns=T0 + int(start_s * S),
                         end_stamp_ns=T0 + int(end_s * S), closed_by="end_pose", caption=text, variant="implicit",
                         beam_size=5, score=-1.0, finished=True, num_frames=10, tokens=(), attention=None,
                         caption_ms=5.0)


def _truth(index: int, start_s: float, end_s: float) -> ActionRecord:
    return ActionRecord(index=index, kind="pick_up", object_name="cup", place="table", start_time=start_s,
                        end_time=end_s, start_stamp_ns=T0 + int(start_s * S), end_stamp_ns=T0 + int(end_s * S))


def test_a_caption_that_comes_before_its_ground_truth_counts_for_that_action(ros_domain: int) -> None:
    seen: list[ActionOutcome] = []
    with LiveGraph(GraphConfig(actions=2, domain_id=ros_domain), on_caption=seen.append) as graph:
        graph._truth(_truth(0, 0.0, 10.0).to_msg())
        graph._caption(_caption(0, 0.3, 10.0, "the robot picked up the cup from the table").to_msg())
        latency = graph.record.outcomes[0].latency_s
        assert graph.record.outcomes[0].correct and latency is not None and latency >= 0
        # Action 1: closed at 19.5 s by the end-pose model, its ground truth (to 21 s) comes after the caption.
        graph._caption(_caption(1, 12.0, 19.5, "the robot picked up the cup from the table").to_msg())
        assert len(graph.record.unmatched_captions) == 1  # no action to pair it with yet
        time.sleep(0.01)
        graph._truth(_truth(1, 12.0, 21.0).to_msg())
        second = graph.record.outcomes[1]
        assert second.caption is not None and second.caption.action_id == 1 and second.correct
        assert second.latency_s is not None and second.latency_s < 0  # the caption came first
        assert graph.record.unmatched_captions == [] and graph.record.unmatched_received_s == []
        assert [o.truth.index for o in seen] == [0, 1]
        # A caption over no action at all stays unmatched.
        graph._caption(_caption(2, 40.0, 45.0, "the robot took a look at the table").to_msg())
        graph._truth(_truth(2, 50.0, 60.0).to_msg())
        assert graph.record.outcomes[2].caption is None and len(graph.record.unmatched_captions) == 1
