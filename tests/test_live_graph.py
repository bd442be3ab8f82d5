"""The product as users run it: simulator, segmenter and captioner in three processes over Fast DDS (loopback)."""

import os
from pathlib import Path

import numpy as np
import pytest
from robocap_captioner.bundle import load_bundle
from robocap_captioner.live_graph import GraphConfig, LiveGraph
from robocap_segmenter.default_bundle import default_bundle_path

pytestmark = pytest.mark.ros

MODEL = os.environ.get("ROBOCAP_TEST_MODEL", "")
ACTIONS = 10


def test_n_actions_give_n_captions_in_order_identical_to_offline(ros_domain: int, tmp_path: Path) -> None:
    config = GraphConfig(actions=ACTIONS, speed_factor=5.0, seed=7, model=MODEL, domain_id=ros_domain,
                         log_dir=tmp_path, record_frames=True)
    graph = LiveGraph(config)
    try:
        record = graph.run()
    finally:
        codes = graph.stop()
    logs = "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(tmp_path.glob("*.log")))
    assert codes == {"sim": 0, "captioner": 0, "segmenter": 0}, logs

    # Exactly N captions, one per action, in order, none split or merged.
    assert [o.truth["index"] for o in record.outcomes] == list(range(ACTIONS))
    assert all(o.caption is not None for o in record.outcomes), logs
    assert record.unmatched_captions == [], logs
    action_ids = [o.caption["action_id"] for o in record.outcomes if o.caption]
    assert action_ids == list(range(ACTIONS))

    # Live equals offline: the same frames give the same tokens and the same caption.
    bundle = load_bundle(MODEL or default_bundle_path())
    encoder = bundle.frame_encoder
    for outcome in record.outcomes:
        detail = outcome.caption
        assert detail is not None
        frames = record.frames_between(int(detail["start_stamp_ns"]), int(detail["end_stamp_ns"]))  # type: ignore[call-overload]
        assert len(frames) == detail["num_frames"]
        features = encoder.features(np.stack([f.joints for f in frames]), np.stack([f.twist for f in frames]),
                                    np.stack([f.image for f in frames]))
        tokens = encoder.tokens(encoder.cluster_ids(features))
        assert tokens == detail["tokens"]
        inputs = np.asarray(tokens, dtype=np.int64) if bundle.config.uses_tokens else features
        assert bundle.caption(inputs, beam_size=5).text == detail["caption"]

    live_correct = 100.0 * sum(o.correct for o in record.outcomes) / ACTIONS
    print(f"live fully-correct: {live_correct:.0f} % over {ACTIONS} actions; bundle reports {bundle.metrics}")
    reported = bundle.metrics.get("fresh_fully_correct")
    if reported is not None:
        # Ten actions are a small sample: a generous band around the offline figure.
        assert abs(live_correct - float(reported)) <= 35.0
