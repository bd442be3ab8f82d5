"""The product as users run it: simulator, segmenter and captioner in three processes over Fast DDS (loopback).

One run of the graph (10 actions) is shared by the tests of this module, which only watch it; pytest-xdist keeps
them on one worker (`xdist_group`).
"""

import os
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from robocap_captioner.live_graph import GraphConfig, GraphRecord, LiveGraph
from robocap_captioner.model_bundle import ModelBundle, load_bundle
from robocap_data.bundle import default_bundle_path
from robocap_testing.plugin import node_logs

pytestmark = [pytest.mark.ros, pytest.mark.xdist_group("live_graph")]

MODEL = os.environ.get("ROBOCAP_TEST_MODEL", "")
ACTIONS = 10


@dataclass(frozen=True)
class LiveRun:
    record: GraphRecord
    codes: dict[str, int]
    logs: str
    bundle: ModelBundle


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory, module_ros_domain: int) -> Iterator[LiveRun]:
    log_dir = tmp_path_factory.mktemp("live_graph")
    config = GraphConfig(actions=ACTIONS, speed_factor=5.0, seed=7, model=MODEL, domain_id=module_ros_domain,
                         log_dir=log_dir, record_frames=True)
    graph = LiveGraph(config)
    try:
        record = graph.run()
    finally:
        codes = graph.stop()
    logs = node_logs(log_dir)
    yield LiveRun(record, codes, logs, load_bundle(MODEL or default_bundle_path()))


def test_every_node_exits_cleanly(live_run: LiveRun) -> None:
    assert live_run.codes == {"sim": 0, "captioner": 0, "segmenter": 0}, live_run.logs


def test_n_actions_give_n_captions_in_order(live_run: LiveRun) -> None:
    record = live_run.record
    # Exactly N captions, one per action, in order, none split or merged.
    assert [o.truth.index for o in record.outcomes] == list(range(ACTIONS)), live_run.logs
    assert all(o.caption is not None for o in record.outcomes), live_run.logs
    assert record.unmatched_captions == [], live_run.logs
    action_ids = [o.caption.action_id for o in record.outcomes if o.caption]
    assert action_ids == list(range(ACTIONS))


def test_live_tokens_and_captions_equal_offline_on_the_same_frames(live_run: LiveRun) -> None:
    bundle = live_run.bundle
    encoder = bundle.frame_encoder
    layout = bundle.layout
    joints, twist = slice(0, layout.num_joints), slice(layout.num_joints, layout.num_joints + layout.num_twist)
    image = slice(layout.num_joints + layout.num_twist, layout.width)
    for outcome in live_run.record.outcomes:
        detail = outcome.caption
        assert detail is not None, live_run.logs
        closed = live_run.record.closed_actions[detail.action_id]
        # Offline on the frames the segmenter used: the same cluster ids, tokens and caption.
        assert tuple(encoder.cluster_ids(closed.features)) == closed.cluster_ids
        tokens = encoder.tokens(closed.cluster_ids)
        assert tuple(tokens) == detail.tokens == closed.tokens
        inputs = np.asarray(tokens, dtype=np.int64) if bundle.uses_tokens else closed.features
        assert bundle.caption(inputs, beam_size=5).text == detail.caption
        # Those frames are the simulator's: the same ticks, joints and image embeddings. A Twist has no stamp, so
        # on a loaded machine one can be read after the next JointState and go with that frame instead.
        frames = live_run.record.frames_between(int(detail.start_stamp_ns), int(detail.end_stamp_ns))  # type: ignore[call-overload]
        assert len(frames) == detail.num_frames == closed.num_frames
        offline = encoder.features(np.stack([f.joints for f in frames]), np.stack([f.twist for f in frames]),
                                   np.stack([f.image for f in frames]))
        np.testing.assert_allclose(closed.features[:, joints], offline[:, joints], rtol=0, atol=1e-5)
        np.testing.assert_allclose(closed.features[:, image], offline[:, image], rtol=0, atol=1e-4)
        moved_twists = int(np.sum(np.any(np.abs(closed.features[:, twist] - offline[:, twist]) > 1e-5, axis=1)))
        assert moved_twists <= max(2, closed.num_frames // 10), f"{moved_twists} of {closed.num_frames} twists differ"


def test_live_accuracy_is_near_the_bundles_offline_figure(live_run: LiveRun) -> None:
    outcomes = live_run.record.outcomes
    live_correct = 100.0 * sum(o.correct for o in outcomes) / ACTIONS
    print(f"live fully-correct: {live_correct:.0f} % over {ACTIONS} actions; bundle reports {live_run.bundle.metrics}")
    reported = live_run.bundle.metrics.get("fresh_fully_correct")
    if reported is not None:
        # Ten actions are a small sample: a generous band around the offline figure.
        assert abs(live_correct - float(reported)) <= 35.0
